"""The edge-line fit's edge locator and its bias under blur.

Along a normal to a marker's side the edge is located as the centroid of the positive
intensity gradient (:func:`centroids`). Where the blur is a fair part of a cell, the
one-cell black border's other edges are within the centroid's window: inside, the edge
to a white bit (its negative gradient cuts the inner tail of the outer edge's gradient,
so the centroid sits outside the edge), outside, where the quiet zone is a cell wide,
the edge to a darker background (the opposite). :func:`centroid_bias` fits a blurred
model of the border to each side's profiles and runs the same centroids on the model's
noise-free profiles: how far they land from the model's edge is the bias, taken off the
measured centroids (only the model's blur and levels are used, not its edge, whose noise
is larger than the centroids').

Offsets are pixels along the side's outward normal.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr

#: Blur widths (Gaussian sigma, pixels) the border model is tried with (a finer grid
#: about the best follows), and the edge shifts about the centroids' line (pixels).
MODEL_SIGMAS_PX = (0.35, 0.5, 0.7, 0.95, 1.3, 1.75, 2.4)
MODEL_SHIFTS_PX = np.linspace(-0.5, 0.5, 5)
#: Bin width of the pooled profile the model is fitted to, pixels.
MODEL_BIN_PX = 0.2


def centroids(prof: np.ndarray, offs: np.ndarray, w_in: np.ndarray, w_out: np.ndarray,
              hw: np.ndarray, noise_floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Edge offsets along profiles: the centroid of the positive gradient.

    Parameters
    ----------
    prof : ndarray of shape (n, 4, m, n_off)
        Grey levels along m normals of each side of n quads.
    offs : ndarray of shape (n, n_off)
        The samples' offsets along the normal, pixels (outwards positive).
    w_in, w_out : ndarray of shape (n,)
        The first window, ``[-w_in, w_out]``.
    hw : ndarray of shape (n,)
        Then twice a window of this half-width about the estimate, less ``noise_floor``
        times the profile's peak gradient (a lopsided window biases the centroid).

    Returns
    -------
    d_edge : ndarray of shape (n, 4, m), float64
        Edge offsets, pixels.
    gsum : ndarray of shape (n, 4, m)
        The first window's gradient sums: the profiles' contrast.
    """
    gmid = (0.5 * (offs[:, 1:] + offs[:, :-1])).astype(np.float32)  # (n, n_off-1)
    gmid_col = gmid[:, None, :, None]  # for centroids as matrix products over offsets
    # the positive gradient between offsets k and k+1, within the window
    valid = ((offs[:, 1:] <= w_out[:, None] + 1e-9)
             & (offs[:, :-1] >= -w_in[:, None] - 1e-9)).astype(np.float32)
    g = np.maximum(prof[..., 1:] - prof[..., :-1], 0.0) * valid[:, None, None, :]
    gsum = g.sum(axis=3)
    d_edge = (g @ gmid_col)[..., 0] / np.maximum(gsum, 1e-9)
    hw = np.asarray(hw, np.float32)[:, None, None, None]
    g_floor = np.maximum(g - np.float32(noise_floor) * g.max(axis=3, keepdims=True), 0.0)
    for _ in range(2):
        g2 = g_floor * (np.abs(gmid[:, None, None, :] - d_edge[..., None]) <= hw)
        d_edge = (g2 @ gmid_col)[..., 0] / np.maximum(g2.sum(axis=3), 1e-9)
    return d_edge.astype(np.float64), gsum


