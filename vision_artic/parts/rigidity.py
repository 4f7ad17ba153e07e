"""Rigidity tests between two markers, with the noise measured from the tracks themselves.

Frames and conventions: poses in the tracks are ``cam_T_marker`` (any fixed frame works
as "cam" here). Relative poses are ``a_T_b = inv(cam_T_a) @ cam_T_b`` (marker b in marker
a's frame). Metres, radians; rotation residuals are rotation vectors in the local
(child) frame: ``R = R_mean @ exp(r)``.

The rigidity test of a pair (a, b), all settings in ``GroupingConfig``
----------------------------------------------------------------------
Over the m common frames (runs of bit-identical relative poses, i.e. a static scene
imaged again, count once), the relative pose ``a_T_b`` is split into a translation
(in a's frame, metres) and a rotation; each is tested the same way (position-only
tracks test the distance |p_b - p_a| instead):

- *Robust mean*: rotation = medoid of the relative rotations, refined by
  ``Rotation.mean`` over the samples within 4 robust sigmas of it (robust sigma from the
  median residual); translation likewise from the component-wise median.
- *Measured noise*: the covariance of the pair's observation noise is estimated from
  the data themselves: from generalised second differences of the relative pose over
  consecutive common frames (x1 - ((1-w) x0 + w x2), w the time fraction, normalised
  by sqrt(1 + (1-w)^2 + w^2)): smooth relative motion cancels in them, white
  observation noise does not. Their covariance is estimated robustly (iteratively
  trimmed at a chi-square quantile, so flips and other outliers do not inflate it). This
  includes the lever-arm effect of a's orientation noise on b's relative position and any
  anisotropy, so no per-marker model is needed. When a pair has too few consecutive
  triples, the covariance is propagated from the two markers' own noise (estimated
  the same way from each marker's camera-frame track): sigma_t^2 = s_ta^2 + s_tb^2 +
  (s_ra |t_ab|)^2 and sigma_r^2 = s_ra^2 + s_rb^2, i.e. the sum of the two markers'
  variances plus the lever arm. ``resolution_m`` / ``resolution_rad`` are added as
  variance: relative motion below them (e.g. slowly varying detector bias) is not
  resolved.
- *Outlier frames*: a frame whose whitened residual d^2 exceeds the chi-square
  quantile ``chi2.ppf(outlier_level, 3)`` (translation or rotation) is an outlier; the
  pair is rigid only if their fraction is at most ``max_outlier_fraction`` (so a marker
  that flips once, or in a few percent of the frames, does not break a group).
- *Spread test*: over the inlier frames, the largest eigenvalue of the covariance of the
  whitened residuals (the spread about the robust mean in units of the measured noise,
  worst direction) must stay below the ``level`` quantile of its null distribution: the
  largest root of S_nu^-1 S_m for independent Wishart sample covariances with m_in
  (spread) and nu (noise estimate: number of second differences / 2, their effective
  degrees of freedom since neighbouring differences share samples) degrees of freedom.
  That is the multivariate form of the variance-ratio F test (for one direction it is
  ``f.ppf(level, m_in, nu)``; with a known noise ``chi2.ppf(level, m_in) / m_in``), with
  quantiles drawn by seeded Monte Carlo (Bartlett-decomposed Wishart draws) because the maximum
  over directions is larger than any one direction's F variable.
- *Slow-motion test*: the same on means over ``n_blocks`` blocks of consecutive
  inlier frames, against the noise covariance divided by the block length: white noise
  averages out, a slow relative motion (a drawer moving a few millimetres) does not.
  This test is what detects motions smaller than the per-frame noise.

A pair with fewer than ``min_common_frames`` common frames is *unknown*: it never makes
two markers one part on its own, but grouping is transitive through known rigid pairs.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation
from scipy.stats import chi2, f

from vision_artic.geometry import make_transforms, relative

if TYPE_CHECKING:
    from vision_artic.core.grouping_config import GroupingConfig

__all__ = ["MarkerNoise", "PairTest", "SpreadTest", "marker_noise", "pair_test"]

#: Median of the norm of a standard 3-D Gaussian vector: sqrt(chi2.median(3)).
_MEDIAN_NORM_3D = float(np.sqrt(chi2.median(3)))


@dataclass(frozen=True)
class MarkerNoise:
    """Observation noise of one marker's own track, from its second differences.

    Attributes
    ----------
    pos_m : float
        Per-axis RMS noise of the marker's position (camera frame), metres.
    rot_rad : float
        Per-axis RMS noise of its orientation (rotation vector in the marker frame),
        radians; 0 for position-only tracks.
    n_samples : int
        Number of second differences behind the estimate.
    """

    pos_m: float
    rot_rad: float
    n_samples: int


@dataclass(frozen=True)
class SpreadTest:
    """One largest-root test: whitened residual spread against its null distribution.

    Attributes
    ----------
    ratio : float
        Largest eigenvalue of the covariance of the residuals whitened by the measured
        noise (dimensionless; near 1 for a rigid pair).
    threshold : float
        The ``GroupingConfig.level`` quantile of its null distribution.
    p_value : float
        Probability of a ratio at least as large under the null (a rigid pair).
    """

    ratio: float
    threshold: float
    p_value: float

    @property
    def passed(self) -> bool:
        """The spread is within the noise: ``ratio <= threshold``."""
        return bool(self.ratio <= self.threshold)


@dataclass(frozen=True, eq=False)
class PairTest:
    """Rigidity test of marker b relative to marker a (a < b), see the module docstring.

    Components of the relative pose ``a_T_b``: ``pos`` is its translation (in a's frame;
    for position-only tracks the distance |p_b - p_a|), ``rot`` its rotation (rotation
    vectors in b's frame). The fields after ``status`` are None (``n_noise`` 0) when the
    pair was not tested; the ``rot_*`` ones also for position-only tracks.

    Attributes
    ----------
    n_common : int
        Number of frames in which both markers were seen.
    status : str
        "rigid", "moving" or "unknown" (fewer than ``min_common_frames`` common frames,
        or the noise could not be estimated).
    reason : str
        Why the noise could not be estimated, for an "unknown" pair that had enough
        common frames; empty otherwise.
    a_T_b : ndarray of shape (4, 4) or None
        Robust mean pose of b in a's frame, metres (position-only: translation
        (0, 0, mean distance), identity rotation).
    n_noise : int
        Samples (second differences) behind the noise estimate.
    outlier_fraction : float or None
        Fraction of the common frames whose relative pose is an outlier.
    outlier_run : int or None
        Longest run of consecutive outlier frames.
    pos_noise_m, rot_noise_rad : float or None
        Per-axis RMS of the measured noise of the relative pose, metres and radians.
    pos_spread_m, rot_spread_rad : float or None
        Per-axis RMS spread of the relative pose about its robust mean over the inlier
        frames, metres and radians.
    pos_test, rot_test : SpreadTest or None
        Per-frame spread test (None with fewer than 3 inlier frames).
    pos_block_test, rot_block_test : SpreadTest or None
        Slow-motion test on block means (None when too few inliers for the blocks or
        ``n_blocks`` < 3).
    """

    n_common: int
    status: str
    reason: str = ""
    a_T_b: np.ndarray | None = None
    n_noise: int = 0
    outlier_fraction: float | None = None
    outlier_run: int | None = None
    pos_noise_m: float | None = None
    pos_spread_m: float | None = None
    pos_test: SpreadTest | None = None
    pos_block_test: SpreadTest | None = None
    rot_noise_rad: float | None = None
    rot_spread_rad: float | None = None
    rot_test: SpreadTest | None = None
    rot_block_test: SpreadTest | None = None

    @property
    def rigid(self) -> bool | None:
        """True for "rigid", False for "moving", None for "unknown"."""
        return None if self.status == "unknown" else self.status == "rigid"


def _robust_rotation_mean(rots: Rotation) -> Rotation:
    """Medoid of the rotations, refined by ``Rotation.mean`` over its inliers."""
    n = len(rots)
    sub = np.unique(np.linspace(0, n - 1, min(n, 200)).round().astype(int))
    q = rots[sub].as_quat()
    ang = 2.0 * np.arccos(np.clip(np.abs(q @ q.T), 0.0, 1.0))
    mean = rots[int(sub[np.argmin(np.median(ang, axis=1))])]
    for _ in range(2):
        a = (mean.inv() * rots).magnitude()
        sigma = np.median(a) / _MEDIAN_NORM_3D
        keep = a <= max(4.0 * sigma, 1e-9)
        mean = rots[keep].mean()
    return mean


def _robust_vector_mean(x: np.ndarray) -> np.ndarray:
    """Component-wise median of (n, p) vectors, refined by the mean of its inliers."""
    mean = np.median(x, axis=0)
    for _ in range(2):
        d = np.linalg.norm(x - mean, axis=1)
        sigma = np.median(d) / (_MEDIAN_NORM_3D if x.shape[1] == 3 else 0.6745)
        keep = d <= max(4.0 * sigma, 1e-12)
        mean = x[keep].mean(axis=0)
    return mean


def _dedupe(frames: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Collapse runs of identical consecutive poses (n, 4, 4) into one sample.

    A static scene imaged again (or a duplicated frame, or a video codec repeating a
    block) gives bit-identical detections: repeats of one measurement, not independent
    ones, which would make the measured noise zero. Returns the kept samples with
    "effective" frame indices in which the repeated frames are squeezed out (a gap of
    missing frames is kept), so second differences join consecutive distinct samples.
    """
    if len(T) < 2:
        return frames, T
    flat = T[:, :3, :].reshape(len(T), -1)
    new = np.r_[True, np.any(np.abs(np.diff(flat, axis=0)) > 1e-12, axis=1)]
    if new.all():
        return frames, T
    idx = np.flatnonzero(new)
    gaps = np.diff(frames[idx])
    n_between = np.diff(idx) - 1  # repeated samples between two distinct ones
    eff = np.r_[0, np.cumsum(np.maximum(gaps - n_between, 1))] + frames[idx[0]]
    return eff.astype(np.int64), T[idx]


