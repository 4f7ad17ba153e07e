"""Articulated objects for the simulator: rigid parts, joints, markers and box geometry.

World frame: z up, x to the right and y away from the default camera (which looks
roughly along +y); objects face -y. Every part frame has the world's orientation when
all joints are at q = 0. Marker frames are OpenCV's (origin at the square's centre,
x right, y up as printed, z out of the face). Metres and radians throughout.

The five objects of Sturm et al. 2009 (section IV), three closed chains (a parallel
four-bar lamp arm, a crank-rocker four-bar and a scissor linkage, each of one degree of
freedom) and three objects of the screw and ball families (a jar lid and a valve wheel,
helical; a lamp head on a ball joint, spherical) are built by :func:`make_object`;
:func:`lazy_tongs` builds scissor linkages of any number of cells. A closed chain is a
tree of joints plus loop-closing joints and a :class:`LoopMechanism` giving every joint's
latent value from the mechanism's own.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from vision_artic.errors import VisionArticError
from vision_artic.geometry import invert, make_transforms
from vision_artic.learning.models import LINK_MODELS, LinkModel
from vision_artic.sim import joints as jf

#: The closed chains among :data:`OBJECT_NAMES`.
LOOP_OBJECT_NAMES = ("lamp_arm", "four_bar", "scissor")
#: Objects of the screw (helical) and ball (spherical) families.
SCREW_BALL_OBJECT_NAMES = ("jar_lid", "valve", "lamp_head")
OBJECT_NAMES = ("microwave", "cabinet", "garage_door", "yard_stick", "table_on_floor",
                *LOOP_OBJECT_NAMES, *SCREW_BALL_OBJECT_NAMES)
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

#: Marker facing -y (towards the default camera): x = world x, y = world z, z = -world y.
R_FRONT = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
#: Marker lying face up: x = world x, y = world y, z = world z.
R_UP = np.eye(3)
#: Axis of a planar mechanism's joints: rotating about it by an angle turns world x
#: towards world z by that angle (the mechanism's plane is x-z, facing the camera).
PLANE_AXIS = np.array([0.0, -1.0, 0.0])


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
            return jf.planar_motion(q, self.params["axes"])
        return jf.garage_motion(q, self.params["panel_length"], self.params["straight"],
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


# ---------------------------------------------------------------------------------------
# The five objects

_GREY = (190, 190, 190)
_WOOD = (90, 140, 190)
_DARK = (70, 70, 70)
_WHITE = (235, 235, 235)


def _box(part: str, center, size, color, R=None) -> Box:
    return Box(part, pose(center, R), np.asarray(size, dtype=np.float64), color)


def _microwave() -> ArticulatedObject:
    # body frame: front-left-bottom corner, front face at y = 0
    boxes = [_box("body", (0.25, 0.175, 0.15), (0.5, 0.35, 0.3), _GREY),
             _box("door", (0.185, 0.01, 0.15), (0.36, 0.02, 0.28), _DARK)]
    markers = [Marker(0, "body", pose((0.46, -0.0005, 0.25), R_FRONT), 0.05),
               Marker(1, "door", pose((0.2, -0.0005, 0.15), R_FRONT), 0.06)]
    hinge = np.array([0.0, -0.02, 0.0])  # front-left edge of the door
    door = Joint("body", "door", "rotational", 1, [[0.0, np.deg2rad(100.0)]],
                 origin=pose(hinge), axis=np.array([0.0, 0.0, -1.0]), center=hinge)
    return ArticulatedObject(
        "microwave", ["body", "door"], [door], markers, boxes,
        world_T_root=pose((-0.25, 0.0, 0.0)),
        view={"target": np.array([-0.05, -0.07, 0.17]), "azimuth": np.deg2rad(35.0),
              "elevation": np.deg2rad(40.0), "distance": 1.35})


def _cabinet() -> ArticulatedObject:
    # body frame: front-left-bottom corner; W 0.5, D 0.45, H 0.7, open front
    b = "body"
    boxes = [_box(b, (0.01, 0.225, 0.35), (0.02, 0.45, 0.7), _WOOD),
             _box(b, (0.49, 0.225, 0.35), (0.02, 0.45, 0.7), _WOOD),
             _box(b, (0.25, 0.225, 0.65), (0.46, 0.45, 0.1), _WOOD),
             _box(b, (0.25, 0.225, 0.05), (0.46, 0.45, 0.1), _WOOD),
             _box(b, (0.25, 0.225, 0.35), (0.46, 0.45, 0.01), _WOOD),
             _box(b, (0.25, 0.44, 0.35), (0.46, 0.02, 0.5), _WOOD)]
    markers = [Marker(0, b, pose((0.08, -0.0005, 0.65), R_FRONT), 0.05),
               Marker(1, b, pose((0.42, -0.0005, 0.65), R_FRONT), 0.05)]
    joints = []
    for name, z_front, mid_id in (("upper_drawer", 0.4775, 2), ("lower_drawer", 0.2225, 3)):
        boxes += [_box(name, (0.0, 0.01, 0.0), (0.45, 0.02, 0.235), _WHITE),
                  _box(name, (0.0, 0.22, -0.03), (0.42, 0.4, 0.17), _GREY)]
        markers.append(Marker(mid_id, name, pose((0.0, -0.0005, 0.0), R_FRONT), 0.06))
        joints.append(Joint(b, name, "prismatic", 1, [[0.0, 0.35]],
                            origin=pose((0.25, -0.02, z_front)),
                            axis=np.array([0.0, -1.0, 0.0])))
    return ArticulatedObject(
        "cabinet", [b, "upper_drawer", "lower_drawer"], joints, markers, boxes,
        world_T_root=pose((-0.25, 0.0, 0.0)),
        view={"target": np.array([0.0, -0.15, 0.38]), "azimuth": np.deg2rad(25.0),
              "elevation": np.deg2rad(20.0), "distance": 1.6})


def _garage_door() -> ArticulatedObject:
    # frame: origin at the bottom centre of the door opening; wall front at y = -0.06
    L, W = 1.0, 0.8
    f = "frame"
    boxes = [_box(f, (-0.51, -0.03, 0.6), (0.18, 0.06, 1.2), _WHITE),
             _box(f, (0.51, -0.03, 0.6), (0.18, 0.06, 1.2), _WHITE),
             _box(f, (-0.41, 0.03, 0.55), (0.02, 0.02, 1.1), _DARK),
             _box(f, (0.41, 0.03, 0.55), (0.02, 0.02, 1.1), _DARK),
             _box("panel", (0.0, 0.01, L / 2), (W, 0.02, L), _WOOD)]
    markers = [Marker(0, f, pose((-0.51, -0.0605, 0.6), R_FRONT), 0.08),
               Marker(1, "panel", pose((0.0, -0.0005, L / 2), R_FRONT), 0.08)]
    straight, radius = 0.1, 0.25
    # stop when the top edge is 0.85 L inside (tilt ~58 deg), bottom still on its rail
    s_max = straight + 0.5 * np.pi * radius + (0.85 * L - radius)
    panel = Joint(f, "panel", "garage", 1, [[0.0, s_max]], origin=np.eye(4),
                  params={"panel_length": L, "straight": straight, "radius": radius})
    return ArticulatedObject(
        "garage_door", [f, "panel"], [panel], markers, boxes, world_T_root=np.eye(4),
        view={"target": np.array([-0.2, 0.1, 0.75]), "azimuth": np.deg2rad(20.0),
              "elevation": np.deg2rad(15.0), "distance": 2.1})


def _yard_stick() -> ArticulatedObject:
    # segment frames: origin at the segment's start, the segment along +x, face at y = 0
    seg_len = 0.25
    parts = [f"segment{i}" for i in range(4)]
    boxes, markers, joints = [], [], []
    colors = [(60, 200, 240), (40, 180, 230)]
    for i, p in enumerate(parts):
        boxes.append(_box(p, (seg_len / 2, 0.003, 0.0), (seg_len, 0.006, 0.03), colors[i % 2]))
        boxes.append(_box(p, (seg_len / 2, -0.0015, 0.0), (0.07, 0.003, 0.07), _WHITE))
        markers.append(Marker(i, p, pose((seg_len / 2, -0.0035, 0.0), R_FRONT), 0.05))
    lo, hi = np.deg2rad(10.0), np.deg2rad(80.0)
    for i in range(3):
        lim = [[lo, hi]] if i % 2 == 0 else [[-hi, -lo]]
        c = np.array([seg_len, 0.0, 0.0])
        joints.append(Joint(parts[i], parts[i + 1], "rotational", 1, lim, origin=pose(c),
                            axis=np.array([0.0, 1.0, 0.0]), center=c))
    return ArticulatedObject(
        "yard_stick", parts, joints, markers, boxes,
        world_T_root=pose((-0.45, 0.0, 0.0)),
        view={"target": np.array([0.03, 0.0, -0.14]), "azimuth": np.deg2rad(15.0),
              "elevation": np.deg2rad(15.0), "distance": 1.9})


def _table_on_floor() -> ArticulatedObject:
    boxes = [_box("floor", (0.0, 0.0, -0.005), (1.8, 1.6, 0.01), (120, 120, 110))]
    boxes.append(_box("table", (0.0, 0.0, 0.415), (0.5, 0.4, 0.03), _WOOD))
    for sx in (-1, 1):
        for sy in (-1, 1):
            boxes.append(_box("table", (0.22 * sx, 0.17 * sy, 0.2), (0.03, 0.03, 0.4), _WOOD))
    markers = [Marker(0, "floor", pose((0.0, -0.62, 0.0005), R_UP), 0.08),
               Marker(1, "table", pose((0.0, 0.0, 0.4305), R_UP), 0.08)]
    table = Joint("floor", "table", "planar", 2, [[-0.4, 0.4], [-0.3, 0.3]],
                  origin=np.eye(4), axis=np.array([0.0, 0.0, 1.0]),
                  params={"axes": np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])})
    return ArticulatedObject(
        "table_on_floor", ["floor", "table"], [table], markers, boxes,
        world_T_root=np.eye(4),
        view={"target": np.array([0.0, -0.16, 0.2]), "azimuth": np.deg2rad(10.0),
              "elevation": np.deg2rad(60.0), "distance": 2.3})


# ---------------------------------------------------------------------------------------
# Closed chains (planar, in the world's x-z plane, facing the camera)

#: Bar cross-section: depth along y and height in the plane, metres.
_BAR = (0.008, 0.03)
#: Side of the white plate carrying a bar's marker, metres.
_PLATE = 0.065
_BAR_COLORS = [(60, 200, 240), (200, 140, 60), (80, 180, 90), (40, 120, 230)]


def _bar(part: str, length: float, y: float, marker_id: int, at: float, color,
         marker_size: float = 0.05) -> tuple[list[Box], Marker]:
    """A bar from its part frame's origin along +x (centre plane at depth ``y``), with a
    marker plate at ``at`` metres along it, facing -y."""
    front = y - _BAR[0] / 2
    boxes = [_box(part, (length / 2, y, 0.0), (length + 0.03, _BAR[0], _BAR[1]), color),
             _box(part, (at, front - 0.0015, 0.0), (_PLATE, 0.003, _PLATE), _WHITE)]
    return boxes, Marker(marker_id, part, pose((at, front - 0.0035, 0.0), R_FRONT),
                         marker_size)


def _limits_over(values: np.ndarray) -> list[list[float]]:
    return [[float(np.min(values)), float(np.max(values))]]


def _four_bar(name: str, ground: tuple[float, float], crank: float, coupler: float,
              rocker: float, crank_limits: tuple[float, float], branch: float,
              view: dict, marker_at: tuple[float, float, float]) -> ArticulatedObject:
    """A planar four-bar: ground pivots A (origin) and D (``ground``, (x, z) metres),
    crank A -> B, coupler B -> C, rocker D -> C; the crank angle (radians from world x
    towards z) drives it. Tree: ground -> crank -> coupler, ground -> rocker; the joint
    at C (coupler -> rocker) closes the loop. Layers: ground plate behind, rocker,
    coupler, crank in front."""
    dx, dz = ground
    y = {"rocker": 0.012, "coupler": 0.0, "crank": -0.012}
    parts = ["ground", "crank", "coupler", "rocker"]

    def solve(u: np.ndarray) -> list[np.ndarray]:
        th2 = np.asarray(u, dtype=np.float64).reshape(-1)
        th3, th4 = jf.four_bar_angles(th2, np.array([dx, dz]), crank, coupler, rocker,
                                      branch)
        return [th2[:, None], (th3 - th2)[:, None], th4[:, None], (th4 - th3)[:, None]]

    grid = solve(np.linspace(*crank_limits, 721))
    a = PLANE_AXIS
    joints = [
        Joint("ground", "crank", "rotational", 1, [list(crank_limits)],
              origin=pose((0.0, y["crank"], 0.0)), axis=a, center=np.zeros(3)),
        Joint("crank", "coupler", "rotational", 1, _limits_over(grid[1]),
              origin=pose((crank, y["coupler"] - y["crank"], 0.0)), axis=a,
              center=np.array([crank, 0.0, 0.0])),
        Joint("ground", "rocker", "rotational", 1, _limits_over(grid[2]),
              origin=pose((dx, y["rocker"], dz)), axis=a, center=np.array([dx, 0.0, dz])),
    ]
    loop = Joint("coupler", "rocker", "rotational", 1, _limits_over(grid[3]),
                 origin=pose((coupler - rocker, y["rocker"] - y["coupler"], 0.0)), axis=a,
                 center=np.array([coupler, 0.0, 0.0]))
    boxes, markers = [], []
    lo_x, hi_x = min(0.0, dx) - 0.25, max(0.0, dx) + 0.08
    lo_z, hi_z = min(0.0, dz) - 0.08, max(0.0, dz) + 0.08
    boxes.append(_box("ground", ((lo_x + hi_x) / 2, 0.03, (lo_z + hi_z) / 2),
                      (hi_x - lo_x, 0.01, hi_z - lo_z), _WOOD))
    boxes.append(_box("ground", (lo_x + 0.08, 0.0235, (lo_z + hi_z) / 2),
                      (_PLATE, 0.003, _PLATE), _WHITE))
    markers.append(Marker(0, "ground", pose((lo_x + 0.08, 0.0215, (lo_z + hi_z) / 2),
                                            R_FRONT), 0.05))
    for k, (part, length) in enumerate((("crank", crank), ("coupler", coupler),
                                        ("rocker", rocker))):
        b, m = _bar(part, length, 0.0, k + 1, marker_at[k] * length, _BAR_COLORS[k])
        # the bar's boxes and marker in the part frame: the part frame sits at its layer
        boxes += b
        markers.append(m)
    return ArticulatedObject(name, parts, joints, markers, boxes, world_T_root=np.eye(4),
                             view=view, loops=[loop],
                             mechanism=LoopMechanism(1, [list(crank_limits)], solve))


def _lamp_arm() -> ArticulatedObject:
    # a parallel-arm lamp: two 0.4 m arms on pivots 0.16 m apart vertically, the lamp
    # head's bracket (the coupler) stays vertical
    return _four_bar("lamp_arm", (0.0, 0.16), crank=0.4, coupler=0.16, rocker=0.4,
                     crank_limits=(np.deg2rad(-35.0), np.deg2rad(35.0)), branch=-1.0,
                     view={"target": np.array([0.12, 0.0, 0.06]),
                           "azimuth": np.deg2rad(15.0), "elevation": np.deg2rad(15.0),
                           "distance": 1.5},
                     marker_at=(0.45, 0.5, 0.7))


def _crank_rocker() -> ArticulatedObject:
    # Grashof crank-rocker: s + l = 0.10 + 0.32 <= p + q = 0.30 + 0.22
    return _four_bar("four_bar", (0.30, 0.0), crank=0.10, coupler=0.32, rocker=0.22,
                     crank_limits=(np.deg2rad(20.0), np.deg2rad(160.0)), branch=1.0,
                     view={"target": np.array([0.08, 0.0, 0.12]),
                           "azimuth": np.deg2rad(15.0), "elevation": np.deg2rad(15.0),
                           "distance": 1.3},
                     marker_at=(0.62, 0.5, 0.5))


def lazy_tongs(n_cells: int = 2, half_length: float = 0.2,
               angle_limits: tuple[float, float] = (np.deg2rad(60.0), np.deg2rad(110.0))
               ) -> ArticulatedObject:
    """A scissor (lazy-tongs) linkage of ``n_cells`` cells, 2 * ``n_cells`` bars.

    Bars ``a<k>`` and ``b<k>`` of length 2 * ``half_length`` cross at their middles; the
    right end of ``a<k>`` is pinned to the left end of ``b<k+1>``, the right end of
    ``b<k>`` to the left end of ``a<k+1>``. ``a0`` is held fixed (the root); the opening
    angle psi between crossing bars (``angle_limits``, radians) is the one degree of
    freedom and every joint's latent value. Tree: the chain a0 - b0 - a1 - b1 ...; the
    joints ``a<k> -> b<k+1>`` close ``n_cells - 1`` loops. The b bars lie 15 mm in front
    of the a bars.
    """
    if int(n_cells) != n_cells or n_cells < 1:
        raise VisionArticError(f"lazy_tongs: n_cells must be a positive integer, got {n_cells}")
    n_cells, s, dy = int(n_cells), float(half_length), 0.015
    parts = [f"{ab}{k}" for k in range(n_cells) for ab in "ab"]
    up = -PLANE_AXIS  # rotating about +y turns x away from z: b bars at -psi
    lim = [list(angle_limits)]
    joints, loops = [], []
    for k in range(n_cells):
        joints.append(Joint(f"a{k}", f"b{k}", "rotational", 1, lim,
                            origin=pose((0.0, -dy, 0.0)), axis=up, center=np.zeros(3)))
        if k + 1 < n_cells:
            joints.append(Joint(f"b{k}", f"a{k + 1}", "rotational", 1, lim,
                                origin=pose((2 * s, dy, 0.0)), axis=PLANE_AXIS,
                                center=np.array([s, 0.0, 0.0])))
            loops.append(Joint(f"a{k}", f"b{k + 1}", "rotational", 1, lim,
                               origin=pose((2 * s, -dy, 0.0)), axis=up,
                               center=np.array([s, 0.0, 0.0])))
    boxes, markers = [], []
    for i, p in enumerate(parts):
        y = 0.0 if p[0] == "a" else -dy
        at = 0.5 * s if p[0] == "a" else -0.5 * s
        b, m = _bar(p, 2 * s, y, i, at + s, _BAR_COLORS[i % 2])
        shift = pose((-s, 0.0, 0.0))  # _bar starts at the origin: centre the bar
        boxes += [Box(bx.part, shift @ bx.part_T_box, bx.size_m, bx.color_bgr) for bx in b]
        markers.append(Marker(m.id, m.part, shift @ m.part_T_marker, m.size_m))
    n_joints = len(joints) + len(loops)

    def solve(u: np.ndarray) -> list[np.ndarray]:
        psi = np.asarray(u, dtype=np.float64).reshape(-1, 1)
        return [psi.copy() for _ in range(n_joints)]

    psi_mid = float(np.mean(angle_limits))
    # tilt the fixed bar so the tongs extend along the world's x axis at mid-opening
    world_R_root = jf.rotational_motion(np.array([[psi_mid / 2]]), PLANE_AXIS,
                                        np.zeros(3))[0, :3, :3]
    extent = 2 * s * n_cells * np.cos(psi_mid / 2)
    name = "scissor" if n_cells == 2 else f"lazy_tongs_{n_cells}"
    return ArticulatedObject(
        name, parts, joints, markers, boxes,
        world_T_root=pose((-extent / 2 + s * np.cos(psi_mid / 2), 0.0, 0.0), world_R_root),
        view={"target": np.array([0.0, 0.0, 0.0]), "azimuth": np.deg2rad(15.0),
              "elevation": np.deg2rad(15.0), "distance": max(1.4, 1.6 * extent)},
        loops=loops, mechanism=LoopMechanism(1, lim, solve))


# ---------------------------------------------------------------------------------------
# Screws and a ball joint

#: Pitch of the jar lid's thread, metres per turn (a few millimetres).
JAR_LID_PITCH_PER_TURN = 0.005
#: Pitch of the valve's spindle, metres per turn (a coarse, fast-acting thread).
VALVE_PITCH_PER_TURN = 0.02


def _jar_lid() -> ArticulatedObject:
    # jar frame: bottom centre of a 0.12 m square jar, 0.15 m tall; the lid screws about
    # the vertical axis through the centre, rising as it turns positively about +z
    h = 0.15
    boxes = [_box("jar", (0.0, 0.0, h / 2), (0.12, 0.12, h), _WHITE),
             _box("lid", (0.0, 0.0, 0.0), (0.13, 0.13, 0.03), (60, 60, 200))]
    markers = [Marker(0, "jar", pose((0.0, -0.0605, 0.075), R_FRONT), 0.05),
               Marker(1, "lid", pose((0.03, 0.0, 0.0155), R_UP), 0.05)]
    lid = Joint("jar", "lid", "helical", 1, [[0.0, np.deg2rad(330.0)]],
                origin=pose((0.0, 0.0, h + 0.015)), axis=np.array([0.0, 0.0, 1.0]),
                center=np.zeros(3),
                params={"pitch": JAR_LID_PITCH_PER_TURN / (2.0 * np.pi)})
    return ArticulatedObject(
        "jar_lid", ["jar", "lid"], [lid], markers, boxes, world_T_root=np.eye(4),
        view={"target": np.array([0.0, 0.0, 0.11]), "azimuth": np.deg2rad(15.0),
              "elevation": np.deg2rad(40.0), "distance": 1.15})


def _valve() -> ArticulatedObject:
    # body frame: bottom centre of the valve body's front face (y = 0, facing -y); the
    # hand wheel turns about a horizontal axis towards the camera and comes out along it
    boxes = [_box("body", (0.0, 0.05, 0.15), (0.3, 0.1, 0.3), _GREY),
             _box("wheel", (0.0, 0.01, 0.0), (0.12, 0.02, 0.12), (40, 40, 170)),
             _box("wheel", (0.0, 0.05, 0.0), (0.02, 0.06, 0.02), _DARK)]
    markers = [Marker(0, "body", pose((-0.1, -0.0005, 0.25), R_FRONT), 0.05),
               Marker(1, "wheel", pose((0.03, -0.0005, 0.0), R_FRONT), 0.05)]
    c = np.array([0.05, 0.0, 0.12])
    wheel = Joint("body", "wheel", "helical", 1, [[0.0, np.deg2rad(300.0)]],
                  origin=pose(c + np.array([0.0, -0.04, 0.0])),
                  axis=np.array([0.0, -1.0, 0.0]), center=c,
                  params={"pitch": VALVE_PITCH_PER_TURN / (2.0 * np.pi)})
    return ArticulatedObject(
        "valve", ["body", "wheel"], [wheel], markers, boxes,
        world_T_root=pose((-0.02, 0.0, 0.0)),
        view={"target": np.array([0.0, -0.03, 0.16]), "azimuth": np.deg2rad(20.0),
              "elevation": np.deg2rad(20.0), "distance": 1.15})


def _lamp_head() -> ArticulatedObject:
    # arm frame: the ball's centre 0.36 m above the stand's foot; the arm reaches left
    # of it, the head (a shade) hangs in front of and below the ball and turns about it
    ball = np.array([0.0, 0.0, 0.36])
    boxes = [_box("arm", (-0.2, 0.0, 0.36), (0.34, 0.04, 0.08), _WOOD),
             _box("arm", (-0.37, 0.0, 0.18), (0.04, 0.04, 0.36), _WOOD),
             _box("arm", (-0.02, 0.0, 0.36), (0.04, 0.04, 0.04), _DARK),
             _box("head", (0.0, 0.0, -0.09), (0.12, 0.1, 0.1), _WHITE)]
    markers = [Marker(0, "arm", pose((-0.2, -0.0205, 0.36), R_FRONT), 0.06),
               Marker(1, "head", pose((0.0, -0.0505, -0.09), R_FRONT), 0.06)]
    lim = np.deg2rad(24.0)
    head = Joint("arm", "head", "spherical", 3, [[-lim, lim]] * 3, origin=pose(ball),
                 center=ball)
    return ArticulatedObject(
        "lamp_head", ["arm", "head"], [head], markers, boxes,
        world_T_root=pose((0.1, 0.0, 0.0)),
        view={"target": np.array([-0.02, 0.0, 0.3]), "azimuth": np.deg2rad(15.0),
              "elevation": np.deg2rad(15.0), "distance": 1.25})


_BUILDERS = {"microwave": _microwave, "cabinet": _cabinet, "garage_door": _garage_door,
             "yard_stick": _yard_stick, "table_on_floor": _table_on_floor,
             "lamp_arm": _lamp_arm, "four_bar": _crank_rocker, "scissor": lazy_tongs,
             "jar_lid": _jar_lid, "valve": _valve, "lamp_head": _lamp_head}


def make_object(name: str) -> ArticulatedObject:
    """A fresh instance of one of the built-in objects (see :data:`OBJECT_NAMES`)."""
    if name not in _BUILDERS:
        raise VisionArticError(f"unknown object {name!r}; expected one of "
                               f"{', '.join(OBJECT_NAMES)}")
    return _BUILDERS[name]()