def centroid_bias(prof: np.ndarray, offs: np.ndarray, d_edge: np.ndarray, used: np.ndarray,
                  cell: np.ndarray, windows: tuple) -> np.ndarray:
    """Per side, how far (pixels, outwards) :func:`centroids` sit from the edge under the
    side's blur.

    Parameters
    ----------
    prof, offs, d_edge :
        As :func:`centroids` takes and returns them.
    used : ndarray of shape (n, 4, m), bool
        The profiles pooled for the model.
    cell : ndarray of shape (n, 4)
        Each side's cell (pixels): the black border's width, and the quiet zone's
        assumed one.
    windows : tuple
        ``w_in, w_out, hw, noise_floor`` of :func:`centroids`.

    Returns
    -------
    ndarray of shape (n, 4)
        The bias of the model's noise-free centroids (run about the side's mean offset:
        the first window is placed about the start), between black and white bits next
        to the border as the fitted level of the bits; 0 where the model is not trusted.
    """
    sigma, levels, trend, ok = fit_border(prof, offs, d_edge, used, cell)
    mean = trend.mean(axis=-1)
    x = offs[:, None, None, :] - mean[..., None, None]  # (n, 4, 1, n_off)
    s, w = sigma[..., None, None], cell[..., None, None]
    outer = ndtr(x / s) + levels[..., 2, None, None] * ndtr((x - w) / s)
    inner = 1.0 - ndtr((x + w) / s)
    model = (100.0 * np.concatenate([outer, outer + inner], axis=2)).astype(np.float32)
    d, _ = centroids(model, offs, *windows)  # (n, 4, 2)
    bias = d - mean[..., None]
    bias = bias[..., 0] + np.clip(levels[..., 1], 0.0, 1.0) * (bias[..., 1] - bias[..., 0])
    return np.where(ok, bias, 0.0)


