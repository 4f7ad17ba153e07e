"""Closed-form geometry of hinge hypotheses, shared by the rotational and helical fits.

A hinge turns a pose (p0, R0) about the line (``center``, unit ``axis``) in the parent
frame (metres, radians): the most likely angle of each observation, the pose errors at
it, hypotheses from pairs of poses, the radius cap and the latent window.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.geometry import (
    cross,
    make_transforms,
    perpendicular_basis,
    rot_about,
    rotation_angle,
    skew,
)
from vision_artic.learning.models.robust import sample_tuples

#: Largest radius [m] a fit may return; a straight motion (a drawer) fits a circle of
#: this radius instead of an unbounded one.
MAX_RADIUS_M = 100.0
TWO_PI = 2.0 * math.pi


def noise_weights(sp: float, sr: float, position_only: bool) -> tuple[float, float]:
    """Weights (wp, wr) of the squared position [m] and Frobenius rotation errors of a
    hinge's angle for noise scales ``sp`` [m] and ``sr`` [rad] (wr 0: positions alone)."""
    return 1.0 / sp**2, (0.0 if position_only else 0.5 / sr**2)


def hinge_terms(axis: np.ndarray, center: np.ndarray, p0: np.ndarray,
                 R0: np.ndarray | None, p: np.ndarray, R: np.ndarray | None
                 ) -> dict[str, np.ndarray]:
    """Coefficients (k, m) of the fit of m observations to k hinge hypotheses.

    Hypothesis j turns the pose (``p0[j]``, ``R0[j]``) about the line through
    ``center[j]`` along unit ``axis[j]`` (all (k, 3) / (k, 3, 3)); observations are
    ``p`` (m, 3) and ``R`` (m, 3, 3) or None. With v = p0 - c and w = p - c, by
    Rodrigues' formula the turned pose at angle t agrees with the observation as

        w . R_n(t) v = cos t ap + sin t bp + hh,    tr(R_hat(t)^T R) = cos t ar + sin t br + cr

    with ap = w.v - (n.w)(n.v), bp = w.(n x v), hh = (n.w)(n.v) and, for M = R R0^T,
    ar = tr M - n^T M n, br = n . vee(M - M^T), cr = n^T M n. Each is a matrix product
    over the flattened observations, so no (k, m, 3, 3) stack is formed. Also ``vv`` =
    |v|^2 (k, 1) and ``ww`` = |w|^2 (k, m); the rotation terms only when R and R0 are
    given.
    """
    v = p0 - center
    nv = np.sum(axis * v, axis=-1)
    nw = p @ axis.T - np.sum(axis * center, axis=-1)  # (m, k)
    wv = p @ v.T - np.sum(center * v, axis=-1)
    nxv = cross(axis, v)
    bp = p @ nxv.T - np.sum(center * nxv, axis=-1)
    ww = (np.sum(p * p, axis=-1)[:, None] - 2.0 * p @ center.T
          + np.sum(center * center, axis=-1))
    hh = nw * nv
    out = {"ap": (wv - hh).T, "bp": bp.T, "hh": hh.T, "ww": ww.T,
           "vv": np.sum(v * v, axis=-1)[:, None]}
    if R is not None and R0 is not None:
        k, m = len(axis), len(R)
        Rf = R.reshape(m, 9)
        tr = Rf @ R0.reshape(k, 9).T
        # n^T R R0^T n = R : (n (R0^T n)^T);  n . vee(M - M^T) = R : ([n]x R0)
        u = np.einsum("kji,kj->ki", R0, axis)
        cr = Rf @ (axis[:, :, None] * u[:, None, :]).reshape(k, 9).T
        br = Rf @ (skew(axis) @ R0).reshape(k, 9).T
        out.update(ar=(tr - cr).T, br=br.T, cr=cr.T)
    return out


def angles_from(terms: dict[str, np.ndarray], wp: float, wr: float) -> np.ndarray:
    """Most likely angles (k, m) [rad] from :func:`hinge_terms`: the minimiser of
    ``wp |p_hat - p|^2 + wr ||R_hat - R||_F^2``, both ``const - 2 (a cos + b sin)``, is
    ``atan2(b, a)`` with the terms' a and b summed (positions alone without rotation
    terms or with ``wr = 0``)."""
    a, b = wp * terms["ap"], wp * terms["bp"]
    if wr > 0 and "ar" in terms:
        a, b = a + wr * terms["ar"], b + wr * terms["br"]
    return np.arctan2(b, a)


def squared_distance(terms: dict[str, np.ndarray], c: np.ndarray, s: np.ndarray
                     ) -> np.ndarray:
    """Squared position error [m^2] (k, m) at angles of cosine ``c`` and sine ``s``
    (k, m), from :func:`hinge_terms` (a difference of squares: may dip below 0)."""
    return terms["vv"] + terms["ww"] - 2.0 * (c * terms["ap"] + s * terms["bp"] + terms["hh"])


