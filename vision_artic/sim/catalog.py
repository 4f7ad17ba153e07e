"""The built-in objects by name: :func:`make_object` and :data:`OBJECT_NAMES`."""

from __future__ import annotations

from vision_artic.errors import VisionArticError
from vision_artic.sim.linkages import crank_rocker, lamp_arm, lazy_tongs
from vision_artic.sim.objects import ArticulatedObject
from vision_artic.sim.paper_objects import (
    cabinet,
    garage_door,
    microwave,
    table_on_floor,
    yard_stick,
)
from vision_artic.sim.screws import jar_lid, lamp_head, valve

#: The closed chains among :data:`OBJECT_NAMES`.
LOOP_OBJECT_NAMES = ("lamp_arm", "four_bar", "scissor")
#: Objects of the screw (helical) and ball (spherical) families.
SCREW_BALL_OBJECT_NAMES = ("jar_lid", "valve", "lamp_head")
OBJECT_NAMES = ("microwave", "cabinet", "garage_door", "yard_stick", "table_on_floor",
                *LOOP_OBJECT_NAMES, *SCREW_BALL_OBJECT_NAMES)

_BUILDERS = {"microwave": microwave, "cabinet": cabinet, "garage_door": garage_door,
             "yard_stick": yard_stick, "table_on_floor": table_on_floor,
             "lamp_arm": lamp_arm, "four_bar": crank_rocker, "scissor": lazy_tongs,
             "jar_lid": jar_lid, "valve": valve, "lamp_head": lamp_head}


def make_object(name: str) -> ArticulatedObject:
    """A fresh instance of one of the built-in objects (see :data:`OBJECT_NAMES`)."""
    if name not in _BUILDERS:
        raise VisionArticError(f"unknown object {name!r}; expected one of "
                               f"{', '.join(OBJECT_NAMES)}")
    return _BUILDERS[name]()
