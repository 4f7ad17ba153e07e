"""Rotational link: the child turns about a fixed axis of its parent (Eq. 12-13)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation
from sklearn.base import clone

from vision_artic.core.json_values import check_pose, check_unit_axis, is_number, is_vector
from vision_artic.core.link_model import LinkModel
from vision_artic.core.selection_config import (
    DEFAULT_OUTLIER_RATIO,
    DEFAULT_SIGMA_ORIENTATION,
    DEFAULT_SIGMA_POSITION,
)
from vision_artic.core.urdf_types import UrdfJoint
from vision_artic.errors import VisionArticError
from vision_artic.geometry import (
    canonical_sign,
    check_transforms,
    cross,
    make_transforms,
    perpendicular_basis,
    pose_from_json,
    pose_to_json,
    rot_about,
    rotation_angle,
    skew,
    vee_antisym,
)
from vision_artic.learning.models.robust import (
    N_SIGMA,
    RANSAC_SEED,
    evenly_spaced,
    inlier_mask,
    robust_mean_rotation,
    robust_scale,
    sample_tuples,
)
from vision_artic.learning.threads import single_blas_thread
from vision_artic.learning.uncertainty import axis_deviation_deg, line_deviation_mm

if TYPE_CHECKING:
    from vision_artic.core.selection_config import SelectionConfig

#: ``refine_ftol`` of the models fitted in cross-validation folds: the relative decrease
#: of the refinement's robust cost below which ``least_squares`` stops. scipy's default
#: 1e-8 (kept by final models, whose parameters a model file reproduces by refitting)
#: took a third more evaluations and moved no cross-validation cost by more than 0.003
#: nats on the synthetic speed tracks and a sixth of the real logs, measured.
CV_REFINE_FTOL = 1e-5
#: Largest radius [m] a fit may return; a straight motion (a drawer) fits a circle of
#: this radius instead of an unbounded one.
MAX_RADIUS_M = 100.0
_TWO_PI = 2.0 * math.pi


def _hinge_terms(axis: np.ndarray, center: np.ndarray, p0: np.ndarray,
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


def _angles_from(terms: dict[str, np.ndarray], wp: float, wr: float) -> np.ndarray:
    """Most likely angles (k, m) [rad] from :func:`_hinge_terms`: the minimiser of
    ``wp |p_hat - p|^2 + wr ||R_hat - R||_F^2``, both ``const - 2 (a cos + b sin)``, is
    ``atan2(b, a)`` with the terms' a and b summed (positions alone without rotation
    terms or with ``wr = 0``)."""
    a, b = wp * terms["ap"], wp * terms["bp"]
    if wr > 0 and "ar" in terms:
        a, b = a + wr * terms["ar"], b + wr * terms["br"]
    return np.arctan2(b, a)


def _errors_at(terms: dict[str, np.ndarray], theta: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray | None]:
    """Position [m] and orientation [rad] errors (k, m) at angles ``theta`` (k, m), from
    :func:`_hinge_terms` (orientation None without its rotation terms). The position
    error is the root of a difference of squares: good to about 1e-8 m, for scoring
    hypotheses against noise thresholds, not for noise-free data."""
    c, s = np.cos(theta), np.sin(theta)
    d2 = terms["vv"] + terms["ww"] - 2.0 * (c * terms["ap"] + s * terms["bp"] + terms["hh"])
    e_p = np.sqrt(np.maximum(d2, 0.0))
    if "ar" not in terms:
        return e_p, None
    tr = c * terms["ar"] + s * terms["br"] + terms["cr"]
    return e_p, np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))


def _angles(axis: np.ndarray, center: np.ndarray, p0: np.ndarray, R0: np.ndarray | None,
            p: np.ndarray, R: np.ndarray | None, wp: float, wr: float) -> np.ndarray:
    """Most likely rotation angles (k, m) [rad] of observations for k hinge hypotheses
    (see :func:`_hinge_terms` and :func:`_angles_from`); ``wr = 0`` or ``R is None``:
    positions alone."""
    use_R = wr > 0 and R is not None and R0 is not None
    return _angles_from(_hinge_terms(axis, center, p0, R0 if use_R else None, p,
                                     R if use_R else None), wp, wr)


def _predict(axis: np.ndarray, center: np.ndarray, p0: np.ndarray, R0: np.ndarray,
             theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (k, m, 3) and rotations (k, m, 3, 3) at angles ``theta`` (k, m)."""
    Rn = rot_about(axis[:, None, :], theta)
    pos = center[:, None, :] + np.einsum("kmij,kj->kmi", Rn, p0 - center)
    return pos, Rn @ R0[:, None]


