"""Articulated objects for the simulator: rigid parts, joints, markers and box geometry.

World frame: z up, x to the right and y away from the default camera (which looks
roughly along +y); objects face -y. Every part frame has the world's orientation when
all joints are at q = 0. Marker frames are OpenCV's (origin at the square's centre,
x right, y up as printed, z out of the face). Metres and radians throughout.

A closed chain is a tree of joints plus loop-closing joints and a :class:`LoopMechanism`
giving every joint's latent value from the mechanism's own. The built-in objects are in
:mod:`~vision_artic.sim.catalog`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from vision_artic.errors import VisionArticError
from vision_artic.geometry import invert, make_transforms
from vision_artic.learning.models import LINK_MODELS, LinkModel
from vision_artic.sim.joints import garage_motion, planar_motion

#: Simulator joints of no link-model family, and the family the learner should select.
SIM_ONLY_TYPES = {"garage": "lle_gp", "planar": "lle_gp"}


def family_joint_types() -> tuple[str, ...]:
    """The link-model families of :data:`LINK_MODELS` that simulate their own joint
    (:meth:`LinkModel.sim_motion`), in their order."""
    return tuple(t for t, cls in LINK_MODELS.items()
                 if cls.sim_motion.__func__ is not LinkModel.sim_motion.__func__)


def learner_type(joint_type: str) -> str:
    """The link model the learner should select for a simulator joint type."""
    return SIM_ONLY_TYPES.get(joint_type, joint_type)


#: Every simulator joint type when this module was imported (the families first).
JOINT_TYPES = (*family_joint_types(), *SIM_ONLY_TYPES)
#: The link model the learner should select for each simulator joint type.
LEARNER_TYPE = {t: learner_type(t) for t in JOINT_TYPES}


def pose(t: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
         R: np.ndarray | None = None) -> np.ndarray:
    """One (4, 4) transform from a rotation matrix (3, 3) (identity if None) and t [m]."""
    return make_transforms(None if R is None else np.asarray(R)[None],
                           np.asarray(t, dtype=np.float64)[None])[0]


def look_at(eye: np.ndarray, target: np.ndarray,
            up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """``cam_T_world`` (4, 4) of an OpenCV camera (x right, y down, z forward) at ``eye``
    looking at ``target`` (world points, metres) with the world's ``up`` pointing up."""
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    world_T_cam = pose(eye, np.stack([x, y, z], axis=1))
    return invert(world_T_cam)[0]


@dataclass
class Marker:
    """A square fiducial marker fixed on a part.

    Attributes
    ----------
    id : int
        Marker id, distinct within an object.
    part : str
        Name of the part carrying it.
    part_T_marker : ndarray of shape (4, 4)
        Marker frame (OpenCV's) in the part frame, metres.
    size_m : float
        Side of the black square, metres.
    """

    id: int
    part: str
    part_T_marker: np.ndarray
    size_m: float


@dataclass
class Box:
    """Visual geometry of a part (for the video renderer).

    Attributes
    ----------
    part : str
        Part the box belongs to.
    part_T_box : ndarray of shape (4, 4)
        Box centre frame in the part frame.
    size_m : ndarray of shape (3,)
        Full extents along the box axes, metres.
    color_bgr : tuple of int
        Colour, 0-255 each, OpenCV's BGR order.
    """

    part: str
    part_T_box: np.ndarray
    size_m: np.ndarray
    color_bgr: tuple[int, int, int]