def orientation_error(terms: dict[str, np.ndarray], c: np.ndarray, s: np.ndarray
                      ) -> np.ndarray:
    """Orientation error [rad] (k, m) at angles of cosine ``c`` and sine ``s`` (k, m),
    from the rotation terms of :func:`hinge_terms`."""
    tr = c * terms["ar"] + s * terms["br"] + terms["cr"]
    return np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))


def errors_at(terms: dict[str, np.ndarray], theta: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray | None]:
    """Position [m] and orientation [rad] errors (k, m) at angles ``theta`` (k, m), from
    :func:`hinge_terms` (orientation None without its rotation terms). The position
    error is the root of a difference of squares: good to about 1e-8 m, for scoring
    hypotheses against noise thresholds, not for noise-free data."""
    c, s = np.cos(theta), np.sin(theta)
    e_p = np.sqrt(np.maximum(squared_distance(terms, c, s), 0.0))
    if "ar" not in terms:
        return e_p, None
    return e_p, orientation_error(terms, c, s)


def hinge_angles(axis: np.ndarray, center: np.ndarray, p0: np.ndarray, R0: np.ndarray | None,
            p: np.ndarray, R: np.ndarray | None, wp: float, wr: float) -> np.ndarray:
    """Most likely rotation angles (k, m) [rad] of observations for k hinge hypotheses
    (see :func:`hinge_terms` and :func:`angles_from`); ``wr = 0`` or ``R is None``:
    positions alone."""
    use_R = wr > 0 and R is not None and R0 is not None
    return angles_from(hinge_terms(axis, center, p0, R0 if use_R else None, p,
                                     R if use_R else None), wp, wr)


