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
deviation ``step / sqrt(12)``); averaged over ``n`` steps each of its harmonics ``k``
(amplitude ``step / (pi k)``) is multiplied by ``sinc(k n)``.
"""

from __future__ import annotations

import numpy as np

#: Harmonics of the sawtooth summed in :func:`side_phase_sigma`.
HARMONICS = 64


def side_phase_sigma(quads_px: np.ndarray, step_px: float) -> np.ndarray:
    """Standard deviation (n, 4) in pixels of the normal offset of each side of quads
    ``quads_px`` (n, 4, 2) (image pixels; side ``k`` from corner ``k`` to ``k + 1``) left
    by edges placed on a grid of ``step_px`` pixels (0: none) after averaging along the
    side (module doc)."""
    q = np.asarray(quads_px, dtype=np.float64)
    if step_px <= 0:
        return np.zeros(q.shape[:-1])
    e = np.roll(q, -1, axis=-2) - q
    across = np.minimum(np.abs(e[..., 0]), np.abs(e[..., 1]))  # L |sin a|, pixels
    k = np.arange(1, HARMONICS + 1)
    amp2 = (step_px / (np.pi * k)) ** 2 / 2.0
    var = (amp2 * np.sinc(k * (across / step_px)[..., None]) ** 2).sum(axis=-1)
    return np.sqrt(var)


def side_to_corners(quads_px: np.ndarray) -> np.ndarray:
    """Displacement (n, 8, 4) of the corners (x0, y0, ..., x3, y3) of quads ``quads_px``
    (n, 4, 2) per pixel of outward normal shift of each side (side ``k`` from corner
    ``k`` to ``k + 1``; a corner lies on the side before it and its own)."""
    q = np.asarray(quads_px, dtype=np.float64)
    e = np.roll(q, -1, axis=-2) - q
    u = e / np.maximum(np.linalg.norm(e, axis=-1, keepdims=True), 1e-12)
    nrm = np.stack([u[..., 1], -u[..., 0]], axis=-1)
    mid = 0.5 * (q + np.roll(q, -1, axis=-2))
    out = np.einsum("nki,nki->nk", nrm, mid - q.mean(axis=-2, keepdims=True)) < 0
    nrm[out] *= -1.0
    A = np.zeros(q.shape[:-2] + (8, 4))
    for j in range(4):
        before = (j - 1) % 4
        N = np.stack([nrm[..., before, :], nrm[..., j, :]], axis=-2)  # (n, 2, 2)
        Ninv = np.linalg.inv(N + 1e-12 * np.eye(2))  # columns: per unit shift of each
        A[..., 2 * j:2 * j + 2, before] = Ninv[..., :, 0]
        A[..., 2 * j:2 * j + 2, j] = Ninv[..., :, 1]
    return A