@dataclass
class Joint:
    """A joint between a parent part and a child part.

    Attributes
    ----------
    parent, child : str
        Part names.
    type : str
        A link-model family that simulates its joint (``"rigid"``, ``"prismatic"``,
        ``"rotational"``, ``"helical"``, ``"spherical"``: its
        :meth:`LinkModel.sim_motion`), ``"garage"`` or ``"planar"``.
    dof : int
        Number of latent values (0 for rigid).
    limits : ndarray of shape (dof, 2)
        Range of each latent value (radians for rotational, metres otherwise).
    origin : ndarray of shape (4, 4)
        ``parent_T_child`` at q = 0.
    axis : ndarray of shape (3,) or None
        Rotation axis (rotational, helical) or sliding direction (prismatic), unit,
        parent frame; the plane normal for planar.
    center : ndarray of shape (3,) or None
        A point on the rotation axis (rotational, helical) or the ball's centre
        (spherical), parent frame, metres.
    params : dict
        Type-specific parameters: ``pitch`` (m/rad) for helical; ``axes`` (2, 3) for
        planar; ``panel_length``, ``straight``, ``radius`` for garage.
    """

    parent: str
    child: str
    type: str
    dof: int
    limits: np.ndarray
    origin: np.ndarray = field(default_factory=lambda: np.eye(4))
    axis: np.ndarray | None = None
    center: np.ndarray | None = None
    params: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        types = (*family_joint_types(), *SIM_ONLY_TYPES)
        if self.type not in types:
            raise VisionArticError(f"joint {self.parent}-{self.child}: unknown type "
                                   f"{self.type!r}; expected one of {', '.join(types)}")
        self.limits = np.asarray(self.limits, dtype=np.float64).reshape(self.dof, 2)
        self.origin = np.asarray(self.origin, dtype=np.float64).reshape(4, 4)
        if self.axis is not None:
            a = np.asarray(self.axis, dtype=np.float64).reshape(3)
            self.axis = a / np.linalg.norm(a)
        if self.center is not None:
            self.center = np.asarray(self.center, dtype=np.float64).reshape(3)

    def motion(self, q: np.ndarray) -> np.ndarray:
        """Transforms (n, 4, 4) applied in the parent frame (or, for garage, in the
        child's closed frame) for latent values ``q`` (n, dof)."""
        q = np.asarray(q, dtype=np.float64)
        if self.type in LINK_MODELS:
            if self.dof:
                q = q.reshape(-1, self.dof)
            return LINK_MODELS[self.type].sim_motion(q, self.axis, self.center, self.params)
        q = q.reshape(-1, self.dof)
        if self.type == "planar":
            return planar_motion(q, self.params["axes"])
        return garage_motion(q, self.params["panel_length"], self.params["straight"],
                                self.params["radius"])

    def parent_T_child(self, q: np.ndarray) -> np.ndarray:
        """Pose of the child in the parent frame for latent values ``q`` (n, dof),
        (n, 4, 4); for rigid joints q is (n, 0)."""
        m = self.motion(q)
        if self.type == "garage":
            return self.origin @ m
        return m @ self.origin


@dataclass
class LoopMechanism:
    """How a closed chain moves: its own latent values give every joint's.

    Attributes
    ----------
    dof : int
        Degrees of freedom of the whole mechanism.
    limits : ndarray of shape (dof, 2)
        Range of each of the mechanism's latent values (radians or metres).
    joint_latents : callable
        ``joint_latents(u)`` with u (n, dof) returns one (n, dof_i) array per joint of
        the object's ``joints`` followed by one per joint of its ``loops``: the loop
        closure solved.
    """

    dof: int
    limits: np.ndarray
    joint_latents: Callable[[np.ndarray], list[np.ndarray]]

    def __post_init__(self) -> None:
        self.limits = np.asarray(self.limits, dtype=np.float64).reshape(self.dof, 2)


