"""Building blocks of the built-in objects: marker orientations, colours, boxes, bars.

Frames and units as in :mod:`~vision_artic.sim.objects` (world z up, objects facing -y,
metres).
"""

from __future__ import annotations

import numpy as np

from vision_artic.sim.objects import Box, Marker, pose

#: Marker facing -y (towards the default camera): x = world x, y = world z, z = -world y.
R_FRONT = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
#: Marker lying face up: x = world x, y = world y, z = world z.
R_UP = np.eye(3)
#: Axis of a planar mechanism's joints: rotating about it by an angle turns world x
#: towards world z by that angle (the mechanism's plane is x-z, facing the camera).
PLANE_AXIS = np.array([0.0, -1.0, 0.0])

#: Box colours, BGR 0-255.
GREY = (190, 190, 190)
WOOD = (90, 140, 190)
DARK = (70, 70, 70)
WHITE = (235, 235, 235)
#: Bar cross-section: depth along y and height in the plane, metres.
BAR = (0.008, 0.03)
#: Side of the white plate carrying a bar's marker, metres.
PLATE = 0.065
BAR_COLORS = [(60, 200, 240), (200, 140, 60), (80, 180, 90), (40, 120, 230)]


def box(part: str, center, size, color, R=None) -> Box:
    """A box of full extents ``size`` (3,) [m] centred at ``center`` in the part frame."""
    return Box(part, pose(center, R), np.asarray(size, dtype=np.float64), color)


def bar(part: str, length: float, y: float, marker_id: int, at: float, color,
         marker_size: float = 0.05) -> tuple[list[Box], Marker]:
    """A bar from its part frame's origin along +x (centre plane at depth ``y``), with a
    marker plate at ``at`` metres along it, facing -y."""
    front = y - BAR[0] / 2
    boxes = [box(part, (length / 2, y, 0.0), (length + 0.03, BAR[0], BAR[1]), color),
             box(part, (at, front - 0.0015, 0.0), (PLATE, 0.003, PLATE), WHITE)]
    return boxes, Marker(marker_id, part, pose((at, front - 0.0035, 0.0), R_FRONT),
                         marker_size)

