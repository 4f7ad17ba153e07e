"""The joints the refinement re-estimates, as small parameter vectors around a learned
model: a rotational link's hinge line and pose at angle 0, a prismatic link's axis and
pose at 0.

Each :class:`JointParams` starts from a fitted link model of the learner (its family's
public attributes), maps a parameter vector ``x`` (the perturbation from that start,
tangent coordinates: radians and metres) and latent values ``q`` (n,) to poses
``parent_T_child`` (n, 4, 4), and turns the solution back into a model of the same
family through the family's own ``from_params``. Gauges (a hinge centre along its axis,
the latent origin) are left out of ``x`` or fixed by the caller.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.core.link_model import LinkModel
from vision_artic.geometry import (
    make_transforms,
    perpendicular_basis,
    pose_to_json,
    rot_about,
)
from vision_artic.learning.models.hinge import hinge_frame

__all__ = ["JointParams", "joint_params"]


def _tilted(axis: np.ndarray, ab: np.ndarray) -> np.ndarray:
    """Unit ``axis`` (3,) tilted by the tangent coordinates ``ab`` (2,) [rad]."""
    u, v = perpendicular_basis(axis)
    n = axis + ab[0] * u + ab[1] * v
    return n / np.linalg.norm(n)


class JointParams:
    """A one-dof joint as a vector around a learned model (base class).

    Attributes
    ----------
    model : LinkModel
        The learned model it starts from (not modified).
    n_params : int
        Length of ``x``.
    """

    n_params: int = 0

    def __init__(self, model: LinkModel) -> None:
        self.model = model

    def forward(self, x: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Poses ``parent_T_child`` (n, 4, 4), metres, for the parameters ``x``
        (n_params,) and latent values ``q`` (n,)."""
        raise NotImplementedError

    def project(self, parent_T_child: np.ndarray) -> np.ndarray:
        """Latent values (n,) of poses ``parent_T_child`` (n, 4, 4) under the start model."""
        return np.asarray(self.model.project(parent_T_child), dtype=np.float64).reshape(-1)

    def to_model(self, x: np.ndarray, q: np.ndarray) -> LinkModel:
        """The family's model of parameters ``x``, its latent range that of ``q`` (n,)."""
        raise NotImplementedError

    def geometry(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The joint's unit axis (3,) and (rotational) a point of its line (3,), metres,
        parent frame."""
        raise NotImplementedError

    def _restore(self, params: dict, q: np.ndarray) -> LinkModel:
        m = self.model
        rng = np.array([[float(np.min(q)), float(np.max(q))]]) if len(q) else m.latent_range_
        return type(m).from_params(params, rng, int(m.n_train_), init=m.get_params())


class RotationalParams(JointParams):
    """``parent_T_child(q) = A(n, c, q) @ T0``: T0 (the pose at q = 0) turned by q [rad]
    about the line through ``c`` along ``n``.

    ``x``: the axis tilt (2, rad), the centre's shift in the plane normal to the start
    axis (2, m), T0's rotation (3, rad, rotation vector applied on the left) and
    translation (3, m).
    """

    n_params = 10

    def __init__(self, model: LinkModel) -> None:
        super().__init__(model)
        self.n0 = np.asarray(model.axis_, dtype=np.float64)
        self.c0 = np.asarray(model.center_, dtype=np.float64)
        self.T0 = np.asarray(model.parent_T_zero_, dtype=np.float64)
        self.u, self.v = perpendicular_basis(self.n0)

    def _parts(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        n = _tilted(self.n0, x[0:2])
        c = self.c0 + x[2] * self.u + x[3] * self.v
        R0 = Rotation.from_rotvec(x[4:7]).as_matrix() @ self.T0[:3, :3]
        p0 = self.T0[:3, 3] + x[7:10]
        return n, c, R0, p0

    def forward(self, x: np.ndarray, q: np.ndarray) -> np.ndarray:
        n, c, R0, p0 = self._parts(x)
        R = rot_about(n, np.asarray(q, dtype=np.float64))  # (k, 3, 3)
        t = c + (R @ (p0 - c))
        return make_transforms(R @ R0, t)

    def geometry(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        n, c, _, _ = self._parts(x)
        return n, c

    def to_model(self, x: np.ndarray, q: np.ndarray) -> LinkModel:
        n, c, R0, p0 = self._parts(x)
        if float(np.dot(n, self.n0)) < 0:  # keep the learner's axis sign (and so its q)
            n = -n
        T0 = make_transforms(R0, p0)[0]
        # the centre canonical as the learner's: the axis point nearest the start centre
        c = c + np.dot(self.c0 - c, n) * n
        _, hinge = hinge_frame(n, c, p0)
        params = {"axis": n.tolist(), "center": c.tolist(),
                  "zero_pose": pose_to_json(T0),
                  "offset": pose_to_json(np.linalg.inv(hinge) @ T0),
                  "latent_cut": float(self.model.cut_)}
        return self._restore(params, q)


class PrismaticParams(JointParams):
    """``parent_T_child(q) = [R0, o + q e]``: the pose at q = 0 moved by q [m] along e.

    ``x``: the axis tilt (2, rad), R0's rotation (3, rad, on the left) and the origin's
    shift (3, m).
    """

    n_params = 8

    def __init__(self, model: LinkModel) -> None:
        super().__init__(model)
        self.e0 = np.asarray(model.axis_, dtype=np.float64)
        self.T0 = np.asarray(model.parent_T_zero_, dtype=np.float64)

    def _parts(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        e = _tilted(self.e0, x[0:2])
        R0 = Rotation.from_rotvec(x[2:5]).as_matrix() @ self.T0[:3, :3]
        return e, R0, self.T0[:3, 3] + x[5:8]

    def forward(self, x: np.ndarray, q: np.ndarray) -> np.ndarray:
        e, R0, o = self._parts(x)
        q = np.asarray(q, dtype=np.float64).reshape(-1, 1)
        return make_transforms(np.broadcast_to(R0, (len(q), 3, 3)), o + q * e)

    def geometry(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        e, _, o = self._parts(x)
        return e, o

    def to_model(self, x: np.ndarray, q: np.ndarray) -> LinkModel:
        e, R0, o = self._parts(x)
        if float(np.dot(e, self.e0)) < 0:
            e = -e
        quat = Rotation.from_matrix(R0).as_quat(canonical=True)
        params = {"axis": e.tolist(), "origin": o.tolist(), "quat_xyzw": quat.tolist()}
        return self._restore(params, q)


#: The families the refinement knows, by ``type_name``.
_FAMILIES: dict[str, type[JointParams]] = {"rotational": RotationalParams,
                                           "prismatic": PrismaticParams}


def joint_params(model: LinkModel) -> JointParams | None:
    """The refinement's parameters of a fitted link model; None for a family it does
    not re-estimate (rigid, non-parametric, several dof)."""
    cls = _FAMILIES.get(model.type_name)
    if cls is None or getattr(model, "position_only", False):
        return None
    return cls(model)

