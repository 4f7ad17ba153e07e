"""The edge-placement error of a marker side that lasts while the marker stands still.

An image whose edges are placed on a grid (point-sampled: a renderer without
antialiasing, or one that samples a canvas of ``s`` times the resolution, places an edge
on a grid of ``1 / s`` pixels) puts each point of a straight edge up to half a step off,
by an error that depends on the edge's phase against the grid. Along a side the phase
sweeps ``n = L |sin a| / step`` steps (``L`` the side's length in pixels, ``a`` its angle
from the nearer pixel axis), and the edge fit, a line through the whole side, averages
the error over them: a side along the pixel rows averages nothing and keeps the whole
error, a tilted one averages it out. So a head-on marker with its sides along the rows
carries four lasting side offsets, and the pose absorbs them (translation, scale and the
aspect ratio, which reads as tilt), leaving no residual for
:func:`~vision_artic.learning.bias_model.persistent_corner_noise` to see.

The error along a side is a sawtooth of the phase (uniform over one step, standard
deviation ``step / sqrt(12)``; harmonic ``k`` of amplitude ``step / (pi k)``). The edge
fit is a line through the side, so what reaches the corners is the line fitted to that
error over the side, at its two ends: its mean (the side's offset), which averages out
once the phase sweeps whole steps, and its slope, which does not until it sweeps many
(a side crossing one step of the grid keeps ends 0.11 px off at a 0.5 px step, with
opposite signs).
"""

from __future__ import annotations

import numpy as np

#: Harmonics of the sawtooth summed in :func:`side_end_cov`.
HARMONICS = 64


def _line_moments(omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``c0 = int_0^1 exp(i omega t) dt`` and ``c1 = int_0^1 (t - 1/2) exp(i omega t) dt``
    (complex, the shape of ``omega``)."""
    w = np.asarray(omega, dtype=np.float64)
    small = np.abs(w) < 1e-3
    ws = np.where(small, 1.0, w)
    e = np.exp(1j * ws)
    c0 = np.where(small, 1.0 + 0.5j * w, (e - 1.0) / (1j * ws))
    t1 = e / (1j * ws) - (e - 1.0) / (1j * ws) ** 2            # int t exp(i w t)
    c1 = np.where(small, 1j * w / 12.0, t1 - 0.5 * c0)
    return c0, c1


def side_end_cov(quads_px: np.ndarray, step_px: float) -> np.ndarray:
    """Covariance (n, 4, 2, 2) in px² of the normal offsets, at its start and end corner,
    of the line fitted to each side of quads ``quads_px`` (n, 4, 2) (image pixels; side
    ``k`` from corner ``k`` to ``k + 1``) in an image whose edges lie on a grid of
    ``step_px`` pixels (0: none), over the sides' unknown phase (module doc)."""
    q = np.asarray(quads_px, dtype=np.float64)
    if step_px <= 0:
        return np.zeros(q.shape[:-1] + (2, 2))
    e = np.roll(q, -1, axis=-2) - q
    across = np.minimum(np.abs(e[..., 0]), np.abs(e[..., 1]))  # L |sin a|, pixels
    k = np.arange(1, HARMONICS + 1)
    amp2 = (step_px / (np.pi * k)) ** 2 / 2.0                  # E[(A sin)^2] per unit
    c0, c1 = _line_moments(2 * np.pi * k * (across / step_px)[..., None])
    u = np.stack([c0 - 6.0 * c1, c0 + 6.0 * c1], axis=-1)     # (..., K, 2): the two ends
    # a uniform phase z: E[Im(z u) Im(z v)] = Re(u conj(v)) / 2, the harmonics uncorrelated
    return np.einsum("k,...ki,...kj->...ij", amp2, u, np.conj(u)).real


def side_phase_sigma(quads_px: np.ndarray, step_px: float) -> np.ndarray:
    """Standard deviation (n, 4) in pixels of each side's mean normal offset (the fitted
    line's offset at its middle) of :func:`side_end_cov`."""
    C = side_end_cov(quads_px, step_px)
    return np.sqrt(np.maximum(C.sum(axis=(-1, -2)) / 4.0, 0.0))


def side_to_corners(quads_px: np.ndarray) -> np.ndarray:
    """Displacement (n, 8, 8) of the corners (x0, y0, ..., x3, y3) of quads ``quads_px``
    (n, 4, 2) per pixel of outward normal shift of each side's line at its start and end
    corner (column ``2 k``: side ``k`` at corner ``k``, ``2 k + 1``: at corner ``k + 1``).
    A corner lies on the side that ends there and the one that starts there."""
    q = np.asarray(quads_px, dtype=np.float64)
    e = np.roll(q, -1, axis=-2) - q
    u = e / np.maximum(np.linalg.norm(e, axis=-1, keepdims=True), 1e-12)
    nrm = np.stack([u[..., 1], -u[..., 0]], axis=-1)
    mid = 0.5 * (q + np.roll(q, -1, axis=-2))
    out = np.einsum("nki,nki->nk", nrm, mid - q.mean(axis=-2, keepdims=True)) < 0
    nrm[out] *= -1.0
    A = np.zeros(q.shape[:-2] + (8, 8))
    for j in range(4):
        before = (j - 1) % 4
        N = np.stack([nrm[..., before, :], nrm[..., j, :]], axis=-2)  # (n, 2, 2)
        Ninv = np.linalg.inv(N + 1e-12 * np.eye(2))  # columns: per unit shift of each
        A[..., 2 * j:2 * j + 2, 2 * before + 1] = Ninv[..., :, 0]
        A[..., 2 * j:2 * j + 2, 2 * j] = Ninv[..., :, 1]
    return A
