"""Screw geometry of the helical fit: the most likely angle of each observation, the
predicted poses, the latent window, the least-squares refinement, and the quick test
for an advance along the axis.

A screw turns a pose (p0 (3,) [m], R0 (3, 3)) about the line (point ``c`` (3,) [m],
unit axis ``n`` (3,)) of the parent frame by an angle t [rad] and advances it ``h t``
metres along ``n`` (pitch ``h`` [m/rad]); observations are positions ``p`` (m, 3) [m]
and rotations ``R`` (m, 3, 3) or None, weighted by ``wp``, ``wr``
(:func:`~vision_artic.learning.models.hinge.noise_weights`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from vision_artic.geometry import perpendicular_basis, rot_about, vee_antisym
from vision_artic.learning.models.hinge import (
    TWO_PI,
    cut_in_largest_gap,
    exp_so3,
    gap_cuts,
    hinge_angles,
    hinge_terms,
    noise_weights,
)
from vision_artic.learning.models.robust import evenly_spaced, robust_scale

#: Newton steps of each observation's latent angle after its closed-form start.
NEWTON_STEPS = 3
#: Gaps between the training angles tried for the latent window (see :func:`screw_cut`).
GAPS_TRIED = 3


def screw_test(parent_T_child: np.ndarray) -> tuple[float, float, float]:
    """A quick look for an advance along the turning axis: (pitch [m/rad], its standard
    error, the spread [rad] of the angles) of observations (n, 4, 4).

    The axis is the principal direction of the rotation vectors of the orientations
    relative to their mean, the angle of each its turn about that axis from the mean;
    the advance (the position along the axis) is regressed by least squares
    on the angle, its cosine and its sine (a tilted estimate of the axis makes the
    advance of a hinge go as a sinusoid of the angle, not as the angle), the error from
    the residuals' robust scale."""
    T = parent_T_child
    R = T[:, :3, :3]
    mean = Rotation.from_matrix(R).mean()
    r = (Rotation.from_matrix(R) * mean.inv()).as_rotvec()
    rc = r - r.mean(axis=0)
    _, sv, vt = np.linalg.svd(rc, full_matrices=False)
    n = vt[0]
    # the angle about n of each orientation from the mean (a turn of more than pi wraps
    # the rotation vectors), unwrapped in a window cut in the largest gap
    M = R @ mean.as_matrix().T
    co = 0.5 * (np.trace(M, axis1=1, axis2=2) - np.einsum("i,nij,j->n", n, M, n))
    si = 0.5 * (vee_antisym(M) @ n)
    phi = np.arctan2(si, co)
    t = cut_in_largest_gap(phi) + np.mod(phi - cut_in_largest_gap(phi), TWO_PI)
    spread = float(np.std(t))
    a = T[:, :3, 3] @ n
    X = np.column_stack([np.ones_like(t), t, np.cos(t), np.sin(t)])
    coef, *_ = np.linalg.lstsq(X, a, rcond=None)
    res = a - X @ coef
    s = robust_scale(res, 1)
    try:
        cov = np.linalg.inv(X.T @ X)
    except np.linalg.LinAlgError:
        return float(coef[1]), math.inf, spread
    return float(coef[1]), float(s * math.sqrt(max(cov[1, 1], 0.0))), spread