def _cap_center(axis: np.ndarray, center: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Centres (k, 3) moved towards ``ref`` (k, 3) so no radius exceeds MAX_RADIUS_M."""
    d = ref - center
    d_in = d - np.sum(d * axis, axis=-1, keepdims=True) * axis
    r = np.linalg.norm(d_in, axis=-1, keepdims=True)
    scale = np.where(r > MAX_RADIUS_M, 1.0 - MAX_RADIUS_M / np.maximum(r, 1e-300), 0.0)
    return center + scale * d_in


def _cap_hinge(axis: np.ndarray, center: np.ndarray, p0: np.ndarray, ref: np.ndarray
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


def _latent(phi: np.ndarray, cut: float) -> np.ndarray:
    """Angles ``phi`` [rad] mapped into the window [cut, cut + 2 pi)."""
    return cut + np.mod(phi - cut, _TWO_PI)


def _cut_in_largest_gap(phi: np.ndarray) -> float:
    """A cut angle in (-2 pi, 0] in the middle of the largest gap between angles ``phi``."""
    a = np.sort(np.mod(phi, _TWO_PI))
    gaps = np.diff(np.r_[a, a[0] + _TWO_PI])
    i = int(np.argmax(gaps))
    g = float(np.mod(a[i] + 0.5 * gaps[i], _TWO_PI))
    return g - _TWO_PI if g > 0 else 0.0


def _left_jacobian(phi: np.ndarray) -> np.ndarray:
    """Left Jacobian (3, 3) of SO(3) at rotation vector ``phi`` [rad]: the derivative of
    ``exp([phi])`` along ``d phi`` is ``[J_l(phi) d phi]x exp([phi])``."""
    t = float(np.linalg.norm(phi))
    K = skew(phi)
    if t < 1e-4:
        return np.eye(3) + 0.5 * K + K @ K / 6.0
    return np.eye(3) + (1.0 - math.cos(t)) / t**2 * K + (t - math.sin(t)) / t**3 * (K @ K)


def _cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` of two 3-vectors (3,) (``np.cross`` costs ten times more on one pair)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _exp_so3(w: np.ndarray) -> np.ndarray:
    """``exp([w]x)`` (3, 3) of a rotation vector ``w`` (3,) [rad] (Rodrigues' formula;
    its series below 1e-4 rad)."""
    t2 = float(w @ w)
    K = skew(w)
    if t2 < 1e-8:
        return np.eye(3) + K + 0.5 * (K @ K)
    t = math.sqrt(t2)
    return np.eye(3) + (math.sin(t) / t) * K + ((1.0 - math.cos(t)) / t2) * (K @ K)


def _hinge_frame(axis: np.ndarray, center: np.ndarray, p0: np.ndarray
                 ) -> tuple[float, np.ndarray]:
    """The radius [m] of the child origin ``p0`` (3,) about the line (``center``, unit
    ``axis``) and the hinge frame (4, 4) ``[R_c(n), c]``: origin ``center``, z = axis, x
    towards ``p0``."""
    d = p0 - center
    d_in = d - np.dot(d, axis) * axis
    radius = float(np.linalg.norm(d_in))
    x = d_in / radius if radius > 1e-12 else perpendicular_basis(axis)[0]
    return radius, make_transforms(np.column_stack([x, cross(axis, x), axis]), center)[0]


class _HingeProblem:
    """The least-squares problem of :meth:`RotationalLink._refine`: residuals and their
    analytic Jacobian over the 10 (7 without orientations) hinge parameters ``x``.

    ``x`` perturbs a reference hinge (``axis``, ``center``, ``p0``, ``R0``): the axis by
    ``x[0:2]`` along the basis (u1, u2) orthogonal to it (then normalised), the centre by
    ``x[2:4]`` in that plane, the pose at angle 0 by ``x[4:7]`` (metres) and
    ``exp([x[7:10]]) R0``. Each observation (``p`` (m, 3), ``R`` (m, 3, 3) or None) sits
    at its closed-form most likely angle (:func:`_angles` with weights ``wp``, ``wr``);
    residuals are the position error over ``sp`` [m] (3 per observation) and, with
    orientations, ``vee(E - E^T) / (2 sr)`` with E the rotation error (``sin`` of its
    angle over ``sr``, 3 per observation). The Jacobian includes the derivative of the
    angles (``atan2(b, a)``) with respect to the parameters.

    Written for the one hinge of a refinement, whose many small evaluations its cost is:
    the turn by each angle applied by Rodrigues' formula to the few vectors it turns
    (no stack of rotation matrices), and in the Jacobian each parameter's tangent used
    where it is non-zero (the angle's derivative moves every column; the axis, centre,
    offset and orientation parameters each move a block of their own).
    """

    def __init__(self, axis, center, p0, R0, p, R, wp, wr, sp, sr):
        self.axis, self.center, self.p0, self.R0 = axis, center, p0, R0
        self.u1, self.u2 = perpendicular_basis(axis)
        self.p, self.R = p, R
        self.Rf = None if R is None else R.reshape(len(R), 9)
        self.wp, self.wr = wp, (wr if R is not None else 0.0)
        self.sp, self.sr = sp, sr
        self.n_params = 7 if R is None else 10
        self._cache = None

    def unpack(self, x):
        """The hinge (axis, centre, p0, R0) of parameters ``x``."""
        m = self.axis + x[0] * self.u1 + x[1] * self.u2
        n = m / math.sqrt(float(m @ m))
        c = self.center + x[2] * self.u1 + x[3] * self.u2
        q0 = self.p0 + x[4:7]
        Q0 = self.R0 if self.R is None else _exp_so3(x[7:10]) @ self.R0
        return n, c, q0, Q0

    def _state(self, x):
        """The hinge of ``x`` and what its residuals and Jacobian share, cached for the
        last ``x`` (``least_squares`` asks for the residuals, then the Jacobian there):
        ``st`` with the hinge (n, c, q0, Q0), v0 = q0 - c, n x v0, n . v0, the angles'
        ``atan2`` terms A, B (m,) (see :func:`_hinge_terms`), their cos and sin, and with
        orientations u = Q0^T n and [n]x Q0."""
        key = x.tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        n, c, q0, Q0 = self.unpack(x)
        v0 = q0 - c
        nxv0 = _cross3(n, v0)
        nv0 = float(n @ v0)
        # observation terms of the angle (see _hinge_terms): w = p - c against n, v0, n x v0
        P = self.p @ np.column_stack([n, v0, nxv0]) - c @ np.column_stack([n, v0, nxv0])
        A = self.wp * (P[:, 1] - P[:, 0] * nv0)
        B = self.wp * P[:, 2]
        st = {"n": n, "c": c, "q0": q0, "Q0": Q0, "v0": v0, "nxv0": nxv0, "nv0": nv0}
        if self.R is not None:
            u = Q0.T @ n
            SQ = skew(n) @ Q0
            # tr(R_n(t) Q0)^T R) = cos t (tr M - n^T M n) + sin t n . vee(M - M^T) + ..
            rt = self.Rf @ np.column_stack([(Q0 - np.outer(n, u)).ravel(), SQ.ravel()])
            A = A + self.wr * rt[:, 0]
            B = B + self.wr * rt[:, 1]
            st.update(u=u, SQ=SQ)
        th = np.arctan2(B, A)
        st.update(A=A, B=B, co=np.cos(th), s=np.sin(th))
        self._cache = (key, st)
        return st

    def _turned(self, st):
        """Positions (m, 3) of the hinge at the angles; with orientations the turned
        orientations G = R_n(t) Q0 (m, 3, 3) and the errors E = G^T R, cached in ``st``."""
        if "pos" not in st:
            co, s, n = st["co"][:, None], st["s"][:, None], st["n"]
            st["pos"] = (st["c"] + co * st["v0"] + s * st["nxv0"]
                         + (1.0 - co) * (st["nv0"] * n))
            if self.R is not None:
                co3, s3 = co[:, :, None], s[:, :, None]
                G = co3 * st["Q0"] + s3 * st["SQ"] + (1.0 - co3) * np.outer(n, st["u"])
                st["G"], st["E"] = G, np.swapaxes(G, 1, 2) @ self.R
        return st

    def residuals(self, x):
        """Residuals (3 m,) or (6 m,): positions, then orientations, of x (n_params,)."""
        st = self._turned(self._state(x))
        res = ((st["pos"] - self.p) / self.sp).ravel()
        if self.R is None:
            return res
        E = st["E"]
        return np.concatenate([res, (0.5 / self.sr) * vee_antisym(E).ravel()])

    def jacobian(self, x):
        """d residuals / d x, (len(residuals), n_params)."""
        st = self._turned(self._state(x))
        n, c, Q0, v0 = st["n"], st["c"], st["Q0"], st["v0"]
        A, B, co, s = st["A"], st["B"], st["co"], st["s"]
        k = self.n_params
        m_ax = self.axis + x[0] * self.u1 + x[1] * self.u2
        m_norm = math.sqrt(float(m_ax @ m_ax))
        U = np.stack([self.u1, self.u2])  # (2, 3)
        # tangents of the parameters (k, 3): axis dn, centre dc, p0 dq0, and the turn om
        # of Q0 (dQ0 = [om]x Q0)
        dn, dc, dq0, om = (np.zeros((k, 3)) for _ in range(4))
        dn[0:2] = (U - np.outer(U @ n, n)) / m_norm
        dc[2:4] = U
        dq0[4:7] = np.eye(3)
        if self.R is not None:
            om[7:10] = _left_jacobian(x[7:10]).T
        p, wp, wr = self.p, self.wp, self.wr
        # the angle th = atan2(B, A) (see _angles) and its derivative
        v = p - c
        dv0 = dq0 - dc
        nv0, nv = st["nv0"], v @ n
        v0xv = cross(v0, v)
        dnv = dn @ v.T - (dc @ n)[:, None]  # (k, m)
        dA = wp * (dv0 @ v.T - (dc @ v0)[:, None] - (dn @ v0 + dv0 @ n)[:, None] * nv
                   - nv0 * dnv)
        dB = wp * (dn @ v0xv.T + (cross(v, n) @ dv0.T).T
                   - (cross(v0, dc) @ n)[:, None])
        if self.R is not None:
            R = self.R
            m = len(R)
            M = (R.reshape(-1, 3) @ Q0.T).reshape(m, 3, 3)  # R Q0^T
            Mn = (R.reshape(-1, 3) @ st["u"]).reshape(m, 3)
            MTn = np.einsum("mji,j->mi", M, n)
            wM = vee_antisym(M)
            dA = dA - wr * (dn @ (Mn + MTn).T)
            dB = dB + wr * (dn @ wM.T)
            # only om moves M: dM = -M [om]x, so tr dM = om . vee(M - M^T),
            # n^T dM n = -om . (n x M^T n) and n . vee(dM - dM^T) = -om . vee([n]x M - ..)
            dA[7:10] += wr * (om[7:10] @ (wM + cross(n, MTn)).T)
            dB[7:10] -= wr * (om[7:10] @ vee_antisym(skew(n) @ M).T)
        dth = ((A * dB - B * dA) / np.maximum(A * A + B * B, 1e-300)).T  # (m, k)
        # d Rot(n, th) = [psi]x Rot(n, th), psi = n dth + sin th dn + (1 - cos th) n x dn
        # (dn non-zero for the axis parameters 0, 1 only): with w = Rot(n, th) v0 the
        # position moves by dc + psi x w + Rot(n, th) dv0; stacked (m, 3, k), observation,
        # component, parameter (the residuals' row order)
        w = st["pos"] - c
        z = (s[:, None, None] * dn[None, 0:2] + (1.0 - co)[:, None, None]
             * cross(n, dn[0:2])[None])  # psi's axis part (m, 2, 3)
        Jp = cross(n, w)[:, :, None] * dth[:, None, :]
        Jp[:, :, 0:2] += np.swapaxes(cross(z, w[:, None, :]), 1, 2)
        # Rot(n, th) y = cos th y + sin th n x y + (1 - cos th) (n . y) n, for y = u1, u2
        # (dv0 = -dc) and the unit vectors (dv0 = dq0)
        co_, s_ = co[:, None, None], s[:, None, None]
        Rt = co_ * np.eye(3) + s_ * skew(n) + (1.0 - co_) * np.outer(n, n)
        Jp[:, :, 2:4] += U.T - Rt @ U.T
        Jp[:, :, 4:7] += Rt
        J = (Jp / self.sp).reshape(-1, k)
        if self.R is None:
            return J
        # d(Rt Q0) = [Om]x G, G = Rt Q0, Om = psi + Rt om; d E = -[G^T Om]x E (E = G^T R):
        # the residual's derivative is -vee([a]x E - ..) = -(tr(E) a - E a), a = G^T Om,
        # where G^T n = Q0^T n = u (the angle's part) and G^T Rt om = Q0^T om (constant)
        G, E = st["G"], st["E"]
        trE = np.trace(E, axis1=1, axis2=2)
        u = st["u"]
        Jr = (E @ u - trE[:, None] * u)[:, :, None] * dth[:, None, :]
        a = np.swapaxes(G, 1, 2) @ np.swapaxes(z, 1, 2)  # (m, 3, 2)
        Jr[:, :, 0:2] += E @ a - trE[:, None, None] * a
        C = Q0.T @ om[7:10].T
        Jr[:, :, 7:10] += E @ C - trE[:, None, None] * C
        return np.vstack([J, ((0.5 / self.sr) * Jr).reshape(-1, k)])


class RotationalLink(LinkModel):
    """The child rotates about an axis ``n`` through a centre ``c`` of the parent.

    ``parent_T_child(q) = parent_T_hinge_ @ rot_z(q) @ hinge_T_child_`` (Eq. 13): the
    hinge frame ``[R_c(n), c]`` at ``c`` whose z is ``n``, turned by q [rad] about that
    z, then the rigid offset ``r = hinge_T_child_``. Equivalently
    ``parent_T_child(q) = A(q) @ T0`` with A(q) the rotation by q about the line (c, n)
    and T0 = ``parent_T_zero_`` the pose at q = 0.

    Fit (robust, deterministic for a fixed ``ransac_seed``):

    - Hypotheses (drawn with ``ransac_seed``): with orientations, the
      ``ransac_hypotheses`` of ``ransac_trials`` random pairs of observations with the
      largest relative rotations (axis = direction of the rotation vector of
      ``R_b R_a^T``, centre = the least-squares solution of
      ``(I - R_ab) c = t_b - R_ab t_a``), plus circles through ``ransac_triples``
      random triples of positions (both axis signs);
      ``position_only``: circles through ``6 ransac_triples`` triples; always also the
      circle of radius ``MAX_RADIUS_M`` tangent to the principal line of the positions
      (a straight motion).
      Each is scored on up to ``ransac_score_samples`` observations with a truncated
      quadratic cost (thresholds ``n_sigma sigma_position`` and
      ``n_sigma sigma_orientation``).
    - Refinement: ``scipy.optimize.least_squares`` (``soft_l1`` loss, analytic
      Jacobian) over the axis direction, the centre in the plane and T0, each
      observation at its closed-form most likely angle, on up to ``refine_samples``
      inliers, position and orientation residuals each scaled by its measured noise (a
      robust scale of the errors at the start); then the inliers are re-selected
      (``n_sigma`` robust standard deviations) and, if they changed, it is run again.
      ``position_only`` is initialised by an algebraic (Kasa) circle fit in the PCA plane.
    - Two starts with orientations: the best RANSAC hypothesis, refined as above, and the
      position-led hinge: RANSAC, Kasa and the refinement on the positions alone, T0's
      orientation the robust mean of the orientations turned back by their angles (for
      an object tracker whose orientation disagrees with the positions: lagging the
      motion, drifting over it, turning about another axis). The one whose training
      observations are more likely (the selection's likelihood, at the observations'
      most likely angles) is kept (``starts`` limits them to one: the repeats of a
      cross-validation after the first refine only the start all folds of the first
      kept, if they agree, :meth:`for_other_folds`).
    - Latent value of an observation: the angle minimising
      ``|p_hat - p|^2 / sigma_position^2 + ||R_hat - R||_F^2 / (2 sigma_orientation^2)``,
      closed form (``atan2``); positions alone with ``position_only``.
    - q = 0 at the first inlier observation; the angles are unwrapped in a window of
      width 2 pi cut in the middle of the largest angular gap of the training data; the
      axis sign is chosen so that the mean latent value of the inliers is >= 0.
    - The radius is capped at ``MAX_RADIUS_M`` (a straight motion fits a huge circle).

    ``n_params_ = 10``: the axis (2), the centre in the plane orthogonal to it (2) and
    the offset ``r`` (6).

    Parameters
    ----------
    sigma_position, sigma_orientation, outlier_ratio, position_only
        As in :class:`~vision_artic.core.link_model.LinkModel`.
    n_sigma : float, default=N_SIGMA
        Inlier threshold, in (robust) standard deviations.
    ransac_trials : int, default=512
        Random pairs of observations drawn for hinge hypotheses (with orientations).
    ransac_hypotheses : int, default=96
        Of these, the pairs with the largest relative rotation kept as hypotheses.
    ransac_triples : int, default=32
        Random triples of positions drawn for circle hypotheses (6 times as many with
        ``position_only``).
    ransac_score_samples : int, default=150
        Observations (evenly spaced) each hypothesis is scored on.
    refine_samples : int, default=200
        Inliers (evenly spaced) the least-squares refinement runs on.
    ransac_seed : int or None, default=RANSAC_SEED
        Seed of the RANSAC sampler.
    refine_ftol : float, default=1e-8
        ``least_squares``' ``ftol`` of the refinement (relative decrease of its cost at
        which it stops).
    starts : tuple of str, default=("joint", "positions")
        The starts refined with orientations: ``"joint"`` (the best RANSAC hypothesis)
        and ``"positions"`` (the position-led hinge); ignored with ``position_only``.

    Attributes
    ----------
    axis_ : ndarray of shape (3,)
        Unit rotation axis, parent frame.
    center_ : ndarray of shape (3,)
        The point of the axis closest to the mean inlier position, parent frame, metres.
    radius_ : float
        Distance of the child origin from the axis, metres.
    parent_T_zero_ : ndarray of shape (4, 4)
        Child pose at q = 0 (T0), parent frame.
    parent_T_hinge_ : ndarray of shape (4, 4)
        The hinge frame in the parent frame: origin ``center_``, z = ``axis_``, x towards
        the child origin at q = 0 (``[R_c(n), c]``).
    hinge_T_child_ : ndarray of shape (4, 4)
        The rigid offset ``r``: the child pose in the hinge frame turned by q (at q = 0,
        in ``parent_T_hinge_``); its translation is ``(radius_, 0, h)`` metres.
    cut_ : float
        Lower end [rad] of the 2 pi window latent values are reported in.
    inlier_mask_ : ndarray of shape (n_train,), bool
        Observations the final fit used.
    start_ : str
        The start the fit kept (``"joint"`` or ``"positions"``; ``"joint"`` with
        ``position_only`` or without motion).
    """

    type_name = "rotational"
    n_dof = 1
    dofs = (1,)
    rank = 20
    latent_units = ("rad",)
    urdf_approximation = "revolute"
    colour = (44, 160, 44, 255)

    def __init__(self, *, sigma_position: float = DEFAULT_SIGMA_POSITION,
                 sigma_orientation: float = DEFAULT_SIGMA_ORIENTATION,
                 outlier_ratio: float = DEFAULT_OUTLIER_RATIO,
                 position_only: bool = False, n_sigma: float = N_SIGMA,
                 ransac_trials: int = 512, ransac_hypotheses: int = 96,
                 ransac_triples: int = 32, ransac_score_samples: int = 150,
                 refine_samples: int = 200, ransac_seed: int | None = RANSAC_SEED,
                 refine_ftol: float = 1e-8,
                 starts: tuple[str, ...] = ("joint", "positions")) -> None:
        super().__init__(sigma_position=sigma_position, sigma_orientation=sigma_orientation,
                         outlier_ratio=outlier_ratio, position_only=position_only)
        self.n_sigma = n_sigma
        self.ransac_trials = ransac_trials
        self.ransac_hypotheses = ransac_hypotheses
        self.ransac_triples = ransac_triples
        self.ransac_score_samples = ransac_score_samples
        self.refine_samples = refine_samples
        self.ransac_seed = ransac_seed
        self.refine_ftol = refine_ftol
        self.starts = starts

    @classmethod
    def from_config(cls, dof: int, config: SelectionConfig, *, cv: bool = False
                    ) -> RotationalLink:
        """The base class's model; for a cross-validation fold (``cv``) refined to
        :data:`CV_REFINE_FTOL`."""
        model = super().from_config(dof, config, cv=cv)
        if cv:
            model.set_params(refine_ftol=CV_REFINE_FTOL)
        return model

    def for_other_folds(self, fitted: list[RotationalLink]) -> RotationalLink:
        """An unfitted clone refining only the start that every fit of ``fitted`` (the
        folds of the first repeat) kept; a plain clone if they kept different ones.

        A repeat splits the same motion again, so where all folds of the first repeat
        preferred one start (the joint fit, or the position-led one where the
        orientations disagree with the positions) the others do: the second start costs
        about a third of every further fold's fit. (Where they disagree, the two starts
        are close and the choice moves the held-out cost: measured up to 0.27 nats on
        one fold of a simulated object-tracker log.)"""
        starts = {m.start_ for m in fitted}
        model = clone(self)
        return model.set_params(starts=(starts.pop(),)) if len(starts) == 1 else model

    @classmethod
    def validate_params(cls, params: Mapping) -> None:
        """``params.axis`` must be a unit 3-vector, ``params.center`` a 3-vector [m],
        ``zero_pose`` and ``offset`` poses and ``latent_cut`` a number (what
        :meth:`from_params` reads; VisionArticError otherwise)."""
        super().validate_params(params)
        check_unit_axis(params)
        if not is_vector(params.get("center"), 3):
            raise VisionArticError("params.center must be a 3-vector")
        check_pose(params.get("zero_pose"), "params.zero_pose")
        check_pose(params.get("offset"), "params.offset")
        if not is_number(params.get("latent_cut")):
            raise VisionArticError("params.latent_cut must be a number")

    def min_samples(self) -> int:
        """Two poses define a hinge; three positions define a circle (position_only)."""
        return 3 if self.position_only else 2

    # ---- fit --------------------------------------------------------------------------
    def _weights(self, sp: float, sr: float) -> tuple[float, float]:
        return 1.0 / sp**2, (0.0 if self.position_only else 0.5 / sr**2)

    @single_blas_thread()
    def _fit(self, parent_T_child: np.ndarray) -> None:
        T = parent_T_child
        p = T[:, :3, 3]
        R = None if self.position_only else T[:, :3, :3]
        if not self.starts or not set(self.starts) <= {"joint", "positions"}:
            raise VisionArticError("RotationalLink: starts must name 'joint' and/or "
                                   f"'positions', got {self.starts!r}")
        hyp = self._hypotheses(p, R)
        if hyp is None:  # no motion to learn from: a degenerate hinge, q = 0 everywhere
            axis, center = np.array([0.0, 0.0, 1.0]), p.mean(axis=0)
            p0, R0 = p[0], (np.eye(3) if R is None else R[0])
            mask = np.ones(len(T), dtype=bool)
            self.start_ = "joint"
        else:
            wp, wr = self._weights(self.sigma_position, self.sigma_orientation)
            best, best_ll = None, -np.inf
            for start, fit in self._candidates(hyp, p, R):
                ll = float(np.mean(self.log_obs(*self._errors(*fit[:4], p, R, wp, wr))))
                if ll > best_ll:  # the fit the likelihood of the selection prefers
                    best, best_ll, self.start_ = fit, ll, start
            axis, center, p0, R0, mask = best
        self._finalise(axis, center, p0, R0, p, R, mask)
        self.n_params_ = 10

    def _candidates(self, hyp, p, R):
        """The refined fits ``(start, (axis, centre, p0, R0, inlier mask))`` to choose
        from (of ``starts`` with orientations).

        The refinement of the best RANSAC hypothesis; with orientations also the
        position-led hinge (:meth:`_position_led`), whose geometry the positions alone
        determine: the fallback for orientations that disagree with the positions (an
        object tracker's orientation lagging the motion, or biased by a few degrees
        varying over it), where a joint fit trades centimetres of position error for
        degrees of orientation error.
        """
        if R is not None and "joint" not in self.starts:
            yield "positions", self._position_led(hyp, p, R)
            return
        axis, center, p0, R0, mask = self._ransac(hyp, p, R)
        if R is None:
            axis, center, p0 = self._kasa_init(p[mask], axis, center, p0, R0)
        yield "joint", self._refine_loop(axis, center, p0, R0, p, R, mask)
        if R is not None and "positions" in self.starts:
            yield "positions", self._position_led(hyp, p, R)

    def _position_led(self, hyp, p, R):
        """The hinge fitted to the positions alone (RANSAC over the circles, the Kasa
        circle, least squares), with the orientation at angle 0 the robust mean of the
        observed orientations turned back by their position angles. (Near the axis the
        positions do not pin the angles down; the likelihood then prefers the other
        start.)"""
        axis, center, p0, R0, mask = self._ransac(hyp, p, None)
        axis, center, p0 = self._kasa_init(p[mask], axis, center, p0, R0)
        axis, center, p0, _, mask = self._refine_loop(axis, center, p0, R0, p, None, mask)
        wp, _ = self._weights(self.sigma_position, self.sigma_orientation)
        th = _angles(axis[None], center[None], p0[None], R0[None], p, None, wp, 0.0)[0]
        Rb = np.swapaxes(rot_about(axis, th), 1, 2) @ R
        R0, rot_ok = robust_mean_rotation(Rb[mask], n_sigma=self.n_sigma)
        mask = mask.copy()
        mask[mask] = rot_ok
        return axis, center, p0, R0, mask

    def _refine_loop(self, axis, center, p0, R0, p, R, mask):
        """:meth:`_refine` on the inliers, re-selecting them (``n_sigma`` robust standard
        deviations) and refining again if they changed; returns the hinge and mask."""
        for _ in range(2):
            axis, center, p0, R0, sp, sr = self._refine(axis, center, p0, R0, p[mask],
                                                        None if R is None else R[mask])
            e_p, e_r = self._errors(axis, center, p0, R0, p, R, *self._weights(sp, sr))
            new = inlier_mask(e_p, 2 if R is None else 3, self.n_sigma)
            if R is not None:
                new &= inlier_mask(e_r, 3, self.n_sigma)
            if new.sum() < self.min_samples() or np.array_equal(new, mask):
                break
            mask = new
        return axis, center, p0, R0, mask

    def _hypotheses(self, p: np.ndarray, R: np.ndarray | None):
        """Stacked hypotheses (axis, center, p0, R0) (k, ...) or None without motion."""
        rng = np.random.default_rng(self.ransac_seed)
        axes, centers, refs, rots = [], [], [], []
        n = len(p)
        if R is not None:
            pairs = sample_tuples(n, 2, self.ransac_trials, rng)
            if len(pairs):
                a, b = pairs[:, 0], pairs[:, 1]
                M = R[b] @ np.swapaxes(R[a], 1, 2)
                rv = Rotation.from_matrix(M).as_rotvec()
                ang = np.linalg.norm(rv, axis=1)
                order = np.argsort(-ang, kind="stable")[:self.ransac_hypotheses]
                order = order[ang[order] > 1e-6]
                if len(order):
                    a, b, M = a[order], b[order], M[order]
                    ax = rv[order] / ang[order, None]
                    rhs = p[b] - np.einsum("kij,kj->ki", M, p[a])
                    c = np.einsum("kij,kj->ki", np.linalg.pinv(np.eye(3) - M, rcond=1e-9), rhs)
                    axes.append(ax)
                    centers.append(_cap_center(ax, c, p[a]))
                    refs.append(a)
        n_triples = self.ransac_triples if R is not None else 6 * self.ransac_triples
        triples = sample_tuples(n, 3, n_triples, rng)
        if len(triples):
            pa, pb, pc = p[triples[:, 0]], p[triples[:, 1]], p[triples[:, 2]]
            u, v = pb - pa, pc - pa
            w = cross(u, v)
            w2 = np.sum(w * w, axis=1)
            ok = w2 > 1e-24
            if ok.any():
                u, v, w, w2, pa = u[ok], v[ok], w[ok], w2[ok], pa[ok]
                c = pa + (np.sum(u * u, axis=1)[:, None] * cross(v, w)
                          + np.sum(v * v, axis=1)[:, None] * cross(w, u)) / (2 * w2[:, None])
                ax = w / np.sqrt(w2)[:, None]
                c = _cap_center(ax, c, pa)
                ia = triples[ok, 0]
                signs = (1.0, -1.0) if R is not None else (1.0,)
                for s in signs:
                    axes.append(s * ax)
                    centers.append(c)
                    refs.append(ia)
        # a straight motion: the circle of radius MAX_RADIUS_M tangent to the principal
        # line of the positions at the observation nearest their mean
        sub = p[evenly_spaced(n, self.ransac_score_samples)]
        mean = sub.mean(axis=0)
        _, sv, vt = np.linalg.svd(sub - mean, full_matrices=False)
        if len(sv) and sv[0] > 1e-12:
            d = vt[0]
            ax = vt[2] if len(vt) == 3 else perpendicular_basis(d)[0]
            i = int(np.argmin(np.linalg.norm(p - mean, axis=1)))
            c = p[i] + MAX_RADIUS_M * cross(ax, d)
            for s in ((1.0, -1.0) if R is not None else (1.0,)):
                axes.append(s * ax[None])
                centers.append(c[None])
                refs.append(np.array([i]))
        if not axes:
            return None
        ref = np.concatenate(refs)
        for idx in refs:
            rots.append(np.eye(3)[None].repeat(len(idx), 0) if R is None else R[idx])
        return (np.concatenate(axes), np.concatenate(centers), p[ref], np.concatenate(rots))

    def _errors(self, axis, center, p0, R0, p, R, wp, wr):
        """Position and orientation errors (m,) of one hinge at its most likely angles
        (from the predicted poses: precise down to the errors of noise-free data, where
        the inliers are chosen relative to them)."""
        th = _angles(axis[None], center[None], p0[None], R0[None], p, R, wp, wr)
        pos, rot = _predict(axis[None], center[None], p0[None], R0[None], th)
        e_p = np.linalg.norm(pos[0] - p, axis=1)
        e_r = np.zeros(len(p)) if R is None else rotation_angle(rot[0], R)
        return e_p, e_r

    def _ransac(self, hyp, p, R):
        axes, centers, p0s, R0s = hyp
        idx = evenly_spaced(len(p), self.ransac_score_samples)
        wp, wr = self._weights(self.sigma_position, self.sigma_orientation)
        terms = _hinge_terms(axes, centers, p0s, R0s, p[idx], None if R is None else R[idx])
        e_p, e_r = _errors_at(terms, _angles_from(terms, wp, wr))
        tp, tr = self.n_sigma * self.sigma_position, self.n_sigma * self.sigma_orientation
        cost = np.minimum(e_p / tp, 1.0) ** 2
        if R is not None:
            cost = cost + np.minimum(e_r / tr, 1.0) ** 2
        cost = np.where(np.isfinite(cost), cost, 2.0).sum(axis=1)
        j = int(np.argmin(cost))
        axis, center, p0, R0 = axes[j], centers[j], p0s[j], R0s[j]
        e_p, e_r = self._errors(axis, center, p0, R0, p, R, wp, wr)
        mask = e_p <= tp
        if R is not None:
            mask &= e_r <= tr
        if mask.sum() < self.min_samples():
            mask = np.ones(len(p), dtype=bool)
        return axis, center, p0, R0, mask

    def _kasa_init(self, p, axis, center, p0, R0):
        """Plane by PCA and circle by the algebraic (Kasa) fit of inlier positions (m, 3).

        Keeps the RANSAC hypothesis when the points do not define a plane or a sane
        circle, or when it explains the points better (truncated quadratic cost).
        """
        n, c, q0 = self._kasa(p, axis, center, p0)
        if n is axis:
            return axis, center, p0
        wp, _ = self._weights(self.sigma_position, self.sigma_orientation)
        thr = self.n_sigma * self.sigma_position

        def cost(a, ce, pz):
            e_p, _ = self._errors(a, ce, pz, R0, p, None, wp, 0.0)
            return float(np.sum(np.minimum(e_p / thr, 1.0) ** 2))

        return (n, c, q0) if cost(n, c, q0) < cost(axis, center, p0) else (axis, center, p0)

    @staticmethod
    def _kasa(p, axis, center, p0):
        m = p.mean(axis=0)
        _, s, vt = np.linalg.svd(p - m, full_matrices=False)
        if len(s) < 3 or not s[2] < 0.5 * s[1]:
            return axis, center, p0
        n = vt[2] if np.dot(vt[2], axis) >= 0 else -vt[2]
        u, v = perpendicular_basis(n)
        x, y = (p - m) @ u, (p - m) @ v
        A = np.column_stack([x, y, np.ones_like(x)])
        sol, *_ = np.linalg.lstsq(A, -(x * x + y * y), rcond=None)
        cx, cy = -0.5 * sol[0], -0.5 * sol[1]
        r2 = cx * cx + cy * cy - sol[2]
        if not (np.isfinite(r2) and 0 < r2 < MAX_RADIUS_M**2):
            return axis, center, p0
        c = m + cx * u + cy * v
        d = p[0] - c
        d_in = d - np.dot(d, n) * n
        nd = np.linalg.norm(d_in)
        if nd < 1e-12:
            return axis, center, p0
        return n, c, c + math.sqrt(r2) * d_in / nd

    def _refine(self, axis, center, p0, R0, p, R):
        """Least-squares refinement of one hinge on inliers; returns it and noise scales.

        Residuals are scaled by the noise measured at the start (robust scales of the
        position and orientation errors), so each counts by its own precision; the
        Jacobian is analytic (:class:`_HingeProblem`).
        """
        idx = evenly_spaced(len(p), self.refine_samples)
        p, R = p[idx], (None if R is None else R[idx])
        e_p, e_r = self._errors(axis, center, p0, R0, p, R,
                                *self._weights(self.sigma_position, self.sigma_orientation))
        sp = max(robust_scale(e_p, 3), 1e-3 * self.sigma_position, 1e-9)
        sr = max(robust_scale(e_r, 3), 1e-3 * self.sigma_orientation, 1e-9)
        prob = _HingeProblem(axis, center, p0, R0, p, R, *self._weights(sp, sr), sp, sr)
        x0 = np.zeros(prob.n_params)
        with np.errstate(all="ignore"):
            sol = least_squares(prob.residuals, x0, jac=prob.jacobian, loss="soft_l1",
                                f_scale=2.0, x_scale="jac", max_nfev=60, ftol=self.refine_ftol)
        x = sol.x if np.all(np.isfinite(sol.x)) else x0
        n, c, q0, Q0 = prob.unpack(x)
        c, q0 = _cap_hinge(n, c, q0, p.mean(axis=0))
        return n, c, q0, Q0, sp, sr

    def _finalise(self, axis, center, p0, R0, p, R, mask) -> None:
        """Canonical centre, T0 at the first inlier, the latent window and the axis sign."""
        axis = canonical_sign(axis / np.linalg.norm(axis))
        first = int(np.flatnonzero(mask)[0])
        wp, wr = self._weights(self.sigma_position, self.sigma_orientation)
        Rf = None if R is None else R[first:first + 1]
        th = _angles(axis[None], center[None], p0[None], R0[None], p[first:first + 1], Rf,
                     wp, wr)
        pos, rot = _predict(axis[None], center[None], p0[None], R0[None], th)
        p0, R0 = pos[0, 0], rot[0, 0]
        mean_p = p[mask].mean(axis=0)
        center = center + np.dot(mean_p - center, axis) * axis
        self.axis_, self.center_, self.parent_T_zero_ = axis, center, make_transforms(R0, p0)[0]
        self.cut_ = 0.0
        phi = self._phi(p[mask], None if R is None else R[mask])
        cut = _cut_in_largest_gap(phi)
        if np.mean(_latent(phi, cut)) < 0:
            self.axis_ = -axis
            phi = -phi
            cut = _cut_in_largest_gap(phi)
        self.cut_ = cut
        self.inlier_mask_ = mask
        self.radius_, self.parent_T_hinge_ = _hinge_frame(self.axis_, center, p0)
        self.hinge_T_child_ = np.linalg.inv(self.parent_T_hinge_) @ self.parent_T_zero_

    # ---- interface --------------------------------------------------------------------
    def _phi(self, p: np.ndarray, R: np.ndarray | None) -> np.ndarray:
        wp, wr = self._weights(self.sigma_position, self.sigma_orientation)
        T0 = self.parent_T_zero_
        return _angles(self.axis_[None], self.center_[None], T0[None, :3, 3], T0[None, :3, :3],
                       p, R, wp, wr)[0]

    def project(self, parent_T_child: np.ndarray) -> np.ndarray:
        """Latent angle q (n, 1) [rad] of each observation (closed-form most likely value)."""
        self._check_fitted()
        T = check_transforms(parent_T_child, "parent_T_child")
        phi = self._phi(T[:, :3, 3], None if self.position_only else T[:, :3, :3])
        return _latent(phi, self.cut_)[:, None]

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Poses (n, 4, 4) ``parent_T_hinge_ @ rot_z(q) @ hinge_T_child_`` for q (n, 1)
        [rad]."""
        self._check_fitted()
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        Rz = make_transforms(Rotation.from_rotvec(q[:, None] * np.array([0.0, 0.0, 1.0])),
                             np.zeros((len(q), 3)))
        return self.parent_T_hinge_ @ Rz @ self.hinge_T_child_

    def params_dict(self) -> dict:
        """``axis`` [3] unit and ``center`` [3] m (parent frame), ``radius`` m, ``offset``
        (``translation`` m, ``quat_xyzw``: the rigid r after the rotation,
        ``hinge_T_child_``) and ``zero_pose`` (``translation`` m, ``quat_xyzw``: the child
        pose T0 at q = 0 in the parent frame; ``forward(q)`` is T0 turned by q about the
        line (center, axis)) and
        ``latent_cut`` (rad, lower end of the 2 pi window latent values are reported in).

        The hinge frame ``[R_c(n), c]`` has z = axis and x towards the child origin at
        q = 0, so ``offset`` has translation ``(radius, 0, h)``."""
        self._check_fitted()
        return {"axis": self.axis_.tolist(), "center": self.center_.tolist(),
                "radius": self.radius_, "offset": pose_to_json(self.hinge_T_child_),
                "zero_pose": pose_to_json(self.parent_T_zero_), "latent_cut": self.cut_}

    def uncertainty_deviations(self, params: Mapping) -> dict[str, np.ndarray]:
        """``axis_deg`` (2,) and ``center_mm`` (2,): the hinge line of ``params`` against
        this one (its offset where it crosses the plane through ``center_`` normal to
        the axis, see :func:`~vision_artic.learning.uncertainty.line_deviation_mm`)."""
        return {"axis_deg": axis_deviation_deg(self.axis_, params["axis"]),
                "center_mm": line_deviation_mm(self.axis_, self.center_, params["axis"],
                                               params["center"])}

    def for_bootstrap(self) -> RotationalLink:
        """An unfitted clone refined to the cross-validation's tolerance
        (:data:`CV_REFINE_FTOL`; both starts kept: a position-led fit refitted from its
        own start alone spread five times wider on a simulated door)."""
        return clone(self).set_params(refine_ftol=CV_REFINE_FTOL)

    def fit_sample_size(self, n: int) -> int:
        """The refinement's ``refine_samples`` (of n)."""
        return min(n, int(self.refine_samples))

    @classmethod
    def from_params(cls, params: Mapping, latent_range: np.ndarray, n_train: int, *,
                    init: Mapping) -> RotationalLink:
        """The model of ``params`` (see :meth:`params_dict`), restored without fitting."""
        model = cls(**init)
        model.axis_ = np.asarray(params["axis"], dtype=np.float64)
        model.center_ = np.asarray(params["center"], dtype=np.float64)
        model.parent_T_zero_ = pose_from_json(params["zero_pose"])
        model.hinge_T_child_ = pose_from_json(params["offset"])
        model.radius_, model.parent_T_hinge_ = _hinge_frame(
            model.axis_, model.center_, model.parent_T_zero_[:3, 3])
        model.cut_ = float(params["latent_cut"])
        model.start_ = "joint"
        return model._restored(latent_range, n_train, 10)

    @classmethod
    def sim_motion(cls, q: np.ndarray, axis: np.ndarray | None, center: np.ndarray | None,
                   params: Mapping) -> np.ndarray:
        """Rotations (n, 4, 4) by q (n, 1) [rad] about the line through ``center`` along
        ``axis`` (points on it stay fixed)."""
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        a = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
        c = np.asarray(center, dtype=np.float64).reshape(3)
        R = rot_about(a, q)
        return make_transforms(R, c[None] - R @ c)

    def urdf_joints(self, name: str, parent: str, child: str) -> list[UrdfJoint]:
        """A ``revolute`` joint turning the frame link ``<child>_hinge`` (z = the axis)
        and a ``fixed`` one carrying the part."""
        self._check_fitted()
        lo, hi = self.latent_range_[0]
        hinge = f"{child}_hinge"
        return [UrdfJoint(name, "revolute", parent, hinge, self.parent_T_hinge_,
                          axis=np.array([0.0, 0.0, 1.0]), limits=(float(lo), float(hi)),
                          source=self),
                UrdfJoint(f"{hinge}__{child}", "fixed", hinge, child, self.hinge_T_child_)]
