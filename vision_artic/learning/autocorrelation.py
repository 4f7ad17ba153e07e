"""Statistics of correlated time series: the autocorrelation time, that of a fitted
link's residuals, and the standard error of a paired difference of held-out
log-likelihoods."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

if TYPE_CHECKING:
    from vision_artic.core.link_model import LinkModel


def autocorrelation_time(x: np.ndarray) -> float:
    """Integrated autocorrelation time of a series ``x`` (n,), in samples (1 to n).

    ``tau = 1 + 2 sum_k rho_k``, summed by Geyer's initial positive sequence (1992):
    over pairs ``rho_2m + rho_2m+1`` of the lags while such pair sums stay positive
    (beyond, the estimated autocorrelations are noise). The variance of the mean of
    ``x`` is ``var(x) tau / n``: the series holds ``n / tau`` independent observations.
    """
    x = np.asarray(x, dtype=np.float64) - np.mean(x)
    n = len(x)
    var = float(np.dot(x, x))
    if n < 3 or var <= 0:
        return 1.0
    f = np.fft.rfft(x, 2 * n)
    rho = np.fft.irfft(f * np.conj(f))[:n] / var  # rho[0] = 1
    m = len(rho) // 2
    pairs = rho[0:2 * m:2] + rho[1:2 * m:2]  # Gamma_m = rho_2m + rho_2m+1
    stop = np.flatnonzero(pairs <= 0)
    k = int(stop[0]) if len(stop) else m
    return float(min(max(-1.0 + 2.0 * np.sum(pairs[:k]), 1.0), n))


def paired_standard_error(ll_a: np.ndarray, ll_b: np.ndarray) -> float:
    """Standard error, nats per observation, of the mean difference of two models'
    held-out log-likelihoods of the same observations (n,), in time order.

    Consecutive poses of a track share their errors (a tracker's bias that drifts
    over the motion, a bend the camera puts in a straight path), so the differences
    are correlated over time; their mean holds ``n / tau`` independent observations
    (:func:`autocorrelation_time`), not n.
    """
    d = np.asarray(ll_a, dtype=np.float64) - np.asarray(ll_b, dtype=np.float64)
    if len(d) < 2:
        return 0.0
    return float(np.std(d) * math.sqrt(autocorrelation_time(d) / len(d)))


def residual_autocorrelation_time(model: LinkModel, parent_T_child: np.ndarray) -> float:
    """Largest integrated autocorrelation time (samples) of the fitted ``model``'s
    residuals on observations (n, 4, 4) in time order: each coordinate of the position
    error and, with orientations, of the rotation error's rotation vector (an axis rests
    mostly on the orientations, whose tracker errors may persist longer)."""
    T = parent_T_child
    q = model.project(T) if model.n_dof else np.zeros((len(T), 0))
    T_hat = model.forward(q)
    res = [T[:, :3, 3] - T_hat[:, :3, 3]]
    if not model.position_only:
        R_err = np.einsum("nji,njk->nik", T_hat[:, :3, :3], T[:, :3, :3])
        res.append(Rotation.from_matrix(R_err).as_rotvec())
    d = np.hstack(res)
    inl = getattr(model, "inlier_mask_", None)
    if inl is not None and len(inl) == len(T) and inl.sum() > 8:
        d = d[inl]
    return max(autocorrelation_time(d[:, j]) for j in range(d.shape[1]))
