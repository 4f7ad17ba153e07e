"""The five objects of Sturm et al. 2009 (section IV): a microwave, a cabinet with two
drawers, a garage door, a yard stick and a table pushed over the floor."""

from __future__ import annotations

import numpy as np

from vision_artic.sim.build import DARK, GREY, R_FRONT, R_UP, WHITE, WOOD, box
from vision_artic.sim.objects import ArticulatedObject, Joint, Marker, pose


def microwave() -> ArticulatedObject:
    """A microwave: a door on a vertical hinge at its front-left edge (rotational)."""
    # body frame: front-left-bottom corner, front face at y = 0
    boxes = [box("body", (0.25, 0.175, 0.15), (0.5, 0.35, 0.3), GREY),
             box("door", (0.185, 0.01, 0.15), (0.36, 0.02, 0.28), DARK)]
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


def cabinet() -> ArticulatedObject:
    """A cabinet with two drawers sliding towards the camera (prismatic each)."""
    # body frame: front-left-bottom corner; W 0.5, D 0.45, H 0.7, open front
    b = "body"
    boxes = [box(b, (0.01, 0.225, 0.35), (0.02, 0.45, 0.7), WOOD),
             box(b, (0.49, 0.225, 0.35), (0.02, 0.45, 0.7), WOOD),
             box(b, (0.25, 0.225, 0.65), (0.46, 0.45, 0.1), WOOD),
             box(b, (0.25, 0.225, 0.05), (0.46, 0.45, 0.1), WOOD),
             box(b, (0.25, 0.225, 0.35), (0.46, 0.45, 0.01), WOOD),
             box(b, (0.25, 0.44, 0.35), (0.46, 0.02, 0.5), WOOD)]
    markers = [Marker(0, b, pose((0.08, -0.0005, 0.65), R_FRONT), 0.05),
               Marker(1, b, pose((0.42, -0.0005, 0.65), R_FRONT), 0.05)]
    joints = []
    for name, z_front, mid_id in (("upper_drawer", 0.4775, 2), ("lower_drawer", 0.2225, 3)):
        boxes += [box(name, (0.0, 0.01, 0.0), (0.45, 0.02, 0.235), WHITE),
                  box(name, (0.0, 0.22, -0.03), (0.42, 0.4, 0.17), GREY)]
        markers.append(Marker(mid_id, name, pose((0.0, -0.0005, 0.0), R_FRONT), 0.06))
        joints.append(Joint(b, name, "prismatic", 1, [[0.0, 0.35]],
                            origin=pose((0.25, -0.02, z_front)),
                            axis=np.array([0.0, -1.0, 0.0])))
    return ArticulatedObject(
        "cabinet", [b, "upper_drawer", "lower_drawer"], joints, markers, boxes,
        world_T_root=pose((-0.25, 0.0, 0.0)),
        view={"target": np.array([0.0, -0.15, 0.38]), "azimuth": np.deg2rad(25.0),
              "elevation": np.deg2rad(20.0), "distance": 1.6})


def garage_door() -> ArticulatedObject:
    """A garage door: a panel running up straight rails into a curve (garage)."""
    # frame: origin at the bottom centre of the door opening; wall front at y = -0.06
    L, W = 1.0, 0.8
    f = "frame"
    boxes = [box(f, (-0.51, -0.03, 0.6), (0.18, 0.06, 1.2), WHITE),
             box(f, (0.51, -0.03, 0.6), (0.18, 0.06, 1.2), WHITE),
             box(f, (-0.41, 0.03, 0.55), (0.02, 0.02, 1.1), DARK),
             box(f, (0.41, 0.03, 0.55), (0.02, 0.02, 1.1), DARK),
             box("panel", (0.0, 0.01, L / 2), (W, 0.02, L), WOOD)]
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


def yard_stick() -> ArticulatedObject:
    """A folding yard stick: four segments on three parallel hinges (rotational)."""
    # segment frames: origin at the segment's start, the segment along +x, face at y = 0
    seg_len = 0.25
    parts = [f"segment{i}" for i in range(4)]
    boxes, markers, joints = [], [], []
    colors = [(60, 200, 240), (40, 180, 230)]
    for i, p in enumerate(parts):
        boxes.append(box(p, (seg_len / 2, 0.003, 0.0), (seg_len, 0.006, 0.03), colors[i % 2]))
        boxes.append(box(p, (seg_len / 2, -0.0015, 0.0), (0.07, 0.003, 0.07), WHITE))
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


def table_on_floor() -> ArticulatedObject:
    """A table pushed over the floor (planar, two degrees of freedom)."""
    boxes = [box("floor", (0.0, 0.0, -0.005), (1.8, 1.6, 0.01), (120, 120, 110))]
    boxes.append(box("table", (0.0, 0.0, 0.415), (0.5, 0.4, 0.03), WOOD))
    for sx in (-1, 1):
        for sy in (-1, 1):
            boxes.append(box("table", (0.22 * sx, 0.17 * sy, 0.2), (0.03, 0.03, 0.4), WOOD))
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
