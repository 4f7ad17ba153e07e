"""Closed chains of one degree of freedom, planar in the world's x-z plane and facing the
camera: a parallel four-bar lamp arm, a crank-rocker four-bar and scissor (lazy-tongs)
linkages of any number of cells."""

from __future__ import annotations

import numpy as np

from vision_artic.errors import VisionArticError
from vision_artic.sim.build import BAR_COLORS, PLANE_AXIS, PLATE, R_FRONT, WHITE, WOOD, bar, box
from vision_artic.sim.joints import four_bar_angles, rotational_motion
from vision_artic.sim.objects import ArticulatedObject, Box, Joint, LoopMechanism, Marker, pose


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
        th3, th4 = four_bar_angles(th2, np.array([dx, dz]), crank, coupler, rocker,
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
    boxes.append(box("ground", ((lo_x + hi_x) / 2, 0.03, (lo_z + hi_z) / 2),
                      (hi_x - lo_x, 0.01, hi_z - lo_z), WOOD))
    boxes.append(box("ground", (lo_x + 0.08, 0.0235, (lo_z + hi_z) / 2),
                      (PLATE, 0.003, PLATE), WHITE))
    markers.append(Marker(0, "ground", pose((lo_x + 0.08, 0.0215, (lo_z + hi_z) / 2),
                                            R_FRONT), 0.05))
    for k, (part, length) in enumerate((("crank", crank), ("coupler", coupler),
                                        ("rocker", rocker))):
        b, m = bar(part, length, 0.0, k + 1, marker_at[k] * length, BAR_COLORS[k])
        # the bar's boxes and marker in the part frame: the part frame sits at its layer
        boxes += b
        markers.append(m)
    return ArticulatedObject(name, parts, joints, markers, boxes, world_T_root=np.eye(4),
                             view=view, loops=[loop],
                             mechanism=LoopMechanism(1, [list(crank_limits)], solve))


def lamp_arm() -> ArticulatedObject:
    """A parallel-arm lamp: two 0.4 m arms on pivots 0.16 m apart vertically; the
    lamp head's bracket (the coupler) stays vertical."""
    return _four_bar("lamp_arm", (0.0, 0.16), crank=0.4, coupler=0.16, rocker=0.4,
                     crank_limits=(np.deg2rad(-35.0), np.deg2rad(35.0)), branch=-1.0,
                     view={"target": np.array([0.12, 0.0, 0.06]),
                           "azimuth": np.deg2rad(15.0), "elevation": np.deg2rad(15.0),
                           "distance": 1.5},
                     marker_at=(0.45, 0.5, 0.7))


def crank_rocker() -> ArticulatedObject:
    """A Grashof crank-rocker four-bar."""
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
        b, m = bar(p, 2 * s, y, i, at + s, BAR_COLORS[i % 2])
        shift = pose((-s, 0.0, 0.0))  # bar() starts at the origin: centre the bar
        boxes += [Box(bx.part, shift @ bx.part_T_box, bx.size_m, bx.color_bgr) for bx in b]
        markers.append(Marker(m.id, m.part, shift @ m.part_T_marker, m.size_m))
    n_joints = len(joints) + len(loops)

    def solve(u: np.ndarray) -> list[np.ndarray]:
        psi = np.asarray(u, dtype=np.float64).reshape(-1, 1)
        return [psi.copy() for _ in range(n_joints)]

    psi_mid = float(np.mean(angle_limits))
    # tilt the fixed bar so the tongs extend along the world's x axis at mid-opening
    world_R_root = rotational_motion(np.array([[psi_mid / 2]]), PLANE_AXIS,
                                        np.zeros(3))[0, :3, :3]
    extent = 2 * s * n_cells * np.cos(psi_mid / 2)
    name = "scissor" if n_cells == 2 else f"lazy_tongs_{n_cells}"
    return ArticulatedObject(
        name, parts, joints, markers, boxes,
        world_T_root=pose((-extent / 2 + s * np.cos(psi_mid / 2), 0.0, 0.0), world_R_root),
        view={"target": np.array([0.0, 0.0, 0.0]), "azimuth": np.deg2rad(15.0),
              "elevation": np.deg2rad(15.0), "distance": max(1.4, 1.6 * extent)},
        loops=loops, mechanism=LoopMechanism(1, lim, solve))