def fit_border(prof: np.ndarray, offs: np.ndarray, d_edge: np.ndarray, used: np.ndarray,
               cell: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The blur and levels of a model of the marker's border fitted to each side's
    profiles.

    The profiles are taken relative to the straight line through their centroids (next
    to a white bit a centroid sits further out than next to a black one: they are pooled
    about the edge they share), pooled where ``used``, averaged in bins of
    :data:`MODEL_BIN_PX` and fitted by least squares over :data:`MODEL_SIGMAS_PX` (one
    blur for the quad's four sides) x :data:`MODEL_SHIFTS_PX` (each side its own), then a
    finer grid about the best, with

        a + b F((x - e) / s) + c (1 - F((x - e + w) / s)) + d F((x - e - w) / s)

    the black border from ``e - w`` to ``e`` (``w``: ``cell``) blurred by a Gaussian of
    width ``s``; inside it the mean level ``c`` of the bits next to it; outside, white
    and a cell further a step ``d`` (a background beyond a one-cell quiet zone; ``F``: the
    normal distribution function; ``a``, ``b``, ``c``, ``d`` linear).

    Returns
    -------
    sigma : ndarray of shape (n, 4)
        ``s``, pixels (the same on a quad's four sides).
    levels : ndarray of shape (n, 4, 3)
        ``b, c / b, d / b``.
    trend : ndarray of shape (n, 4, m)
        The line through the centroids, at each profile.
    ok : ndarray of shape (n, 4), bool
        False where the fit is not trusted (few bins, no black-to-white step, or the
        best shift at the coarse grid's end).
    """
    n, _, m, _ = prof.shape
    t = np.linspace(-1.0, 1.0, m)
    wu = used.astype(np.float64)
    sw, st, stt = wu.sum(-1), (wu * t).sum(-1), (wu * t * t).sum(-1)
    sd, std = (wu * d_edge).sum(-1), (wu * t * d_edge).sum(-1)
    det = np.maximum(sw * stt - st * st, 1e-12)
    trend = (((stt * sd - st * std) / det)[..., None]
             + ((sw * std - st * sd) / det)[..., None] * t)
    x = offs[:, None, None, :] - trend[..., None]  # (n, 4, m, n_off)
    lo = float(offs[:, 0].min()) - 1.0
    nb = int(np.ceil((float(offs[:, -1].max()) + 1.0 - lo) / MODEL_BIN_PX))
    b = np.floor((x - lo) / MODEL_BIN_PX).astype(np.int64)
    w = (used[..., None] & (b >= 0) & (b < nb)).astype(np.float64)
    flat = (np.arange(n * 4).reshape(n, 4, 1, 1) * nb + np.clip(b, 0, nb - 1)).ravel()
    cnt = np.bincount(flat, w.ravel(), n * 4 * nb).reshape(n, 4, nb)
    tot = np.bincount(flat, (w * prof).ravel(), n * 4 * nb).reshape(n, 4, nb)
    # only the bins some side has samples in
    seen = np.flatnonzero(cnt.reshape(-1, nb).any(axis=0))
    if len(seen) == 0:
        return (np.ones((n, 4)), np.zeros((n, 4, 3)), trend, np.zeros((n, 4), bool))
    keep = slice(seen[0], seen[-1] + 1)
    cnt, tot = cnt[..., keep], tot[..., keep]
    y = tot / np.maximum(cnt, 1e-12)
    xb = lo + (np.arange(nb)[keep] + 0.5) * MODEL_BIN_PX
    rows = np.arange(n)[:, None], np.arange(4)[None, :]
    sig = np.broadcast_to(np.asarray(MODEL_SIGMAS_PX), (n, 4, len(MODEL_SIGMAS_PX)))
    shifts = np.broadcast_to(MODEL_SHIFTS_PX, (n, 4, len(MODEL_SHIFTS_PX)))
    # one blur for the whole quad (its sides' best shifts each), then a finer grid
    sse, _ = _fit(xb, y, cnt, cell, sig, shifts)
    si = np.argmin(sse.min(axis=3).sum(axis=1), axis=1)[:, None]  # (n, 1)
    gi = np.argmin(sse[rows[0], rows[1], si], axis=-1)  # (n, 4)
    edge_of_grid = (gi == 0) | (gi == len(MODEL_SHIFTS_PX) - 1)
    step = MODEL_SHIFTS_PX[1] - MODEL_SHIFTS_PX[0]
    sig = sig[rows[0], rows[1], si][..., None] * np.exp(np.linspace(-0.16, 0.16, 3))
    shifts = shifts[rows[0], rows[1], gi][..., None] + np.linspace(-step / 2, step / 2, 5)
    sse, coef = _fit(xb, y, cnt, cell, sig, shifts)
    si = np.argmin(sse.min(axis=3).sum(axis=1), axis=1)[:, None]
    gi = np.argmin(sse[rows[0], rows[1], si], axis=-1)
    c = coef[rows[0], rows[1], si, gi]  # (n, 4, 4)
    ok = ~edge_of_grid & (c[..., 1] > 8.0) & ((cnt > 0).sum(axis=-1) >= 12)
    levels = np.stack([c[..., 1], c[..., 2], c[..., 3]], axis=-1)
    levels[..., 1:] /= np.where(ok, c[..., 1], 1.0)[..., None]
    return sig[rows[0], rows[1], si], levels, trend, ok


def _fit(xb: np.ndarray, y: np.ndarray, cnt: np.ndarray, cell: np.ndarray, sig: np.ndarray,
         shifts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The border model's weighted residual sum of squares (n, 4, S, G) and its linear
    coefficients ``a, b, c, d`` (n, 4, S, G, 4) at each side's blurs ``sig`` (n, 4, S)
    and shifts ``shifts`` (n, 4, G), on binned profiles ``y`` (n, 4, nb) at ``xb`` (nb,)
    with weights ``cnt``."""
    s = sig[..., :, None, None]
    u = xb - shifts[..., None, :, None]  # (n, 4, 1, G, nb)
    w = cell[..., None, None, None]
    f1 = ndtr(u / s)  # (n, 4, S, G, nb)
    B = np.stack([np.ones_like(f1), f1, 1.0 - ndtr((u + w) / s), ndtr((u - w) / s)], axis=-1)
    W = cnt[:, :, None, None, :, None]
    BW = (B * W).swapaxes(-1, -2)  # (n, 4, S, G, 4, nb)
    A = BW @ B + 1e-9 * np.eye(4)
    r = (BW @ y[:, :, None, None, :, None])[..., 0]
    coef = np.linalg.solve(A, r[..., None])[..., 0]
    sse = (cnt * y * y).sum(axis=-1)[..., None, None] - (coef * r).sum(axis=-1)
    return sse, coef
