"""The edge-line corner fit: marker quads refined to the black square's true outline.

Along each side the image is sampled on short normals (bilinear, ``cv2.remap``), the
black-to-white step located as the centroid of the positive intensity gradient, a
straight line fitted to those edge points (in the undistorted image when the camera has
distortion, pinhole or fisheye: there the sides are straight) and adjacent lines
intersected; a quad whose corners moved more than a pixel is fitted once more from where
they went. Why: OpenCV's own corners sit a fraction of a pixel inside the edge, which
biases the distance.

Pixel convention: OpenCV's, the centre of pixel (0, 0) is at (0, 0).
"""

from __future__ import annotations

import cv2
import numpy as np

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.tracking.edge_blur import centroid_bias, centroids


def refine_corners_edge(gray: np.ndarray, corners: np.ndarray, modules: int = 8,
                        intrinsics: CameraIntrinsics | None = None,
                        step_px: float = 0.25, margin_cells: float = 0.6,
                        margin_px: float = 0.0, noise_floor: float = 0.05,
                        half_window_cells: float = 0.5, refit_px: float = 1.0,
                        blur_model: bool = False) -> np.ndarray:
    """Refine marker quads by fitting a line to each side's black-to-white edge.

    Parameters
    ----------
    gray : ndarray of shape (h, w), uint8
        Grey image.
    corners : ndarray of shape (n, 4, 2)
        Initial quads in pixels (any consistent winding).
    modules : int
        Cells across the marker, border included (the inner black border is one cell
        wide, which bounds how far inside the edge we may sample).
    intrinsics : CameraIntrinsics or None
        With distortion (either lens model), edge points are undistorted
        (:meth:`~CameraIntrinsics.undistort_points`) before the line fit and the corners
        distorted back (:meth:`~CameraIntrinsics.distort_points`), so that the sides
        are straight.
    step_px : float
        Sampling step along each normal, pixels.
    margin_cells, margin_px : float
        Edge samples keep this far (the larger of the two) from each corner.
    noise_floor : float
        Fraction of each profile's peak gradient subtracted before the centroid.
    half_window_cells : float
        Half-width of the centroid window about the edge, in cells.
    refit_px : float
        A quad whose fit moved a corner further than this (pixels) is fitted again from
        the corners found (once; ``inf``: never): the profiles' first window is placed
        about the start, and the centroid's bias grows with the start's error.
    blur_model : bool
        Correct each side's gradient centroids by a blurred model of the border
        (:func:`~vision_artic.tracking.edge_blur.centroid_bias`): where the blur is a
        fair part of a cell, the one-cell black border's other edges pull the
        centroids off the edge. Off by default: the regression gate
        (``benchmarks/tracking_regression.py``) found it worse on the aggregate.

    Returns
    -------
    ndarray of shape (n, 4, 2), float64
        Refined corners; a quad whose refinement fails or moves a corner further than
        0.9 cell (at least 2 px) keeps its input corners.
    """
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    n = len(corners)
    if n == 0:
        return corners.copy()
    distorted = intrinsics is not None and intrinsics.has_distortion
    p0 = corners
    p1 = corners[:, _NEXT]  # side k runs from corner k to corner k+1
    side = p1 - p0  # (n, 4, 2)
    length = np.linalg.norm(side, axis=2)  # (n, 4)
    if np.any(length < 3.0):
        bad = np.any(length < 3.0, axis=1)
        out = corners.copy()
        if np.any(~bad):
            out[~bad] = refine_corners_edge(gray, corners[~bad], modules, intrinsics, step_px,
                                            margin_cells, margin_px, noise_floor,
                                            half_window_cells, refit_px, blur_model)
        return out
    u = side / length[..., None]
    normal = np.stack([u[..., 1], -u[..., 0]], axis=-1)
    centre = corners.mean(axis=1, keepdims=True)
    mid = 0.5 * (p0 + p1)
    outward = np.sign(np.sum((mid - centre) * normal, axis=2, keepdims=True))
    normal = normal * np.where(outward == 0, 1.0, outward)
    module = length.mean(axis=1) / modules  # (n,) pixels per cell
    # window along the normal: inside up to ~0.7 cell (the black border), outside a
    # bit further since OpenCV's corners sit inside the true edge
    w_in = np.clip(0.7 * module, 1.0, 4.0)
    w_out = w_in + 1.0
    # the border model also sees the black border's inner edge and the quiet zone's
    # outer one (a cell in and out)
    w_s = np.clip(1.3 * module, w_in, 6.0) if blur_model else w_in
    w_so = np.maximum(w_s, w_out) if blur_model else w_out
    n_off = int(np.ceil((w_s.max() + w_so.max()) / step_px)) + 1
    k = np.arange(n_off) * step_px  # offsets, shifted per marker below
    n_s = 24  # samples along each side
    t = (np.arange(n_s) + 0.5) / n_s
    # keep away from the corners, whose blurred images are rounded
    margin = np.clip(np.maximum(margin_cells * module[:, None], margin_px) / length, 0.05, 0.35)
    tt = margin[..., None] + (1.0 - 2.0 * margin[..., None]) * t  # (n, 4, n_s)
    base = p0[:, :, None, :] + tt[..., None] * side[:, :, None, :]  # (n, 4, n_s, 2)
    offs = -w_s[:, None] + k[None, :]  # (n, n_off)
    # the profiles in float32 (cv2.remap's map type; grey levels are exact in it)
    # (separate x and y maps: the same points, built faster than one (..., 2) map)
    base32 = base.astype(np.float32)
    along = (offs[:, None, :, None] * normal[:, :, None, :]).astype(np.float32)  # (n, 4, n_off, 2)
    map_x = (base32[..., 0, None] + along[:, :, None, :, 0]).reshape(-1, n_off)
    map_y = (base32[..., 1, None] + along[:, :, None, :, 1]).reshape(-1, n_off)
    prof = cv2.remap(gray, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    prof = prof.reshape(n, 4, n_s, n_off).astype(np.float32)
    # second pass: a window symmetric about the first estimate (a lopsided window
    # biases the centroid), with a small noise floor subtracted from the gradient
    # At most half a cell inwards: beyond the middle of the one-cell black border the
    # gradient of its inner edge (a white bit) would cut the tail and pull outwards.
    hw = np.clip(half_window_cells * module, 0.75, 4.0)
    d_edge, gsum = centroids(prof, offs, w_in, w_out, hw, noise_floor)
    contrast = gsum  # white minus black along this normal
    if blur_model:
        # the contrast mask of the line fit below, for the profiles the model pools
        used = gsum > 0.25 * np.median(gsum, axis=2, keepdims=True)
        d_edge = d_edge - centroid_bias(prof, offs, d_edge, used, length / modules,
                                        (w_in, w_out, hw, noise_floor))[..., None]
    edge_pts = base + d_edge[..., None] * normal[:, :, None, :]
    out = corners.copy()
    und = intrinsics.undistort_points(edge_pts) if distorted else edge_pts
    # a fisheye edge point 90 degrees or more off the axis has no undistorted pixel (NaN)
    finite = np.all(np.isfinite(und), axis=-1)
    und = np.where(finite[..., None], und, 0.0)
    # per side: drop samples of low contrast (occluded or off the marker), fit a line
    # the median over the n_s (even) samples of each side, (n, 4)
    med_c = np.sort(contrast, axis=2)[..., n_s // 2 - 1:n_s // 2 + 1].mean(axis=2)
    good = (contrast > 0.25 * med_c[..., None]) & finite
    side_ok = (good.sum(axis=2) >= 4) & (med_c >= 8.0)
    lines = _fit_lines(und, good)  # (n, 4, 3)
    # corner k is where side k-1 (corner k-1 to k) meets side k (corner k to k+1)
    new = _intersect_lines(lines[:, _PREV], lines)  # (n, 4, 2)
    ok = np.all(side_ok, axis=1) & np.all(np.isfinite(new), axis=(1, 2))
    if distorted and np.any(ok):
        new[ok] = intrinsics.distort_points(new[ok])
    shift = np.linalg.norm(np.where(ok[:, None, None], new, corners) - corners, axis=2)
    # motion-blurred quads start up to about a cell off;
    # a move beyond a cell means the fit locked onto another edge
    max_shift = np.maximum(2.0, 0.9 * module)
    ok &= np.max(shift, axis=1) <= max_shift
    out[ok] = new[ok]
    # the profiles' first window is placed about the start: a start more than about a
    # pixel off the edge (motion blur, the half-resolution pass's quads) biases the
    # centroid by a few hundredths of a pixel, so such quads are fitted once more
    far = ok & (np.max(shift, axis=1) > refit_px)
    if np.any(far):
        again = refine_corners_edge(gray, out[far], modules, intrinsics, step_px, margin_cells,
                                    margin_px, noise_floor, half_window_cells, np.inf,
                                    blur_model)
        moved = np.max(np.linalg.norm(again - corners[far], axis=2), axis=1)
        keep = moved <= max_shift[far]
        idx = np.flatnonzero(far)[keep]
        out[idx] = again[keep]
    return out


_NEXT = np.array([1, 2, 3, 0])  # corner k + 1 (mod 4)
_PREV = np.array([3, 0, 1, 2])  # corner k - 1 (mod 4)


def _fit_lines(points: np.ndarray, mask: np.ndarray, iterations: int = 2) -> np.ndarray:
    """Total-least-squares lines through masked point sets, with outlier trimming.

    Parameters
    ----------
    points : ndarray of shape (..., m, 2)
    mask : ndarray of shape (..., m), bool
        Points to use.
    iterations : int
        Trimming rounds: points further than 3 robust sigmas (at least 0.1 px) from the
        line are dropped and the line refitted (a set never drops below 4 points).

    Returns
    -------
    ndarray of shape (..., 3)
        ``(a, b, c)`` with ``a x + b y = c`` and ``(a, b)`` unit; NaN for sets of fewer
        than two points.
    """
    x, y = points[..., 0], points[..., 1]
    w = mask.astype(np.float64)
    for it in range(iterations + 1):
        sw = w.sum(axis=-1)
        inv = 1.0 / np.maximum(sw, 1e-12)
        mx, my = (w * x).sum(axis=-1) * inv, (w * y).sum(axis=-1) * inv
        dx, dy = x - mx[..., None], y - my[..., None]
        wdx = w * dx
        # normal: eigenvector of the smaller eigenvalue of [[cxx, cxy], [cxy, cyy]]
        theta = 0.5 * np.arctan2(2.0 * (wdx * dy).sum(axis=-1),
                                 (wdx * dx).sum(axis=-1) - (w * dy * dy).sum(axis=-1))
        nx, ny = -np.sin(theta), np.cos(theta)  # theta: the line's direction
        c = nx * mx + ny * my
        if it == iterations:
            break
        r = np.abs(dx * nx[..., None] + dy * ny[..., None])  # distances to the line
        used = w > 0
        thr = np.maximum(3.0 * 1.4826 * _masked_median(r, used), 0.1)
        keep = used & (r <= thr[..., None])
        enough = keep.sum(axis=-1) >= 4
        w = np.where(enough[..., None], keep, used).astype(np.float64)
    lines = np.empty(c.shape + (3,))
    lines[..., 0], lines[..., 1], lines[..., 2] = nx, ny, c
    lines[sw < 2] = np.nan
    return lines


def _masked_median(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Median along the last axis of the masked entries (0 where none)."""
    k = mask.sum(axis=-1).reshape(-1)
    xs = np.sort(np.where(mask, x, np.inf), axis=-1).reshape(len(k), mask.shape[-1])
    rows = np.arange(len(k))
    lo, hi = np.maximum((k - 1) // 2, 0), np.minimum(k // 2, xs.shape[1] - 1)
    med = 0.5 * (xs[rows, lo] + xs[rows, hi])  # (fancy indexing: take_along_axis is slower)
    return np.where(k > 0, med, 0.0).reshape(mask.shape[:-1])


def _intersect_lines(l1: np.ndarray, l2: np.ndarray) -> np.ndarray:
    """Intersections (..., 2) of lines (..., 3) ``a x + b y = c``; NaN when parallel."""
    det = l1[..., 0] * l2[..., 1] - l1[..., 1] * l2[..., 0]
    x = l1[..., 2] * l2[..., 1] - l1[..., 1] * l2[..., 2]
    y = l1[..., 0] * l2[..., 2] - l1[..., 2] * l2[..., 0]
    bad = np.abs(det) < 1e-6
    det = np.where(bad, 1.0, det)
    return np.where(bad[..., None], np.nan, np.stack([x / det, y / det], axis=-1))