def _triples(frames: np.ndarray, max_gap: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices i of samples (i, i+1, i+2) with gaps <= max_gap, and the time fraction w."""
    if len(frames) < 3:
        return np.zeros(0, dtype=int), np.zeros(0)
    g1 = np.diff(frames)[:-1]
    g2 = np.diff(frames)[1:]
    i = np.flatnonzero((g1 <= max_gap) & (g2 <= max_gap))
    w = g1[i] / (g1[i] + g2[i])
    return i, w


def _second_differences(frames: np.ndarray, T: np.ndarray, max_gap: int,
                        position_only: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
    """Normalised second differences of a pose series (n, 4, 4) over consecutive frames.

    Returns translation residuals (m, 3) (in T's parent frame) and rotation residuals
    (m, 3) (rotation vectors in the local frame of the middle sample), each with the
    covariance of the per-sample noise; None for rotations when ``position_only``.
    """
    i, w = _triples(frames, max_gap)
    norm = np.sqrt(1.0 + (1.0 - w) ** 2 + w ** 2)[:, None]
    p = T[:, :3, 3]
    et = (p[i + 1] - ((1.0 - w)[:, None] * p[i] + w[:, None] * p[i + 2])) / norm
    if position_only:
        return et, None
    R = Rotation.from_matrix(T[:, :3, :3])
    R0, R1, R2 = R[i], R[i + 1], R[i + 2]
    interp = R0 * Rotation.from_rotvec((R0.inv() * R2).as_rotvec() * w[:, None])
    er = (interp.inv() * R1).as_rotvec() / norm
    return et, er


def _robust_cov(e: np.ndarray, level: float = 0.975) -> np.ndarray:
    """Robust covariance (p, p) of zero-mean residuals (m, p).

    Iteratively trimmed: start from the per-axis MAD, keep the samples whose squared
    Mahalanobis distance is within ``chi2.ppf(level, p)``, re-estimate with the
    consistency factor of a truncated Gaussian (``chi2.cdf(c, p + 2) / level``),
    repeat. Outliers (flips) beyond the cut do not inflate it. (sklearn's ``MinCovDet``
    gives the same here, slower.)
    """
    e = np.asarray(e, dtype=np.float64)
    p = e.shape[1]
    s = 1.4826 * np.median(np.abs(e), axis=0)
    tiny = 1e-24 + 1e-12 * float(np.max(s) ** 2 if len(s) else 0.0)
    cov = np.diag(s ** 2 + tiny)
    c2 = chi2.ppf(level, p)
    factor = chi2.cdf(c2, p + 2) / level
    for _ in range(6):
        d2 = np.sum(_whiten(e, cov) ** 2, axis=1)
        keep = d2 <= c2
        if keep.sum() <= p:
            break
        new = e[keep].T @ e[keep] / keep.sum() / factor + np.eye(p) * tiny
        if np.allclose(new, cov, rtol=1e-4, atol=0.0):
            cov = new
            break
        cov = new
    return 0.5 * (cov + cov.T)


def marker_noise(frames: np.ndarray, T: np.ndarray, cfg: GroupingConfig,
                 position_only: bool) -> MarkerNoise | None:
    """Noise of one marker's own track from its second differences.

    Parameters
    ----------
    frames : ndarray of shape (k,), int
        Frames of the observations, ascending.
    T : ndarray of shape (k, 4, 4)
        ``cam_T_marker`` in those frames, metres.
    cfg : GroupingConfig
        ``min_common_frames`` (fewest second differences) and ``max_gap_frames``.
    position_only : bool
        The poses carry no orientation (``rot_rad`` is then 0).

    Returns
    -------
    MarkerNoise or None
        None when the track has too few consecutive frames.
    """
    fu, Tu = _dedupe(frames, T)
    if len(fu) >= cfg.min_common_frames:
        frames, T = fu, Tu
    et, er = _second_differences(frames, T, cfg.max_gap_frames, position_only)
    if len(et) < cfg.min_common_frames:
        return None
    pos_m = float(np.sqrt(np.trace(_robust_cov(et)) / 3.0))
    rot_rad = 0.0 if er is None else float(np.sqrt(np.trace(_robust_cov(er)) / 3.0))
    return MarkerNoise(pos_m=pos_m, rot_rad=rot_rad, n_samples=len(et))


def _whiten(r: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Residuals (n, p) in units of the noise: L^-1 r with cov = L L^T."""
    L = np.linalg.cholesky(cov)
    return np.linalg.solve(L, r.T).T


@functools.lru_cache(maxsize=512)
def _largest_root_null(p: int, m: int, nu: int, n_draws: int = 20000) -> np.ndarray:
    """Sorted null draws of the largest eigenvalue of S_nu^-1 S_m (Roy's largest root).

    S_m and S_nu are independent Wishart(I_p) sample covariances with m and nu degrees of
    freedom: the spread of m whitened residuals and the noise estimate. The largest
    eigenvalue over all directions is larger than any one direction's F variable, so its
    quantiles are drawn by Monte Carlo (seeded, deterministic).
    """
    rng = np.random.default_rng(p * 1_000_003 + m * 1009 + nu)

    def bartlett(df: int) -> np.ndarray:
        # Wishart(I_p, df) / df via the Bartlett decomposition A = L L^T (scipy's method)
        L = np.zeros((n_draws, p, p))
        idx = np.arange(p)
        L[:, idx, idx] = np.sqrt(rng.chisquare(df - idx, size=(n_draws, p)))
        low = np.tril_indices(p, -1)
        L[:, low[0], low[1]] = rng.standard_normal((n_draws, len(low[0])))
        return L @ np.swapaxes(L, 1, 2) / df

    a, b = bartlett(m), bartlett(nu)
    lam = np.linalg.eigvals(np.linalg.solve(b, a)).real.max(axis=1)
    return np.sort(lam)


def _largest_root_test(lam: float, p: int, m: int, nu: float, level: float
                       ) -> tuple[float, float]:
    """Threshold (the ``level`` quantile) and p-value of a largest-root statistic."""
    # on a geometric grid (steps of about 5 %) so that the Monte Carlo draws are cached
    m = int(round(1.05 ** round(np.log(max(m, p)) / np.log(1.05))))
    nu = int(round(1.05 ** round(np.log(max(nu, p + 1)) / np.log(1.05))))
    if p == 1:
        return float(f.ppf(level, m, nu)), float(f.sf(lam, m, nu))
    null = _largest_root_null(p, m, nu)
    thr = float(np.quantile(null, level))
    pval = (len(null) - np.searchsorted(null, lam) + 1) / (len(null) + 1)
    return thr, float(pval)


def _spread_tests(r: np.ndarray, inlier: np.ndarray, cov: np.ndarray, res: float, nu: float,
                  cfg: GroupingConfig) -> tuple[SpreadTest, SpreadTest | None]:
    """Per-frame and slow-motion (None if not run) spread tests of residuals r (n, p)."""
    p = r.shape[1]
    eye = np.eye(p) * (res ** 2 + 1e-18)
    z = _whiten(r[inlier], cov + eye)
    m = len(z)
    lam = float(np.linalg.eigvalsh(z.T @ z / max(m, 1))[-1]) if m else np.inf
    test = SpreadTest(lam, *_largest_root_test(lam, p, m, nu, cfg.level))
    nb = int(cfg.n_blocks)
    w = m // nb if nb else 0
    if not (nb >= 3 and w >= 2):
        return test, None
    rb = r[inlier][: nb * w].reshape(nb, w, p).mean(axis=1)
    zb = _whiten(rb, cov / w + eye)
    lam_b = float(np.linalg.eigvalsh(zb.T @ zb / nb)[-1])
    return test, SpreadTest(lam_b, *_largest_root_test(lam_b, p, nb, nu, cfg.level))


def _longest_run(mask: np.ndarray) -> int:
    """Length of the longest run of True in a bool array."""
    if not mask.any():
        return 0
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return int(np.max(np.flatnonzero(d == -1) - np.flatnonzero(d == 1)))


def pair_test(fa: np.ndarray, Ta: np.ndarray, fb: np.ndarray, Tb: np.ndarray,
              noise_a: MarkerNoise | None, noise_b: MarkerNoise | None, cfg: GroupingConfig,
              position_only: bool) -> PairTest:
    """Rigidity test of marker b relative to marker a (see the module docstring).

    Parameters
    ----------
    fa, fb : ndarray of shape (ka,), (kb,), int
        Frames in which a and b were seen, ascending.
    Ta, Tb : ndarray of shape (ka, 4, 4), (kb, 4, 4)
        ``cam_T_a`` and ``cam_T_b`` in those frames, metres.
    noise_a, noise_b : MarkerNoise or None
        The markers' own noise, the fallback when the pair has too few consecutive
        common frames to measure the noise of its relative pose.
    cfg : GroupingConfig
        Test settings.
    position_only : bool
        The poses carry no orientation: test the distance between the markers.
    """
    common, ia, ib = np.intersect1d(fa, fb, assume_unique=True, return_indices=True)
    n_common = n = len(common)
    if n < cfg.min_common_frames:
        return PairTest(n_common=n_common, status="unknown")
    if position_only:
        d = np.linalg.norm(Tb[ib, :3, 3] - Ta[ia, :3, 3], axis=1)[:, None]
        mean = _robust_vector_mean(d)
        r_list = [("pos", d - mean, cfg.resolution_m)]
        i, w = _triples(common, cfg.max_gap_frames)
        e = (d[i + 1] - ((1 - w)[:, None] * d[i] + w[:, None] * d[i + 2])) \
            / np.sqrt(1 + (1 - w) ** 2 + w ** 2)[:, None]
        m_e = len(e)
        covs = {"pos": _robust_cov(e) if m_e >= cfg.min_common_frames else None}
        if covs["pos"] is None and noise_a is not None and noise_b is not None:
            covs["pos"] = np.eye(1) * (noise_a.pos_m ** 2 + noise_b.pos_m ** 2)
            m_e = min(noise_a.n_samples, noise_b.n_samples)
        a_T_b = make_transforms(None, np.array([[0.0, 0.0, float(mean[0])]]))[0]
    else:
        rel = relative(Ta[ia], Tb[ib])
        common_u, rel_u = _dedupe(common, rel)
        if len(common_u) >= cfg.min_common_frames:  # else (almost) constant: keep all
            common, rel = common_u, rel_u
            n = len(common)
        rots = Rotation.from_matrix(rel[:, :3, :3])
        R_mean = _robust_rotation_mean(rots)
        t = rel[:, :3, 3]
        t_mean = _robust_vector_mean(t)
        r_list = [("pos", t - t_mean, cfg.resolution_m),
                  ("rot", (R_mean.inv() * rots).as_rotvec(), cfg.resolution_rad)]
        et, er = _second_differences(common, rel, cfg.max_gap_frames)
        m_e = len(et)
        if m_e >= cfg.min_common_frames:
            covs = {"pos": _robust_cov(et), "rot": _robust_cov(er)}
        elif noise_a is not None and noise_b is not None:
            lever = float(np.linalg.norm(t_mean))
            covs = {"pos": np.eye(3) * (noise_a.pos_m ** 2 + noise_b.pos_m ** 2
                                        + (noise_a.rot_rad * lever) ** 2),
                    "rot": np.eye(3) * (noise_a.rot_rad ** 2 + noise_b.rot_rad ** 2)}
            m_e = min(noise_a.n_samples, noise_b.n_samples)
        else:
            covs = {"pos": None, "rot": None}
        a_T_b = make_transforms(R_mean, t_mean[None])[0]
    if any(c is None for c in covs.values()):
        return PairTest(n_common=n_common, status="unknown",
                        reason="noise could not be estimated (too few consecutive frames)")
    nu = max(m_e / 2.0, 4.0)
    cut = chi2.ppf(cfg.outlier_level, r_list[0][1].shape[1])
    outlier = np.zeros(n, dtype=bool)
    for key, r, res in r_list:
        cov = covs[key] + np.eye(r.shape[1]) * (res ** 2 + 1e-18)
        outlier |= np.sum(_whiten(r, cov) ** 2, axis=1) > cut
    inlier = ~outlier
    frac = float(outlier.mean())
    run = _longest_run(outlier)
    rigid = (frac <= cfg.max_outlier_fraction and run <= cfg.max_outlier_run
             and inlier.sum() >= 3)
    # per component: noise (per-axis RMS), spread over the inliers, both tests
    result: dict[str, tuple[float, float, SpreadTest | None, SpreadTest | None]] = {}
    for key, r, res in r_list:
        cov = covs[key]
        noise = float(np.sqrt(np.trace(cov) / cov.shape[0]))
        ri = r[inlier] if inlier.any() else r
        spread = float(np.sqrt(np.mean(np.sum(ri ** 2, axis=1)) / r.shape[1]))
        test = block = None
        if inlier.sum() >= 3:
            test, block = _spread_tests(r, inlier, cov, res, nu, cfg)
            rigid = rigid and test.passed and (block is None or block.passed)
        result[key] = (noise, spread, test, block)
    pos = result["pos"]
    rot = result.get("rot", (None, None, None, None))
    return PairTest(
        n_common=n_common, status="rigid" if rigid else "moving", a_T_b=a_T_b,
        n_noise=int(m_e), outlier_fraction=frac, outlier_run=run,
        pos_noise_m=pos[0], pos_spread_m=pos[1], pos_test=pos[2], pos_block_test=pos[3],
        rot_noise_rad=rot[0], rot_spread_rad=rot[1], rot_test=rot[2], rot_block_test=rot[3])