def screw_latents(n: np.ndarray, c: np.ndarray, h: float, p0: np.ndarray, R0: np.ndarray,
                  p: np.ndarray, R: np.ndarray | None, wp: float, wr: float, cut: float
                  ) -> np.ndarray:
    """Most likely angles (m,) [rad] of observations ``p`` (m, 3), ``R`` (m, 3, 3) or
    None under the screw (axis n, point c, pitch h, T0 = (p0, R0)), weights wp, wr: the
    closed-form angle of the turn alone in the window [cut, cut + 2 pi), then
    :data:`NEWTON_STEPS` Newton steps with the advance."""
    use_R = wr > 0 and R is not None
    terms = hinge_terms(n[None], c[None], p0[None], R0[None] if use_R else None, p,
                         R if use_R else None)
    a, b = wp * terms["ap"][0], wp * terms["bp"][0]
    if use_R:
        a, b = a + wr * terms["ar"][0], b + wr * terms["br"][0]
    phi = np.arctan2(b, a)
    d = p @ n - float(n @ p0)  # observed advance from T0
    t = cut + np.mod(phi - cut, TWO_PI)
    for _ in range(NEWTON_STEPS):
        co, s = np.cos(t), np.sin(t)
        g = -2.0 * wp * h * (d - h * t) + 2.0 * (a * s - b * co)
        H = 2.0 * wp * h * h + 2.0 * (a * co + b * s)
        step = np.where(H > 1e-12, g / np.where(H > 1e-12, H, 1.0), 0.0)
        t = t - np.clip(step, -0.5, 0.5)
    return t


def screw_poses(n: np.ndarray, c: np.ndarray, h: float, p0: np.ndarray, R0: np.ndarray,
                t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (m, 3) and rotations (m, 3, 3) of the screw at angles t (m,)."""
    Rn = rot_about(n, t)
    pos = c + (Rn @ (p0 - c)) + (h * t)[:, None] * n
    return pos, Rn @ R0


def screw_errors(n: np.ndarray, c: np.ndarray, h: float, p0: np.ndarray, R0: np.ndarray,
                 p: np.ndarray, R: np.ndarray | None, cut: float, wp: float, wr: float
                 ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Position [m] and orientation [rad] errors (m,) (orientation None without ``R``)
    and the latent angles (m,) of the observations under the screw."""
    t = screw_latents(n, c, h, p0, R0, p, R, wp, wr, cut)
    pos, rot = screw_poses(n, c, h, p0, R0, t)
    e_p = np.linalg.norm(pos - p, axis=1)
    if R is None:
        return e_p, None, t
    tr = np.einsum("mij,mij->m", rot, R)
    return e_p, np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0)), t


def screw_cut(n: np.ndarray, c: np.ndarray, h: float, p0: np.ndarray, R0: np.ndarray,
              p: np.ndarray, R: np.ndarray | None, cut: float, wp: float, wr: float,
              threshold: float) -> float:
    """The 2 pi window's lower end for the angles of ``p``, ``R`` (all the
    observations: the gaps between a few inliers are no guide): in the middle of one
    of the :data:`GAPS_TRIED` largest gaps between them, the one whose unwrapped
    angles best explain the advances (a quadratic cost truncated at ``threshold`` [m];
    the largest gap when the pitch is 0; ``cut`` without angles). Sampled sparsely, a
    motion of most of a turn has gaps between samples as wide as the one it never
    covers; the advance tells them apart."""
    phi = hinge_angles(n[None], c[None], p0[None], R0[None], p, R, wp, wr)[0]
    if not len(phi):
        return cut
    cuts = gap_cuts(phi, GAPS_TRIED)
    if h == 0.0 or len(cuts) == 1:
        return float(cuts[0])
    d = p @ n - float(n @ p0)
    thr = threshold**2
    costs = [float(np.sum(np.minimum((d - h * (k + np.mod(phi - k, TWO_PI))) ** 2, thr)))
             for k in cuts]
    return float(cuts[int(np.argmin(costs))])


