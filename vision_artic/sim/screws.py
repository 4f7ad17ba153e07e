"""Objects of the screw (helical) and ball (spherical) families: a jar lid and a valve
wheel, helical; a lamp head on a ball joint, spherical."""

from __future__ import annotations

import numpy as np

from vision_artic.sim.build import DARK, GREY, R_FRONT, R_UP, WHITE, WOOD, box
from vision_artic.sim.objects import ArticulatedObject, Joint, Marker, pose

#: Pitch of the jar lid's thread, metres per turn (a few millimetres).
JAR_LID_PITCH_PER_TURN = 0.005
#: Pitch of the valve's spindle, metres per turn (a coarse, fast-acting thread).
VALVE_PITCH_PER_TURN = 0.02


def jar_lid() -> ArticulatedObject:
    """A square jar whose lid screws about the vertical axis (helical)."""
    # jar frame: bottom centre of a 0.12 m square jar, 0.15 m tall; the lid screws about
    # the vertical axis through the centre, rising as it turns positively about +z
    h = 0.15
    boxes = [box("jar", (0.0, 0.0, h / 2), (0.12, 0.12, h), WHITE),
             box("lid", (0.0, 0.0, 0.0), (0.13, 0.13, 0.03), (60, 60, 200))]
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


def valve() -> ArticulatedObject:
    """A valve whose hand wheel turns about a horizontal axis towards the camera and
    comes out along it (helical)."""
    # body frame: bottom centre of the valve body's front face (y = 0, facing -y); the
    # hand wheel turns about a horizontal axis towards the camera and comes out along it
    boxes = [box("body", (0.0, 0.05, 0.15), (0.3, 0.1, 0.3), GREY),
             box("wheel", (0.0, 0.01, 0.0), (0.12, 0.02, 0.12), (40, 40, 170)),
             box("wheel", (0.0, 0.05, 0.0), (0.02, 0.06, 0.02), DARK)]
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


def lamp_head() -> ArticulatedObject:
    """A lamp head (a shade) turning about a ball joint at the end of its arm
    (spherical)."""
    # arm frame: the ball's centre 0.36 m above the stand's foot; the arm reaches left
    # of it, the head (a shade) hangs in front of and below the ball and turns about it
    ball = np.array([0.0, 0.0, 0.36])
    boxes = [box("arm", (-0.2, 0.0, 0.36), (0.34, 0.04, 0.08), WOOD),
             box("arm", (-0.37, 0.0, 0.18), (0.04, 0.04, 0.36), WOOD),
             box("arm", (-0.02, 0.0, 0.36), (0.04, 0.04, 0.04), DARK),
             box("head", (0.0, 0.0, -0.09), (0.12, 0.1, 0.1), WHITE)]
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