@dataclass
class ArticulatedObject:
    """A kinematic tree of rigid parts carrying markers, possibly closed by loops.

    Attributes
    ----------
    name : str
        Object name (one of OBJECT_NAMES for the built-in ones).
    parts : list of str
        Part names; ``parts[0]`` is the root, fixed in the world.
    joints : list of Joint
        A tree over ``parts`` (each non-root part is the child of exactly one joint).
    markers : list of Marker
        Markers, at least one per part.
    boxes : list of Box
        Visual geometry.
    world_T_root : ndarray of shape (4, 4)
        Pose of the root part in the world.
    view : dict
        The default camera: ``target`` (3,) world point, ``azimuth`` (rad, positive =
        camera to the left of -y), ``elevation`` (rad), ``distance`` (m).
    loops : list of Joint
        Loop-closing joints between parts the tree already places (empty for a tree).
    mechanism : LoopMechanism or None
        For a closed chain: the mechanism's latent values and the closure's solution.
    """

    name: str
    parts: list[str]
    joints: list[Joint]
    markers: list[Marker]
    boxes: list[Box]
    world_T_root: np.ndarray
    view: dict = field(default_factory=dict)
    loops: list[Joint] = field(default_factory=list)
    mechanism: LoopMechanism | None = None

    def __post_init__(self) -> None:
        self.world_T_root = np.asarray(self.world_T_root, dtype=np.float64).reshape(4, 4)
        children = [j.child for j in self.joints]
        if sorted(children) != sorted(self.parts[1:]) or len(set(children)) != len(children):
            raise VisionArticError(f"object {self.name}: joints must form a tree over the "
                                   f"parts rooted at {self.parts[0]}")
        ids = [m.id for m in self.markers]
        if len(set(ids)) != len(ids):
            raise VisionArticError(f"object {self.name}: duplicate marker ids {ids}")
        if self.loops and self.mechanism is None:
            raise VisionArticError(f"object {self.name}: loop joints need a mechanism")
        bad = [f"{j.parent}-{j.child}" for j in self.loops
               if j.parent not in self.parts or j.child not in self.parts]
        if bad:
            raise VisionArticError(f"object {self.name}: loop joints {bad} join unknown parts")

    @property
    def dof(self) -> int:
        """Degrees of freedom of the object (the mechanism's for a closed chain)."""
        if self.mechanism is not None:
            return self.mechanism.dof
        return sum(j.dof for j in self.joints)

    def loop_closure_error(self, q: list[np.ndarray], q_loops: list[np.ndarray]
                           ) -> np.ndarray:
        """Largest position error (n,) [m] between each loop joint's child pose through
        the loop joint and through the tree, per configuration."""
        w = self.world_T_parts(q)
        err = np.zeros(max((len(x) for x in q), default=1))
        for j, ql in zip(self.loops, q_loops, strict=True):
            via = w[j.parent] @ j.parent_T_child(ql)
            err = np.maximum(err, np.linalg.norm(via[:, :3, 3] - w[j.child][:, :3, 3], axis=1))
        return err

    def marker(self, marker_id: int) -> Marker:
        """The marker with this id."""
        for m in self.markers:
            if m.id == marker_id:
                return m
        raise KeyError(marker_id)

    def markers_of(self, part: str) -> list[int]:
        """Ascending marker ids on ``part``."""
        return sorted(m.id for m in self.markers if m.part == part)

    def frame_marker(self, part: str) -> int:
        """Lowest marker id on ``part``: the part's frame in the contract."""
        return self.markers_of(part)[0]

    def world_T_parts(self, q: list[np.ndarray]) -> dict[str, np.ndarray]:
        """Poses of all parts in the world.

        Parameters
        ----------
        q : list of ndarray of shape (n, dof_i)
            Latent values of ``joints[i]`` in n configurations.

        Returns
        -------
        dict of str to ndarray of shape (n, 4, 4)
            ``world_T_part`` for every part.
        """
        if len(q) != len(self.joints):
            raise VisionArticError(f"object {self.name}: {len(q)} latent arrays given for "
                                   f"{len(self.joints)} joints")
        n = max((len(qi) for qi in q), default=1)
        out = {self.parts[0]: np.broadcast_to(self.world_T_root, (n, 4, 4)).copy()}
        pending = list(range(len(self.joints)))
        while pending:
            progressed = False
            for i in list(pending):
                j = self.joints[i]
                if j.parent in out:
                    qi = np.asarray(q[i], dtype=np.float64).reshape(n, j.dof)
                    out[j.child] = out[j.parent] @ j.parent_T_child(qi)
                    pending.remove(i)
                    progressed = True
            if not progressed:
                raise VisionArticError(f"object {self.name}: joints do not connect every "
                                       "part to the root")
        return out

    def world_T_markers(self, world_T_part: dict[str, np.ndarray]) -> dict[int, np.ndarray]:
        """``world_T_marker`` (n, 4, 4) per marker id from ``world_T_part`` (n, 4, 4) per
        part name; translations in metres."""
        return {m.id: world_T_part[m.part] @ m.part_T_marker for m in self.markers}

    def cam_T_world(self) -> np.ndarray:
        """The default camera ``cam_T_world`` (4, 4), from :attr:`view`; without a view,
        1.6 m from the markers' centroid at mid-limits, 20 deg left and 20 deg above."""
        v = dict(self.view)
        if "target" not in v:
            w_T_m = self.world_T_markers(self.world_T_parts(self.q_mid()))
            v["target"] = np.mean([T[0, :3, 3] for T in w_T_m.values()], axis=0)
        v.setdefault("azimuth", np.deg2rad(20.0))
        v.setdefault("elevation", np.deg2rad(20.0))
        v.setdefault("distance", 1.6)
        az, el, d = v["azimuth"], v["elevation"], v["distance"]
        target = np.asarray(v["target"], dtype=np.float64)
        direction = np.array([-np.sin(az) * np.cos(el), -np.cos(az) * np.cos(el), np.sin(el)])
        return look_at(target + d * direction, target)

    def q_mid(self) -> list[np.ndarray]:
        """Latent values at the middle of every joint's limits, each (1, dof) (of the
        mechanism's limits, loop closed, for a closed chain)."""
        if self.mechanism is not None:
            u = self.mechanism.limits.mean(axis=1)[None]
            return self.mechanism.joint_latents(u)[:len(self.joints)]
        return [j.limits.mean(axis=1)[None] for j in self.joints]
