"""Statistics of correlated time series: the autocorrelation time and the standard
error of a paired difference of held-out log-likelihoods."""

from __future__ import annotations

import math

import numpy as np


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