def screw_pitch(n: np.ndarray, c: np.ndarray, p0: np.ndarray, R0: np.ndarray,
                p: np.ndarray, R: np.ndarray | None, wp: float, wr: float, threshold: float
                ) -> tuple[float, np.ndarray]:
    """The pitch [m/rad] of a screw about the line (c, n) through T0 = (p0, R0) by least
    squares over all observations ``p``, ``R``, and T0's position moved along ``n`` to
    the fitted advance at angle 0: the observed advance regressed on the angle of the
    turn alone, unwrapped in each window of :data:`GAPS_TRIED` largest gaps, the
    window whose fit has the lowest quadratic cost truncated at ``threshold`` [m] kept.
    (One pair of observations fixes an axis well but its pitch poorly: the advance of
    a small turn over its angle.)"""
    phi = hinge_angles(n[None], c[None], p0[None], R0[None], p, R, wp, wr)[0]
    d = p @ n - float(n @ p0)
    if len(phi) < 3:
        return 0.0, p0
    best = (math.inf, 0.0, 0.0)
    for k in gap_cuts(phi, GAPS_TRIED):
        t = k + np.mod(phi - k, TWO_PI)
        X = np.column_stack([np.ones_like(t), t])
        coef, *_ = np.linalg.lstsq(X, d, rcond=None)
        cost = float(np.sum(np.minimum((d - X @ coef) ** 2, threshold**2)))
        if cost < best[0]:
            best = (cost, float(coef[1]), float(coef[0]))
    _, h, a = best
    return h, p0 + a * n


def refine_screw(n0: np.ndarray, c0: np.ndarray, h0: float, p00: np.ndarray,
                 R00: np.ndarray, p: np.ndarray, R: np.ndarray | None, cut: float, *,
                 sigma_position: float, sigma_orientation: float, position_only: bool,
                 samples: int, ftol: float) -> tuple:
    """Least-squares refinement (``soft_l1`` loss, ``least_squares``' ``ftol``) of one
    screw on inliers ``p``, ``R`` (up to ``samples``, evenly spaced), residuals scaled by
    the noise measured at the start; returns the screw (n, c, h, p0, R0) and the
    standard error [m/rad] of its pitch."""
    idx = evenly_spaced(len(p), samples)
    p, R = p[idx], (None if R is None else R[idx])
    e_p, e_r, _ = screw_errors(n0, c0, h0, p00, R00, p, R, cut,
                               *noise_weights(sigma_position, sigma_orientation,
                                              position_only))
    sp = max(robust_scale(e_p, 3), 1e-3 * sigma_position, 1e-9)
    sr = 1.0 if e_r is None else max(robust_scale(e_r, 3), 1e-3 * sigma_orientation, 1e-9)
    wp, wr = noise_weights(sp, sr, position_only)
    u1, u2 = perpendicular_basis(n0)

    def unpack(x):
        m = n0 + x[0] * u1 + x[1] * u2
        n = m / math.sqrt(float(m @ m))
        c = c0 + x[2] * u1 + x[3] * u2
        Q0 = R00 if R is None else exp_so3(x[8:11]) @ R00
        return n, c, h0 + x[4], p00 + x[5:8], Q0

    def residuals(x):
        n, c, h, q0, Q0 = unpack(x)
        t = screw_latents(n, c, h, q0, Q0, p, R, wp, wr, cut)
        pos, rot = screw_poses(n, c, h, q0, Q0, t)
        res = ((pos - p) / sp).ravel()
        if R is None:
            return res
        E = np.swapaxes(rot, 1, 2) @ R
        return np.concatenate([res, (0.5 / sr) * vee_antisym(E).ravel()])

    x0 = np.zeros(8 if R is None else 11)
    with np.errstate(all="ignore"):
        sol = least_squares(residuals, x0, loss="soft_l1", f_scale=2.0, x_scale="jac",
                            max_nfev=40, ftol=ftol)
    x = sol.x if np.all(np.isfinite(sol.x)) else x0
    try:  # the pitch's standard error from the Gauss-Newton covariance (J^T J)^-1, by
        # the SVD of J (its inverse formed directly loses the sign of a tiny variance)
        _, sv, vt = np.linalg.svd(sol.jac, full_matrices=False)
        var = float(np.sum((vt[:, 4] / sv) ** 2)) if sv[-1] > sv[0] * 1e-12 else math.inf
        se = math.sqrt(var) if var > 0 else math.inf
    except (np.linalg.LinAlgError, ValueError):
        se = math.inf
    return (*unpack(x), se)
