"""Rigid link: the child does not move relative to its parent (Eq. 9)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from vision_artic.core.json_values import check_pose
from vision_artic.core.link_model import LinkModel
from vision_artic.core.selection_config import (
    DEFAULT_OUTLIER_RATIO,
    DEFAULT_SIGMA_ORIENTATION,
    DEFAULT_SIGMA_POSITION,
)
from vision_artic.core.urdf_types import UrdfJoint
from vision_artic.geometry import (
    check_transforms,
    mean_transform,
    pose_from_json,
    pose_to_json,
    rotation_angle,
)
from vision_artic.learning.deviations import point_deviation_mm, rotation_deviation_deg
from vision_artic.learning.models.robust import N_SIGMA, inlier_mask


class RigidLink(LinkModel):
    """A fixed transform between two parts, the robust mean of the observations.

    The mean is :func:`vision_artic.geometry.mean_transform` (arithmetic mean of the
    positions, chordal L2 mean of the rotations), re-fitted up to four times on the
    observations within ``n_sigma`` robust standard deviations (estimated from the median
    residual) of the current mean, in position and, unless ``position_only``, in orientation; a
    flipped pose therefore does not bias it. No latent action (``n_dof = 0``);
    ``n_params_ = 6`` (3 translation + 3 rotation; also with ``position_only``).

    Parameters
    ----------
    sigma_position, sigma_orientation, outlier_ratio, position_only
        As in :class:`~vision_artic.core.link_model.LinkModel`.
    n_sigma : float, default=N_SIGMA
        Inlier threshold, in robust standard deviations.

    Attributes
    ----------
    parent_T_child_ : ndarray of shape (4, 4)
        The fitted child pose in the parent frame (metres).
    inlier_mask_ : ndarray of shape (n_train,), bool
        Observations the final mean was computed from.
    """

    type_name = "rigid"
    n_dof = 0
    dofs = (0,)
    rank = 0
    colour = (150, 150, 150, 255)

    def __init__(self, *, sigma_position: float = DEFAULT_SIGMA_POSITION,
                 sigma_orientation: float = DEFAULT_SIGMA_ORIENTATION,
                 outlier_ratio: float = DEFAULT_OUTLIER_RATIO,
                 position_only: bool = False, n_sigma: float = N_SIGMA) -> None:
        super().__init__(sigma_position=sigma_position, sigma_orientation=sigma_orientation,
                         outlier_ratio=outlier_ratio, position_only=position_only)
        self.n_sigma = n_sigma

    def _fit(self, parent_T_child: np.ndarray) -> None:
        T = parent_T_child
        mask = np.ones(len(T), dtype=bool)
        for _ in range(4):
            M = mean_transform(T[mask])[0]
            new = self._inliers(M, T)
            if not new.any() or np.array_equal(new, mask):
                break
            mask = new
        else:
            M = mean_transform(T[mask])[0]
        self.parent_T_child_ = M
        self.inlier_mask_ = mask
        self.n_params_ = 6

    def _inliers(self, M: np.ndarray, T: np.ndarray) -> np.ndarray:
        ok = inlier_mask(np.linalg.norm(T[:, :3, 3] - M[:3, 3], axis=1), 3, self.n_sigma)
        if not self.position_only:
            ok &= inlier_mask(rotation_angle(M[None, :3, :3], T[:, :3, :3]), 3, self.n_sigma)
        return ok

    def project(self, parent_T_child: np.ndarray) -> np.ndarray:
        """No latent action: an empty array of shape (n, 0)."""
        self._check_fitted()
        return np.zeros((len(check_transforms(parent_T_child, "parent_T_child")), 0))

    def forward(self, q: np.ndarray) -> np.ndarray:
        """The fixed pose (n, 4, 4) for each of the n rows of ``q`` (n, 0)."""
        self._check_fitted()
        n = len(np.atleast_2d(q)) if np.ndim(q) else 1
        return np.broadcast_to(self.parent_T_child_, (n, 4, 4)).copy()

    def params_dict(self) -> dict:
        """``{"translation": [3] m, "quat_xyzw": [4]}``, the child pose in the parent frame."""
        self._check_fitted()
        return pose_to_json(self.parent_T_child_)

    def uncertainty_deviations(self, params: Mapping) -> dict[str, np.ndarray]:
        """``position_mm`` (3,) and ``orientation_deg`` (3,): the other pose of ``params``
        (``translation``, ``quat_xyzw``) against this one."""
        mine = self.params_dict()
        return {"position_mm": point_deviation_mm(mine["translation"], params["translation"]),
                "orientation_deg": rotation_deviation_deg(mine["quat_xyzw"],
                                                          params["quat_xyzw"])}

    @classmethod
    def validate_params(cls, params: Mapping) -> None:
        """``params`` must hold the child's pose, ``translation`` [3] m and ``quat_xyzw``
        (what :meth:`from_params` reads; VisionArticError otherwise)."""
        super().validate_params(params)
        check_pose(params, "params")

    @classmethod
    def from_params(cls, params: Mapping, latent_range: np.ndarray, n_train: int, *,
                    init: Mapping) -> RigidLink:
        """The model of ``params`` (see :meth:`params_dict`), restored without fitting."""
        model = cls(**init)
        model.parent_T_child_ = pose_from_json(params)
        return model._restored(latent_range, n_train, 6)

    @classmethod
    def sim_motion(cls, q: np.ndarray, axis: np.ndarray | None, center: np.ndarray | None,
                   params: Mapping) -> np.ndarray:
        """No motion: identities (n, 4, 4) for the n rows of ``q`` (n, 0)."""
        n = len(q) if np.ndim(q) == 2 else 1
        return np.broadcast_to(np.eye(4), (n, 4, 4)).copy()

    def urdf_joints(self, name: str, parent: str, child: str) -> list[UrdfJoint]:
        """One ``fixed`` joint at the fitted pose."""
        self._check_fitted()
        return [UrdfJoint(name, "fixed", parent, child, self.parent_T_child_)]
