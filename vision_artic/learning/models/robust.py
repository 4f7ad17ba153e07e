"""Small robust-fitting helpers shared by the parametric link models.

- Noise scales are estimated from the median of residual norms, assuming the residual
  is the norm of an isotropic ``dim``-D Gaussian (so the median is
  ``sigma * sqrt(chi2.ppf(0.5, dim))``); inliers are within ``n_sigma`` such scales.
- RANSAC draws index pairs or triples from a fixed seed, so fits are deterministic.
- The robust rotation mean ignores gross outliers such as flipped poses (the plain SO(3)
  helpers are in :mod:`vision_artic.geometry`).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from vision_artic.geometry import rotation_angle

#: Seed of the RANSAC samplers (fits are deterministic).
RANSAC_SEED = 0
#: Inlier threshold in estimated standard deviations.
N_SIGMA = 3.5


@functools.cache
def _median_chi(dim: int) -> float:
    """``sqrt(chi2.ppf(0.5, dim))``: the median norm of a ``dim``-D standard Gaussian
    (cached: the parametric fits ask for it hundreds of times per pair)."""
    return math.sqrt(chi2.ppf(0.5, dim))


def robust_scale(residual: np.ndarray, dim: int) -> float:
    """Standard deviation per axis of residual norms (n,) from their median.

    ``residual`` are norms of ``dim``-D isotropic Gaussian errors (possibly with up to
    half outliers); returns ``median / sqrt(chi2.ppf(0.5, dim))`` (0 for no residuals).
    """
    r = np.abs(np.asarray(residual, dtype=np.float64))
    if r.size == 0:
        return 0.0
    return float(np.median(r) / _median_chi(int(dim)))


def inlier_mask(residual: np.ndarray, dim: int, n_sigma: float = N_SIGMA,
                floor: float = 1e-9) -> np.ndarray:
    """Residuals (n,) within ``n_sigma`` robust scales (at least ``floor``): bool (n,)."""
    thr = max(n_sigma * robust_scale(residual, dim), floor)
    return np.abs(residual) <= thr


def sample_tuples(n: int, size: int, k: int, rng: np.random.Generator) -> np.ndarray:
    """Up to ``k`` index tuples (m, size) of distinct indices in ``range(n)``.

    All combinations when there are at most ``k`` of them (for small ``n``), else ``k``
    random ones (duplicates possible, distinct within a tuple).
    """
    if n < size:
        return np.zeros((0, size), dtype=np.int64)
    if math.comb(n, size) <= k:
        from itertools import combinations

        return np.array(list(combinations(range(n), size)), dtype=np.int64).reshape(-1, size)
    # distinct within a tuple: sample without replacement per row via argsort of noise
    if n <= 64:
        return np.argsort(rng.random((k, n)), axis=1)[:, :size].astype(np.int64)
    out = rng.integers(0, n, size=(k, size))
    for c in range(1, size):  # redraw collisions (rare for large n)
        for _ in range(20):
            clash = (out[:, c:c + 1] == out[:, :c]).any(axis=1)
            if not clash.any():
                break
            out[clash, c] = rng.integers(0, n, size=int(clash.sum()))
    keep = np.ones(k, dtype=bool)
    for a in range(size):
        for b in range(a + 1, size):
            keep &= out[:, a] != out[:, b]
    return out[keep].astype(np.int64)


def evenly_spaced(n: int, k: int) -> np.ndarray:
    """At most ``k`` evenly spaced indices of ``range(n)``, first and last included."""
    if n <= k:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, k)).astype(np.int64))


def robust_mean_rotation(R: np.ndarray, n_iter: int = 4, n_sigma: float = N_SIGMA
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Mean of rotations (n, 3, 3) that ignores gross outliers (e.g. flipped poses).

    Chordal L2 mean (``Rotation.mean``), then repeatedly the mean of the rotations within
    ``n_sigma`` robust scales of the current mean. Returns the mean (3, 3) and the
    inlier mask (n,).
    """
    mask = np.ones(len(R), dtype=bool)
    M = Rotation.from_matrix(R).mean().as_matrix()
    for _ in range(n_iter):
        new = inlier_mask(rotation_angle(M[None], R), 3, n_sigma)
        if not new.any():
            break
        if np.array_equal(new, mask):
            break
        mask = new
        M = Rotation.from_matrix(R[mask]).mean().as_matrix()
    return M, mask
