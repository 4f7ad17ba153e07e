"""One link's joint-constrained refinement: the joint's parameters, each frame's latent
value and the parent part's pose, fitted to the markers' image corners over all frames.

Unknowns: the joint's parameter vector (:mod:`vision_artic.refine.joints`), and per
frame in which both parts are seen the parent's pose ``cam_T_parent`` (6: a rotation
vector applied on the left and a translation, camera frame; none when the parent is a
static camera) and the latent value q. Each visible marker of either part contributes
its four corners: the marker's corners in its part frame (``part_T_marker`` of the
grouping), placed by ``cam_T_parent`` or ``cam_T_parent @ parent_T_child(q)`` and
projected by the camera with its lens model, against the detected corners (pixels of
the image as seen). ``scipy.optimize.least_squares`` (trust region, ``soft_l1`` loss,
finite differences over the block-sparse Jacobian). A weak prior on each latent value
fixes the latent origin (a gauge).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix
from scipy.spatial.transform import Rotation

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.link_model import LinkModel
from vision_artic.geometry import make_transforms, relative
from vision_artic.refine.joints import JointParams

__all__ = ["LinkObservations", "LinkRefinement", "refine_link"]


@dataclass
class LinkObservations:
    """The corners one link's refinement fits.

    Attributes
    ----------
    frames : ndarray of shape (k,), int64
        The frames in which both parts are seen.
    cam_T_parent : ndarray of shape (k, 4, 4)
        The parent's fused pose in those frames (identity for a static camera), metres.
    cam_T_child : ndarray of shape (k, 4, 4)
        The child's fused pose, metres.
    frame_index : ndarray of shape (r,), int64
        The frame (index into ``frames``) of each marker observation.
    on_child : ndarray of shape (r,), bool
        The observation is of a marker of the child part (else of the parent).
    object_points : ndarray of shape (r, 4, 3)
        The marker's corners in its part's frame, metres.
    corners : ndarray of shape (r, 4, 2)
        The detected corners, pixels.
    parent_fixed : bool
        The parent is a static camera: its pose is not an unknown.
    reproj_err : ndarray of shape (r,) or None
        The tracker's RMS corner error of each observation under its own pose, pixels.
    """

    frames: np.ndarray
    cam_T_parent: np.ndarray
    cam_T_child: np.ndarray
    frame_index: np.ndarray
    on_child: np.ndarray
    object_points: np.ndarray
    corners: np.ndarray
    parent_fixed: bool
    reproj_err: np.ndarray | None = None


@dataclass
class LinkRefinement:
    """What one link's refinement found.

    Attributes
    ----------
    model : LinkModel
        The joint re-estimated (same family as the learner's).
    frames : ndarray of shape (k,), int64
        The frames it used.
    cam_T_parent, cam_T_child : ndarray of shape (k, 4, 4)
        The parts' poses under it, metres.
    q : ndarray of shape (k,)
        The latent values (the family's units).
    rms_before, rms_after : float
        Median over the observations of their RMS corner error (pixels) under the
        learner's model on the fused parent poses, and under the refined one.
    rms_after_p90 : float
        The 90th percentile of those errors under the refined one, pixels.
    converged : bool
        ``least_squares`` stopped on a tolerance (not on its evaluation budget).
    """

    model: LinkModel
    frames: np.ndarray
    cam_T_parent: np.ndarray
    cam_T_child: np.ndarray
    q: np.ndarray
    rms_before: float
    rms_after: float
    converged: bool
    rms_after_p90: float = float("nan")


class _Problem:
    """Residuals and their sparsity for one link."""

    def __init__(self, obs: LinkObservations, joint: JointParams,
                 intrinsics: CameraIntrinsics, sigma_px: float) -> None:
        self.obs, self.joint, self.cam, self.sigma = obs, joint, intrinsics, sigma_px
        self.k = len(obs.frames)
        self.per = 1 if obs.parent_fixed else 7
        self.g = joint.n_params
        self.R_base = obs.cam_T_parent[:, :3, :3]
        self.t_base = obs.cam_T_parent[:, :3, 3]
        self.q0 = joint.project(relative(obs.cam_T_parent, obs.cam_T_child))
        self.n_obs = len(obs.frame_index)
        # each observation's pose in the stack [parents; children], its corners (r, 3, 4)
        self.pose_index = obs.frame_index + self.k * obs.on_child
        self.obj_t = np.ascontiguousarray(np.swapaxes(obs.object_points, 1, 2))

    @property
    def n_unknowns(self) -> int:
        return self.g + self.per * self.k

    def unpack(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The joint's ``x``, ``cam_T_parent`` (k, 4, 4) and q (k,) of the vector z."""
        x = z[:self.g]
        block = z[self.g:].reshape(self.k, self.per)
        q = self.q0 + block[:, -1]
        if self.obs.parent_fixed:
            base = self.obs.cam_T_parent
        else:
            R = Rotation.from_rotvec(block[:, 0:3]).as_matrix() @ self.R_base
            base = make_transforms(R, self.t_base + block[:, 3:6])
        return x, base, q

    def poses(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        x, base, q = self.unpack(z)
        child = base @ self.joint.forward(x, q)
        return x, base, child, q

    def corner_errors(self, z: np.ndarray) -> np.ndarray:
        """Projected minus detected corners (r, 4, 2), pixels."""
        _, base, child, _ = self.poses(z)
        T = np.concatenate([base, child])[self.pose_index]
        p = np.swapaxes(T[:, :3, :3] @ self.obj_t + T[:, :3, 3:], 1, 2)
        p[..., 2] = np.maximum(p[..., 2], 1e-6)  # behind the camera: a large error
        return self.cam.project_points(p) - self.obs.corners

    def residuals(self, z: np.ndarray) -> np.ndarray:
        e = self.corner_errors(z).reshape(-1) / self.sigma
        dq = z[self.g:].reshape(self.k, self.per)[:, -1]
        return np.concatenate([e, dq / self._q_scale])

    @property
    def _q_scale(self) -> float:
        """The latent values' weak prior (a width of ten ranges about the learner's):
        it fixes the latent origin, a gauge, and moves nothing else."""
        spread = float(np.ptp(self.q0)) if self.k else 0.0
        return 10.0 * max(spread, 1e-3)

    def sparsity(self) -> lil_matrix:
        o = self.obs
        S = lil_matrix((8 * self.n_obs + self.k, self.n_unknowns), dtype=np.int8)
        for r in range(self.n_obs):
            rows = slice(8 * r, 8 * r + 8)
            start = self.g + self.per * int(o.frame_index[r])
            if not o.parent_fixed:
                S[rows, start:start + 6] = 1
            if o.on_child[r]:
                S[rows, :self.g] = 1
                S[rows, start + self.per - 1] = 1
        for i in range(self.k):
            S[8 * self.n_obs + i, self.g + self.per * i + self.per - 1] = 1
        return S


def _rms(err: np.ndarray) -> np.ndarray:
    """RMS corner error (r,) of corner errors (r, 4, 2)."""
    return np.sqrt(np.mean(np.sum(err ** 2, axis=-1), axis=-1))


def refine_link(obs: LinkObservations, joint: JointParams, intrinsics: CameraIntrinsics,
                *, sigma_px: float = 0.5, max_nfev: int = 40,
                inlier_px: np.ndarray | float = np.inf) -> LinkRefinement:
    """Fit the joint, the latent values and the parent's poses to the corners.

    Parameters
    ----------
    obs : LinkObservations
        The link's marker corners over its frames.
    joint : JointParams
        The joint around the learner's model (the start).
    intrinsics : CameraIntrinsics
        The camera of the corners.
    sigma_px : float
        Corner noise (pixels): the residuals' unit, the ``soft_l1`` loss turning linear
        beyond two of it.
    max_nfev : int
        ``least_squares``' budget of iterations (residual evaluations not counting the
        Jacobian's finite differences).
    inlier_px : float or ndarray of shape (r,)
        RMS corner error (pixels) under which an observation fits the refined joint: the
        latent range is that of the frames whose child observations all fit (of all
        frames when none does).
    """
    prob = _Problem(obs, joint, intrinsics, sigma_px)
    z0 = np.zeros(prob.n_unknowns)
    before = float(np.median(_rms(prob.corner_errors(z0))))
    sol = least_squares(prob.residuals, z0, jac_sparsity=prob.sparsity(), loss="soft_l1",
                        f_scale=2.0, x_scale="jac", method="trf", max_nfev=max_nfev,
                        tr_solver="lsmr")
    if not np.all(np.isfinite(sol.x)):
        raise ValueError("the refinement diverged")
    x, base, child, q = prob.poses(sol.x)
    after = _rms(prob.corner_errors(sol.x))
    bad = np.zeros(prob.k, dtype=bool)
    misfit = obs.on_child & (after > inlier_px)
    bad[obs.frame_index[misfit]] = True
    model = joint.to_model(x, q if bad.all() else q[~bad])
    return LinkRefinement(model=model, frames=obs.frames, cam_T_parent=base,
                          cam_T_child=child, q=q, rms_before=before,
                          rms_after=float(np.median(after)), converged=bool(sol.status > 0),
                          rms_after_p90=float(np.percentile(after, 90)))
