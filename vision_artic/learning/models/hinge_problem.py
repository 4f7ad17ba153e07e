"""Least-squares refinement of one hinge: residuals and their analytic Jacobian."""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares

from vision_artic.geometry import cross, perpendicular_basis, skew, vee_antisym
from vision_artic.learning.models.hinge import (
    cap_hinge,
    cross3,
    exp_so3,
    hinge_errors,
    left_jacobian,
    noise_weights,
)
from vision_artic.learning.models.robust import evenly_spaced, robust_scale


class HingeProblem:
    """The least-squares problem of :func:`refine_hinge`: residuals and their
    analytic Jacobian over the 10 (7 without orientations) hinge parameters ``x``.

    ``x`` perturbs a reference hinge (``axis``, ``center``, ``p0``, ``R0``): the axis by
    ``x[0:2]`` along the basis (u1, u2) orthogonal to it (then normalised), the centre by
    ``x[2:4]`` in that plane, the pose at angle 0 by ``x[4:7]`` (metres) and
    ``exp([x[7:10]]) R0``. Each observation (``p`` (m, 3), ``R`` (m, 3, 3) or None) sits
    at its closed-form most likely angle
    (:func:`~vision_artic.learning.models.hinge.hinge_angles` with weights ``wp``, ``wr``);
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

    def __init__(self, axis: np.ndarray, center: np.ndarray, p0: np.ndarray, R0: np.ndarray,
                 p: np.ndarray, R: np.ndarray | None, wp: float, wr: float, sp: float,
                 sr: float) -> None:
        self.axis, self.center, self.p0, self.R0 = axis, center, p0, R0
        self.u1, self.u2 = perpendicular_basis(axis)
        self.p, self.R = p, R
        self.Rf = None if R is None else R.reshape(len(R), 9)
        self.wp, self.wr = wp, (wr if R is not None else 0.0)
        self.sp, self.sr = sp, sr
        self.n_params = 7 if R is None else 10
        self._cache = None

    def unpack(self, x: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The hinge (axis, centre, p0, R0) of parameters ``x``."""
        m = self.axis + x[0] * self.u1 + x[1] * self.u2
        n = m / math.sqrt(float(m @ m))
        c = self.center + x[2] * self.u1 + x[3] * self.u2
        q0 = self.p0 + x[4:7]
        Q0 = self.R0 if self.R is None else exp_so3(x[7:10]) @ self.R0
        return n, c, q0, Q0

    def _state(self, x):
        """The hinge of ``x`` and what its residuals and Jacobian share, cached for the
        last ``x`` (``least_squares`` asks for the residuals, then the Jacobian there):
        ``st`` with the hinge (n, c, q0, Q0), v0 = q0 - c, n x v0, n . v0, the angles'
        ``atan2`` terms A, B (m,) (see :func:`hinge_terms`), their cos and sin, and with
        orientations u = Q0^T n and [n]x Q0."""
        key = x.tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        n, c, q0, Q0 = self.unpack(x)
        v0 = q0 - c
        nxv0 = cross3(n, v0)
        nv0 = float(n @ v0)
        # observation terms of the angle (see hinge_terms): w = p - c against n, v0, n x v0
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

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """Residuals (3 m,) or (6 m,): positions, then orientations, of x (n_params,)."""
        st = self._turned(self._state(x))
        res = ((st["pos"] - self.p) / self.sp).ravel()
        if self.R is None:
            return res
        E = st["E"]
        return np.concatenate([res, (0.5 / self.sr) * vee_antisym(E).ravel()])

    def jacobian(self, x: np.ndarray) -> np.ndarray:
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
            om[7:10] = left_jacobian(x[7:10]).T
        p, wp, wr = self.p, self.wp, self.wr
        # the angle th = atan2(B, A) (see hinge_angles) and its derivative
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



def refine_hinge(axis: np.ndarray, center: np.ndarray, p0: np.ndarray, R0: np.ndarray,
                 p: np.ndarray, R: np.ndarray | None, *, sigma_position: float,
                 sigma_orientation: float, position_only: bool, samples: int,
                 ftol: float) -> tuple[np.ndarray, ...]:
    """Least-squares refinement of one hinge on inliers ``p`` (m, 3), ``R`` (m, 3, 3)
    or None (up to ``samples`` of them, evenly spaced); returns the hinge (axis,
    centre, p0, R0) and the noise scales sp [m] and sr [rad].

    Residuals are scaled by the noise measured at the start (robust scales of the
    position and orientation errors), so each counts by its own precision; the
    Jacobian is analytic (:class:`HingeProblem`); ``ftol`` is ``least_squares``'.
    """
    idx = evenly_spaced(len(p), samples)
    p, R = p[idx], (None if R is None else R[idx])
    e_p, e_r = hinge_errors(axis, center, p0, R0, p, R,
                            *noise_weights(sigma_position, sigma_orientation, position_only))
    sp = max(robust_scale(e_p, 3), 1e-3 * sigma_position, 1e-9)
    sr = max(robust_scale(e_r, 3), 1e-3 * sigma_orientation, 1e-9)
    prob = HingeProblem(axis, center, p0, R0, p, R, *noise_weights(sp, sr, position_only),
                        sp, sr)
    x0 = np.zeros(prob.n_params)
    with np.errstate(all="ignore"):
        sol = least_squares(prob.residuals, x0, jac=prob.jacobian, loss="soft_l1",
                            f_scale=2.0, x_scale="jac", max_nfev=60, ftol=ftol)
    x = sol.x if np.all(np.isfinite(sol.x)) else x0
    n, c, q0, Q0 = prob.unpack(x)
    c, q0 = cap_hinge(n, c, q0, p.mean(axis=0))
    return n, c, q0, Q0, sp, sr
