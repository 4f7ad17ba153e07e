"""Prismatic link: the child slides along a fixed axis of its parent (Eq. 10-11)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.core.json_values import check_pose, check_unit_axis
from vision_artic.core.link_model import LinkModel
from vision_artic.core.selection_config import (
    DEFAULT_OUTLIER_RATIO,
    DEFAULT_SIGMA_ORIENTATION,
    DEFAULT_SIGMA_POSITION,
)
from vision_artic.core.urdf_types import UrdfJoint
from vision_artic.geometry import canonical_sign, check_transforms, from_pq, make_transforms
from vision_artic.learning.deviations import axis_deviation_deg
from vision_artic.learning.models.robust import (
    N_SIGMA,
    RANSAC_SEED,
    evenly_spaced,
    inlier_mask,
    robust_mean_rotation,
    sample_tuples,
)


def _perp_dist(p: np.ndarray, origin: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Distances of points (..., n, 3) to lines through origin (..., 3) along unit axis."""
    v = p - origin[..., None, :]
    along = np.einsum("...ni,...i->...n", v, axis)
    return np.linalg.norm(v - along[..., None] * axis[..., None, :], axis=-1)


class PrismaticLink(LinkModel):
    """The child translates along a unit axis ``e`` of the parent, orientation fixed.

    ``parent_T_child(q) = [R, origin + q e; 0, 1]``, q in metres, with
    ``parent_T_zero_ = [R, origin; 0, 1]`` the child pose at q = 0.

    Fit (robust, deterministic for a fixed ``ransac_seed``): the fixed orientation is the
    robust rotation mean (observations more than ``n_sigma`` robust standard deviations
    from it are outliers, unless ``position_only``); RANSAC over ``ransac_trials`` pairs
    of the remaining observations proposes axes (direction of the position difference;
    the ``ransac_hypotheses`` longest pairs are kept), each scored on up to
    ``ransac_score_samples`` observations by a truncated quadratic cost of the distances
    to the line with threshold ``n_sigma * sigma_position``; the best line's inliers are
    refined by PCA (principal direction of their positions), re-selecting inliers within
    ``n_sigma`` robust standard deviations of the distance to the line, and the
    orientation is re-averaged on them.

    Latent origin: q = 0 at the *first inlier* observation (as in the paper, Eq. 10),
    i.e. ``origin`` is that observation's position projected onto the line. The axis sign
    is chosen so that the mean latent value of the inliers is >= 0 (the range is mostly
    positive); when all observations coincide the axis is +x of the parent and the range
    is zero.

    ``n_params_ = 8``: the pose at q = 0 (6) plus the axis direction (2).

    Parameters
    ----------
    sigma_position, sigma_orientation, outlier_ratio, position_only
        As in :class:`~vision_artic.core.link_model.LinkModel`.
    n_sigma : float, default=N_SIGMA
        Inlier threshold, in (robust) standard deviations.
    ransac_trials : int, default=256
        RANSAC hypotheses drawn (pairs of observations).
    ransac_hypotheses : int, default=128
        Of these, the longest pairs scored.
    ransac_score_samples : int, default=400
        Observations (evenly spaced) each hypothesis is scored on.
    ransac_seed : int or None, default=RANSAC_SEED
        Seed of the RANSAC sampler.

    Attributes
    ----------
    axis_ : ndarray of shape (3,)
        Unit sliding direction, in the parent frame.
    parent_T_zero_ : ndarray of shape (4, 4)
        Child pose at q = 0 in the parent frame (translation in metres): its rotation is
        the fixed child orientation, its translation the origin of the sliding line.
    inlier_mask_ : ndarray of shape (n_train,), bool
        Observations the final fit used.
    """

    type_name = "prismatic"
    n_dof = 1
    dofs = (1,)
    rank = 10
    latent_units = ("m",)
    urdf_approximation = "prismatic"
    colour = (31, 119, 180, 255)

    def __init__(self, *, sigma_position: float = DEFAULT_SIGMA_POSITION,
                 sigma_orientation: float = DEFAULT_SIGMA_ORIENTATION,
                 outlier_ratio: float = DEFAULT_OUTLIER_RATIO,
                 position_only: bool = False, n_sigma: float = N_SIGMA,
                 ransac_trials: int = 256, ransac_hypotheses: int = 128,
                 ransac_score_samples: int = 400,
                 ransac_seed: int | None = RANSAC_SEED) -> None:
        super().__init__(sigma_position=sigma_position, sigma_orientation=sigma_orientation,
                         outlier_ratio=outlier_ratio, position_only=position_only)
        self.n_sigma = n_sigma
        self.ransac_trials = ransac_trials
        self.ransac_hypotheses = ransac_hypotheses
        self.ransac_score_samples = ransac_score_samples
        self.ransac_seed = ransac_seed

    @classmethod
    def validate_params(cls, params: Mapping) -> None:
        """``params.axis`` must be a unit 3-vector and ``origin``/``quat_xyzw`` the pose at
        q = 0 (what :meth:`from_params` reads; VisionArticError otherwise)."""
        super().validate_params(params)
        check_unit_axis(params)
        check_pose(params, "params", translation="origin")

    def min_samples(self) -> int:
        """Two observations define an axis."""
        return 2

    def _fit(self, parent_T_child: np.ndarray) -> None:
        T = parent_T_child
        p = T[:, :3, 3]
        n = len(T)
        if self.position_only:
            R0, rot_ok = np.eye(3), np.ones(n, dtype=bool)
        else:
            R0, rot_ok = robust_mean_rotation(T[:, :3, :3], n_sigma=self.n_sigma)
        mask = self._ransac(p, rot_ok)
        # refine on inliers: PCA line, re-select inliers by distance to it
        for _ in range(4):
            centre, axis = self._pca_line(p[mask])
            new = inlier_mask(_perp_dist(p, centre, axis), 2, self.n_sigma) & rot_ok
            if not new.any() or np.array_equal(new, mask):
                break
            mask = new
        else:
            centre, axis = self._pca_line(p[mask])
        if not self.position_only:
            R0 = Rotation.from_matrix(T[mask, :3, :3]).mean().as_matrix()
        first = int(np.flatnonzero(mask)[0])
        origin = centre + np.dot(p[first] - centre, axis) * axis
        if np.mean((p[mask] - origin) @ axis) < 0:
            axis = -axis
        self.axis_ = axis
        self.parent_T_zero_ = make_transforms(R0, origin)[0]
        self.inlier_mask_ = mask
        self.n_params_ = 8

    def _ransac(self, p: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """Inlier mask (n,) of the best RANSAC line (all of ``ok`` if no hypothesis)."""
        cand = np.flatnonzero(ok)
        rng = np.random.default_rng(self.ransac_seed)
        pairs = cand[sample_tuples(len(cand), 2, self.ransac_trials, rng)]
        if len(pairs) == 0:
            return ok.copy()
        d = p[pairs[:, 1]] - p[pairs[:, 0]]
        length = np.linalg.norm(d, axis=1)
        order = np.argsort(-length, kind="stable")[:self.ransac_hypotheses]
        order = order[length[order] > 1e-12]
        if len(order) == 0:
            return ok.copy()
        axes = d[order] / length[order, None]
        origins = p[pairs[order, 0]]
        thr = self.n_sigma * self.sigma_position
        score_idx = cand[evenly_spaced(len(cand), self.ransac_score_samples)]
        dist = _perp_dist(p[score_idx][None], origins, axes)  # (k, m)
        cost = np.minimum(dist / thr, 1.0) ** 2
        best = int(np.argmin(cost.sum(axis=1)))
        return (_perp_dist(p, origins[best], axes[best]) <= thr) & ok

    @staticmethod
    def _pca_line(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centroid (3,) and principal unit direction (3,), canonical sign, of points (m, 3).

        +x when the points do not spread (fewer than two or all equal).
        """
        centre = p.mean(axis=0)
        X = p - centre
        if len(p) < 2 or not np.any(np.abs(X) > 1e-12):
            return centre, np.array([1.0, 0.0, 0.0])
        _, _, vt = np.linalg.svd(X, full_matrices=False)
        return centre, canonical_sign(vt[0])

    def project(self, parent_T_child: np.ndarray) -> np.ndarray:
        """Latent q (n, 1) [m]: the position along the axis relative to the origin of
        ``parent_T_zero_``."""
        self._check_fitted()
        T = check_transforms(parent_T_child, "parent_T_child")
        return ((T[:, :3, 3] - self.parent_T_zero_[:3, 3]) @ self.axis_)[:, None]

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Poses ``parent_T_child`` (n, 4, 4): ``parent_T_zero_`` moved by q axis_, for
        q (n, 1) [m]."""
        self._check_fitted()
        q = np.asarray(q, dtype=np.float64).reshape(-1, 1)
        T0 = self.parent_T_zero_
        return make_transforms(T0[None, :3, :3], T0[:3, 3] + q * self.axis_)

    def params_dict(self) -> dict:
        """``{"axis": [3] unit, "origin": [3] m, "quat_xyzw": [4]}``, all in the parent frame."""
        self._check_fitted()
        T0 = self.parent_T_zero_
        return {"axis": self.axis_.tolist(), "origin": T0[:3, 3].tolist(),
                "quat_xyzw": Rotation.from_matrix(T0[:3, :3]).as_quat(canonical=True).tolist()}

    def uncertainty_deviations(self, params: Mapping) -> dict[str, np.ndarray]:
        """``axis_deg`` (2,): the sliding direction ``params["axis"]`` against this one."""
        return {"axis_deg": axis_deviation_deg(self.axis_, params["axis"])}

    @classmethod
    def from_params(cls, params: Mapping, latent_range: np.ndarray, n_train: int, *,
                    init: Mapping) -> PrismaticLink:
        """The model of ``params`` (see :meth:`params_dict`), restored without fitting."""
        model = cls(**init)
        model.axis_ = np.asarray(params["axis"], dtype=np.float64)
        model.parent_T_zero_ = from_pq(np.asarray([params["origin"]], dtype=np.float64),
                                       np.asarray([params["quat_xyzw"]], dtype=np.float64))[0]
        return model._restored(latent_range, n_train, 8)

    @classmethod
    def sim_motion(cls, q: np.ndarray, axis: np.ndarray | None, center: np.ndarray | None,
                   params: Mapping) -> np.ndarray:
        """Translations (n, 4, 4) by q (n, 1) [m] along the unit ``axis``."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, 1)
        a = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
        return make_transforms(None, q * a)

    def urdf_joints(self, name: str, parent: str, child: str) -> list[UrdfJoint]:
        """One ``prismatic`` joint at the pose at q = 0, the axis in its frame."""
        self._check_fitted()
        lo, hi = self.latent_range_[0]
        T0 = self.parent_T_zero_
        return [UrdfJoint(name, "prismatic", parent, child, T0, axis=T0[:3, :3].T @ self.axis_,
                          limits=(float(lo), float(hi)), source=self)]
