"""Spherical (ball) link: the child turns freely about a fixed point of its parent."""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.core.json_values import is_vector
from vision_artic.core.link_model import LinkModel
from vision_artic.core.selection_config import (
    DEFAULT_OUTLIER_RATIO,
    DEFAULT_SIGMA_ORIENTATION,
    DEFAULT_SIGMA_POSITION,
)
from vision_artic.core.urdf_types import UrdfJoint
from vision_artic.errors import VisionArticError
from vision_artic.geometry import check_transforms, make_transforms
from vision_artic.learning.deviations import point_deviation_mm
from vision_artic.learning.models.robust import (
    N_SIGMA,
    RANSAC_SEED,
    evenly_spaced,
    inlier_mask,
    robust_mean_rotation,
    sample_tuples,
)

#: Euler convention of the three URDF revolute joints (intrinsic x, then y, then z).
URDF_EULER = "XYZ"
#: The selection cross-validates a ball joint on a pair only when its orientations
#: spread this many ``sigma_orientation`` about a second axis.
TURN_SPREAD_SIGMAS = 3.0


class SphericalLink(LinkModel):
    """The child turns about a centre ``c`` fixed in both parts (a ball joint).

    ``parent_T_child(q) = [exp([q]x) R0, c - exp([q]x) R0 b]`` with q (3,) the rotation
    vector [rad] of the turn about the centre, in parent axes, away from the rest
    orientation R0; ``c`` the centre in the parent frame and ``b`` the same point in the
    child frame (metres).

    Fit (robust, deterministic for a fixed ``ransac_seed``): every observation says
    ``c - R_i b = p_i``, linear in (c, b). R0 is the robust mean orientation (outliers
    beyond ``n_sigma`` robust standard deviations dropped); RANSAC over
    ``ransac_triples`` random triples of observations solves (c, b) by least squares and
    scores each on up to ``ransac_score_samples`` observations with a truncated
    quadratic cost (threshold ``n_sigma sigma_position``); the best one's inliers are
    solved again, re-selecting the inliers (``n_sigma`` robust standard deviations of
    the residual) up to four times. The unknowns are taken relative to the mean
    position, so a hinge (no turn about two axes; its centre is anywhere on its axis)
    gets the minimum-norm one.

    Latent value of an observation (R, p): the rotation minimising
    ``|R b - (c - p)|^2 / sigma_position^2 + ||R - R_obs||_F^2 / (2 sigma_orientation^2)``
    (closed form: the orthogonal Procrustes solution), as a rotation vector relative to
    R0. Only with orientations: a position-only track does not show the turn about the
    line from the centre to the child (not a candidate then, see ``needs_orientation``).

    ``n_params_ = 9``: the centre in both frames (6) and R0 (3). The selection
    cross-validates the family on a pair only when its orientations turn about a second
    axis (:meth:`unsupported_by`): a hinge stays a hinge however narrow its range.

    Parameters
    ----------
    sigma_position, sigma_orientation, outlier_ratio, position_only
        As in :class:`~vision_artic.core.link_model.LinkModel`.
    n_sigma : float, default=N_SIGMA
        Inlier threshold, in (robust) standard deviations.
    ransac_triples : int, default=64
        Random triples of observations solved for hypotheses.
    ransac_score_samples : int, default=200
        Observations (evenly spaced) each hypothesis is scored on.
    ransac_seed : int or None, default=RANSAC_SEED
        Seed of the RANSAC sampler.

    Attributes
    ----------
    center_ : ndarray of shape (3,)
        The ball's centre in the parent frame, metres.
    center_child_ : ndarray of shape (3,)
        The ball's centre in the child frame, metres.
    rest_rotation_ : ndarray of shape (3, 3)
        R0, the child orientation at q = 0 (the robust mean of the inliers').
    inlier_mask_ : ndarray of shape (n_train,), bool
        Observations the final fit used.
    """

    type_name = "spherical"
    n_dof = 3
    dofs = (3,)
    rank = 40
    needs_orientation = True
    latent_units = ("rad", "rad", "rad")
    colour = (140, 86, 75, 255)
    #: Number of free parameters of a fitted model (k_M of Eq. 8).
    N_PARAMS: ClassVar[int] = 9

    def __init__(self, *, sigma_position: float = DEFAULT_SIGMA_POSITION,
                 sigma_orientation: float = DEFAULT_SIGMA_ORIENTATION,
                 outlier_ratio: float = DEFAULT_OUTLIER_RATIO,
                 position_only: bool = False, n_sigma: float = N_SIGMA,
                 ransac_triples: int = 64, ransac_score_samples: int = 200,
                 ransac_seed: int | None = RANSAC_SEED) -> None:
        super().__init__(sigma_position=sigma_position, sigma_orientation=sigma_orientation,
                         outlier_ratio=outlier_ratio, position_only=position_only)
        self.n_sigma = n_sigma
        self.ransac_triples = ransac_triples
        self.ransac_score_samples = ransac_score_samples
        self.ransac_seed = ransac_seed

    # ---- class facts ------------------------------------------------------------------
    @classmethod
    def validate_params(cls, params: Mapping) -> None:
        """``center`` and ``center_child`` 3-vectors [m] and ``rest_quat_xyzw`` a non-zero
        4-vector (VisionArticError naming the first bad key)."""
        super().validate_params(params)
        for key, n in (("center", 3), ("center_child", 3), ("rest_quat_xyzw", 4)):
            if not is_vector(params.get(key), n):
                raise VisionArticError(f"params.{key} must be a {n}-vector")
        if not any(params["rest_quat_xyzw"]):
            raise VisionArticError("params.rest_quat_xyzw must not be zero")

    @classmethod
    def from_params(cls, params: Mapping, latent_range: np.ndarray, n_train: int, *,
                    init: Mapping) -> SphericalLink:
        """The model of ``params`` (see :meth:`params_dict`), restored without fitting."""
        model = cls(**init)
        model.center_ = np.asarray(params["center"], dtype=np.float64)
        model.center_child_ = np.asarray(params["center_child"], dtype=np.float64)
        model.rest_rotation_ = Rotation.from_quat(params["rest_quat_xyzw"]).as_matrix()
        return model._restored(latent_range, n_train, cls.N_PARAMS)

    @classmethod
    def min_n_params(cls, dof: int, position_only: bool) -> float:
        """k_M is known before fitting: :data:`N_PARAMS`."""
        return float(cls.N_PARAMS)

    @classmethod
    def sim_motion(cls, q: np.ndarray, axis: np.ndarray | None, center: np.ndarray | None,
                   params: Mapping) -> np.ndarray:
        """Turns (n, 4, 4) by rotation vectors q (n, 3) [rad] about the point ``center``
        (parent frame, metres)."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, 3)
        c = np.asarray(center, dtype=np.float64).reshape(3)
        R = Rotation.from_rotvec(q).as_matrix()
        return make_transforms(R, c[None] - R @ c)

    def min_samples(self) -> int:
        """Three poses fix the centre in both frames."""
        return 3

    def unsupported_by(self, parent_T_child: np.ndarray) -> str | None:
        """A reason when the orientations do not turn about two axes: the rotation
        vectors from their mean spread less than :data:`TURN_SPREAD_SIGMAS`
        ``sigma_orientation`` (standard deviation) along their second principal
        direction (a hinge, even over a narrow range, or a slide); position-only:
        always."""
        if self.position_only:
            return "a ball joint needs orientations"
        T = check_transforms(parent_T_child, "parent_T_child")
        if len(T) < 8:
            return None
        rot = Rotation.from_matrix(T[:, :3, :3])
        r = (rot * rot.mean().inv()).as_rotvec()
        sv = np.linalg.svd(r - r.mean(axis=0), compute_uv=False) / np.sqrt(len(r))
        if sv[1] < TURN_SPREAD_SIGMAS * self.sigma_orientation:
            return (f"turns about one axis only (second spread {np.degrees(sv[1]):.2g} deg "
                    f"< {TURN_SPREAD_SIGMAS:g} sigma_orientation)")
        return None

    # ---- fit --------------------------------------------------------------------------
    def _solve(self, p: np.ndarray, R: np.ndarray, ref: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """Least-squares (c, b) (3,), (3,) of ``c - R_i b = p_i`` over (m, 3), (m, 3, 3),
        minimum-norm about ``ref`` (c - ref)."""
        A = np.concatenate([np.broadcast_to(np.eye(3), R.shape), -R], axis=2).reshape(-1, 6)
        x, *_ = np.linalg.lstsq(A, (p - ref).reshape(-1), rcond=1e-9)
        return x[:3] + ref, x[3:]

    def _residual(self, c: np.ndarray, b: np.ndarray, p: np.ndarray, R: np.ndarray
                  ) -> np.ndarray:
        """|c - R_i b - p_i| (m,) [m] for one or (k, ...) stacked hypotheses."""
        return np.linalg.norm(c[..., None, :] - np.einsum("mij,...j->...mi", R, b) - p,
                              axis=-1)

    def _fit(self, parent_T_child: np.ndarray) -> None:
        T = parent_T_child
        p, R = T[:, :3, 3], T[:, :3, :3]
        n = len(T)
        if self.position_only:
            R0, ok = np.eye(3), np.ones(n, dtype=bool)
        else:
            R0, ok = robust_mean_rotation(R, n_sigma=self.n_sigma)
        ref = p[ok].mean(axis=0)
        cand = np.flatnonzero(ok)
        rng = np.random.default_rng(self.ransac_seed)
        triples = cand[sample_tuples(len(cand), 3, self.ransac_triples, rng)] if len(
            cand) >= 3 else np.zeros((0, 3), dtype=int)
        mask = ok.copy()
        if len(triples):
            hyp = [self._solve(p[t], R[t], ref) for t in triples]
            C = np.array([h[0] for h in hyp])
            B = np.array([h[1] for h in hyp])
            idx = cand[evenly_spaced(len(cand), self.ransac_score_samples)]
            thr = self.n_sigma * self.sigma_position
            cost = np.minimum(self._residual(C, B, p[idx], R[idx]) / thr, 1.0) ** 2
            best = int(np.argmin(cost.sum(axis=1)))
            new = (self._residual(C[best], B[best], p, R) <= thr) & ok
            if new.sum() >= self.min_samples():
                mask = new
        for _ in range(4):
            c, b = self._solve(p[mask], R[mask], ref)
            new = inlier_mask(self._residual(c, b, p, R), 3, self.n_sigma) & ok
            if new.sum() < self.min_samples() or np.array_equal(new, mask):
                break
            mask = new
        else:
            c, b = self._solve(p[mask], R[mask], ref)
        if not self.position_only:
            R0 = Rotation.from_matrix(R[mask]).mean().as_matrix()
        self.center_, self.center_child_, self.rest_rotation_ = c, b, R0
        self.inlier_mask_ = mask
        self.n_params_ = self.N_PARAMS

    # ---- interface --------------------------------------------------------------------
    def project(self, parent_T_child: np.ndarray) -> np.ndarray:
        """Latent rotation vectors q (n, 3) [rad] (closed form, see the class doc)."""
        self._check_fitted()
        T = check_transforms(parent_T_child, "parent_T_child")
        wp = 1.0 / self.sigma_position**2
        u = self.center_ - T[:, :3, 3]  # where R b should point
        B = wp * u[:, :, None] * self.center_child_[None, None, :]
        if self.position_only:
            B = B + 1e-9 * wp * np.eye(3)  # the turn about the centre-child line: none
        else:
            B = B + (0.5 / self.sigma_orientation**2) * T[:, :3, :3]
        U, _, Vt = np.linalg.svd(B)
        D = np.ones((len(T), 3))
        D[:, 2] = np.sign(np.linalg.det(U @ Vt))
        Rbest = (U * D[:, None, :]) @ Vt
        return Rotation.from_matrix(Rbest @ self.rest_rotation_.T).as_rotvec()

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Poses (n, 4, 4) turned by rotation vectors q (n, 3) [rad] about the centre."""
        self._check_fitted()
        q = np.asarray(q, dtype=np.float64).reshape(-1, 3)
        R = Rotation.from_rotvec(q).as_matrix() @ self.rest_rotation_
        return make_transforms(R, self.center_[None] - R @ self.center_child_)

    def params_dict(self) -> dict:
        """``center`` [3] m (parent frame), ``center_child`` [3] m (the same point in the
        child frame), ``rest_quat_xyzw`` [4] (R0, the child orientation at q = 0, parent
        frame); latent q: the rotation vector [rad] of the turn about the centre, in
        parent axes."""
        self._check_fitted()
        return {"center": self.center_.tolist(), "center_child": self.center_child_.tolist(),
                "rest_quat_xyzw": Rotation.from_matrix(self.rest_rotation_).as_quat(
                    canonical=True).tolist()}

    def uncertainty_deviations(self, params: Mapping) -> dict[str, np.ndarray]:
        """``center_mm`` (3,): the ball's centre ``params["center"]`` against this one."""
        return {"center_mm": point_deviation_mm(self.center_, params["center"])}

    # ---- export and drawing -----------------------------------------------------------
    def urdf_values(self, q: np.ndarray) -> np.ndarray:
        """The three revolute joints' values (n, 3) [rad] for latent rotation vectors q
        (n, 3): the intrinsic x-y-z Euler angles of the turn ``exp([q]x)``."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, 3)
        return Rotation.from_rotvec(q).as_euler(URDF_EULER)

    def urdf_joints(self, name: str, parent: str, child: str) -> list[UrdfJoint]:
        """Three ``revolute`` joints through the centre (parent axes x, y, z in turn:
        frame links ``<child>_ball_x``, ``<child>_ball_y``, ``<child>_ball``; values:
        :meth:`urdf_values`, limits: their range over the latent grid of the observed
        range) and a ``fixed`` joint carrying the part."""
        self._check_fitted()
        axes = [np.linspace(lo, hi, 5) for lo, hi in self.latent_range_]
        grid = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
        vals = self.urdf_values(grid)
        lims = [(float(v.min()), float(v.max())) for v in vals.T]
        fx, fy, fz = f"{child}_ball_x", f"{child}_ball_y", f"{child}_ball"
        at_centre = make_transforms(None, self.center_[None])[0]
        eye = np.eye(4)
        R0 = self.rest_rotation_
        return [UrdfJoint(name, "revolute", parent, fx, at_centre, axis=np.array([1.0, 0, 0]),
                          limits=lims[0], source=self, latent_index=0),
                UrdfJoint(f"{fx}__{fy}", "revolute", fx, fy, eye, axis=np.array([0, 1.0, 0]),
                          limits=lims[1], source=self, latent_index=1),
                UrdfJoint(f"{fy}__{fz}", "revolute", fy, fz, eye, axis=np.array([0, 0, 1.0]),
                          limits=lims[2], source=self, latent_index=2),
                UrdfJoint(f"{fz}__{child}", "fixed", fz, child,
                          make_transforms(R0, -(R0 @ self.center_child_))[0])]

    def drawing(self, ref: np.ndarray | None) -> dict[str, np.ndarray]:
        """The ball's centre, marked and labelled."""
        return {"centre": self.center_.copy(), "anchor": self.center_.copy()}