def hinge_poses(axis: np.ndarray, center: np.ndarray, p0: np.ndarray, R0: np.ndarray,
             theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (k, m, 3) and rotations (k, m, 3, 3) at angles ``theta`` (k, m)."""
    Rn = rot_about(axis[:, None, :], theta)
    pos = center[:, None, :] + np.einsum("kmij,kj->kmi", Rn, p0 - center)
    return pos, Rn @ R0[:, None]


def cap_center(axis: np.ndarray, center: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Centres (k, 3) moved towards ``ref`` (k, 3) so no radius exceeds MAX_RADIUS_M."""
    d = ref - center
    d_in = d - np.sum(d * axis, axis=-1, keepdims=True) * axis
    r = np.linalg.norm(d_in, axis=-1, keepdims=True)
    scale = np.where(r > MAX_RADIUS_M, 1.0 - MAX_RADIUS_M / np.maximum(r, 1e-300), 0.0)
    return center + scale * d_in


def cap_hinge(axis: np.ndarray, center: np.ndarray, p0: np.ndarray, ref: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Centre and angle-0 position of one hinge whose radius is capped at MAX_RADIUS_M.

    A straight motion drives the least-squares radius towards infinity; the capped
    circle stays tangent to the motion at ``ref`` (the mean position of the data, so
    the circle deviates least from the line over the data), and ``p0`` moves radially
    onto it (by about L^2 / (2 MAX_RADIUS_M) for p0 at a distance L from ``ref``).
    """
    d = ref - center
    d_in = d - np.dot(d, axis) * axis
    r = float(np.linalg.norm(d_in))
    if not r > MAX_RADIUS_M:
        return center, p0
    center = center + (1.0 - MAX_RADIUS_M / r) * d_in
    u = p0 - center
    u_in = u - np.dot(u, axis) * axis
    return center, p0 + (MAX_RADIUS_M / np.linalg.norm(u_in) - 1.0) * u_in


def latent_window(phi: np.ndarray, cut: float) -> np.ndarray:
    """Angles ``phi`` [rad] mapped into the window [cut, cut + 2 pi)."""
    return cut + np.mod(phi - cut, TWO_PI)


def gap_cuts(phi: np.ndarray, k: int) -> np.ndarray:
    """Window cuts (<= k,) in (-2 pi, 0] in the middle of the k largest gaps between
    angles ``phi`` (m,) [rad], largest first."""
    a = np.sort(np.mod(phi, TWO_PI))
    gaps = np.diff(np.r_[a, a[0] + TWO_PI])
    order = np.argsort(-gaps, kind="stable")[:k]
    g = np.mod(a[order] + 0.5 * gaps[order], TWO_PI)
    return np.where(g > 0, g - TWO_PI, 0.0)


def cut_in_largest_gap(phi: np.ndarray) -> float:
    """A cut angle in (-2 pi, 0] in the middle of the largest gap between angles ``phi``."""
    return float(gap_cuts(phi, 1)[0])


def windowed(phi: np.ndarray, rank: int = 0) -> np.ndarray:
    """Angles (k, m) [rad], each row unwrapped into a 2 pi window cut in the middle of
    its ``rank``-th largest gap (0: the largest; as :func:`gap_cuts` for one row)."""
    a = np.sort(np.mod(phi, TWO_PI), axis=1)
    gaps = np.diff(np.concatenate([a, a[:, :1] + TWO_PI], axis=1), axis=1)
    i = np.argsort(-gaps, axis=1, kind="stable")[:, min(rank, a.shape[1] - 1)]
    rows = np.arange(len(a))
    g = np.mod(a[rows, i] + 0.5 * gaps[rows, i], TWO_PI)
    cut = np.where(g > 0, g - TWO_PI, 0.0)[:, None]
    return cut + np.mod(phi - cut, TWO_PI)


def left_jacobian(phi: np.ndarray) -> np.ndarray:
    """Left Jacobian (3, 3) of SO(3) at rotation vector ``phi`` [rad]: the derivative of
    ``exp([phi])`` along ``d phi`` is ``[J_l(phi) d phi]x exp([phi])``."""
    t = float(np.linalg.norm(phi))
    K = skew(phi)
    if t < 1e-4:
        return np.eye(3) + 0.5 * K + K @ K / 6.0
    return np.eye(3) + (1.0 - math.cos(t)) / t**2 * K + (t - math.sin(t)) / t**3 * (K @ K)


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` of two 3-vectors (3,) (cheaper than ``np.cross`` for one pair)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def exp_so3(w: np.ndarray) -> np.ndarray:
    """``exp([w]x)`` (3, 3) of a rotation vector ``w`` (3,) [rad] (Rodrigues' formula;
    its series below 1e-4 rad)."""
    t2 = float(w @ w)
    K = skew(w)
    if t2 < 1e-8:
        return np.eye(3) + K + 0.5 * (K @ K)
    t = math.sqrt(t2)
    return np.eye(3) + (math.sin(t) / t) * K + ((1.0 - math.cos(t)) / t2) * (K @ K)


def hinge_frame(axis: np.ndarray, center: np.ndarray, p0: np.ndarray
                 ) -> tuple[float, np.ndarray]:
    """The radius [m] of the child origin ``p0`` (3,) about the line (``center``, unit
    ``axis``) and the hinge frame (4, 4) ``[R_c(n), c]``: origin ``center``, z = axis, x
    towards ``p0``."""
    d = p0 - center
    d_in = d - np.dot(d, axis) * axis
    radius = float(np.linalg.norm(d_in))
    x = d_in / radius if radius > 1e-12 else perpendicular_basis(axis)[0]
    return radius, make_transforms(np.column_stack([x, cross(axis, x), axis]), center)[0]



def hinge_errors(axis: np.ndarray, center: np.ndarray, p0: np.ndarray, R0: np.ndarray,
                 p: np.ndarray, R: np.ndarray | None, wp: float, wr: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Position [m] and orientation [rad] errors (m,) of one hinge (``axis`` (3,),
    ``center`` (3,), ``p0`` (3,), ``R0`` (3, 3)) at the most likely angles of ``p``
    (m, 3), ``R`` (m, 3, 3) or None (orientation errors 0), from the predicted poses:
    precise down to the errors of noise-free data."""
    th = hinge_angles(axis[None], center[None], p0[None], R0[None], p, R, wp, wr)
    pos, rot = hinge_poses(axis[None], center[None], p0[None], R0[None], th)
    e_p = np.linalg.norm(pos[0] - p, axis=1)
    e_r = np.zeros(len(p)) if R is None else rotation_angle(rot[0], R)
    return e_p, e_r


def pair_hinges(p: np.ndarray, R: np.ndarray, rng: np.random.Generator, trials: int,
                keep: int) -> tuple[np.ndarray, ...] | None:
    """Turn axes from pairs of poses: of ``trials`` random pairs (a, b) of observations
    (positions ``p`` (m, 3) [m], rotations ``R`` (m, 3, 3)), the ``keep`` with the
    largest relative rotation ``M = R_b R_a^T`` (above 1e-6 rad).

    Returns ``(a, axis, angle, rhs, center)`` (k,), (k, 3), (k,) [rad], (k, 3) [m],
    (k, 3) [m]: the axis is the direction of M's rotation vector, ``rhs = t_b - M t_a``
    and the centre the least-squares solution of ``(I - M) c = rhs`` capped at
    :data:`MAX_RADIUS_M` from ``p[a]``; None without such a pair.
    """
    pairs = sample_tuples(len(p), 2, trials, rng)
    if not len(pairs):
        return None
    a, b = pairs[:, 0], pairs[:, 1]
    M = R[b] @ np.swapaxes(R[a], 1, 2)
    rv = Rotation.from_matrix(M).as_rotvec()
    ang = np.linalg.norm(rv, axis=1)
    order = np.argsort(-ang, kind="stable")[:keep]
    order = order[ang[order] > 1e-6]
    if not len(order):
        return None
    a, b, M, ang = a[order], b[order], M[order], ang[order]
    ax = rv[order] / ang[:, None]
    rhs = p[b] - np.einsum("kij,kj->ki", M, p[a])
    c = np.einsum("kij,kj->ki", np.linalg.pinv(np.eye(3) - M, rcond=1e-9), rhs)
    return a, ax, ang, rhs, cap_center(ax, c, p[a])
