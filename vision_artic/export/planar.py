"""The planar joint of URDF fitted to poses: the child moves in a plane of its parent and
turns about the plane's normal (a table pushed over the floor).

Joint frame J (``parent_T_joint``): origin the centroid of the child positions, rotation
the mean child orientation (so the joint value 0 is the mean pose and the child link frame
is the part frame). ``axis`` is the plane's unit normal in J. A configuration
``(x, y, theta)`` places the child at ``J @ [rot(axis, theta), x u + y v]`` with (u, v)
the in-plane basis of J: u the projection of J's x axis (its y axis when x is nearly
normal to the plane), v = axis x u. x, y in metres, theta in radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.geometry import (
    canonical_sign,
    check_transforms,
    invert,
    make_transforms,
    pose_errors,
    rot_about,
    vee_antisym,
)


@dataclass(frozen=True)
class PlanarJoint:
    """A fitted planar joint (see the module docstring for the frames).

    Attributes
    ----------
    parent_T_joint : ndarray of shape (4, 4)
        The joint frame J in the parent frame, metres.
    axis : ndarray of shape (3,)
        Unit plane normal, in J.
    u, v : ndarray of shape (3,)
        Unit in-plane directions of the x and y configuration values, in J.
    """

    parent_T_joint: np.ndarray
    axis: np.ndarray
    u: np.ndarray
    v: np.ndarray

    @classmethod
    def fit(cls, parent_T_child: np.ndarray) -> PlanarJoint:
        """The plane of the child positions (n, 4, 4): normal = their least-spread principal
        direction; J at their centroid with the mean orientation."""
        T = check_transforms(parent_T_child, "parent_T_child")
        p = T[:, :3, 3]
        centroid = p.mean(axis=0)
        _, _, vt = np.linalg.svd(p - centroid, full_matrices=False)
        normal = vt[-1] if len(p) >= 3 else np.array([0.0, 0.0, 1.0])
        R = Rotation.from_matrix(T[:, :3, :3]).mean().as_matrix()
        axis = canonical_sign(R.T @ normal)
        axis = axis / np.linalg.norm(axis)
        ref = np.eye(3)[0] if abs(axis[0]) < 0.9 else np.eye(3)[1]
        u = ref - np.dot(ref, axis) * axis
        u /= np.linalg.norm(u)
        return cls(make_transforms(R, centroid)[0], axis, u, np.cross(axis, u))

    def project(self, parent_T_child: np.ndarray) -> np.ndarray:
        """Configurations (n, 3) ``(x, y, theta)`` [m, m, rad] of poses (n, 4, 4): the
        in-plane position and the turn about the normal closest to each pose."""
        L = invert(self.parent_T_joint[None]) @ check_transforms(parent_T_child)
        d, M = L[:, :3, 3], L[:, :3, :3]
        a = self.axis
        # for M = rot(a, t): vee(M - M^T) = 2 sin t a and trace(M) - a^T M a = 2 cos t
        s = vee_antisym(M) @ a
        c = np.trace(M, axis1=1, axis2=2) - np.einsum("i,nij,j->n", a, M, a)
        return np.column_stack([d @ self.u, d @ self.v, np.arctan2(s, c)])

    def forward(self, config: np.ndarray) -> np.ndarray:
        """Child poses ``parent_T_child`` (n, 4, 4) of configurations (n, 3)."""
        config = np.atleast_2d(np.asarray(config, dtype=np.float64))
        R = rot_about(self.axis, config[:, 2])
        d = config[:, :1] * self.u + config[:, 1:2] * self.v
        return self.parent_T_joint[None] @ make_transforms(R, d)

    def errors(self, parent_T_child: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position [m] and orientation [rad] errors (n,) of poses at their projection."""
        T = check_transforms(parent_T_child)
        return pose_errors(self.forward(self.project(T)), T)
