"""Checks of values read from JSON (MODEL.json params): finite numbers, vectors, poses."""

from __future__ import annotations

import math
from collections.abc import Mapping

from vision_artic.errors import VisionArticError


def is_number(x: object) -> bool:
    """A finite JSON number (int or float, not bool)."""
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def is_vector(x: object, n: int) -> bool:
    """A JSON list of ``n`` finite numbers."""
    return isinstance(x, list) and len(x) == n and all(is_number(v) for v in x)


def check_unit_axis(params: Mapping, key: str = "axis") -> None:
    """VisionArticError unless ``params[key]`` is a unit 3-vector (to 1e-6)."""
    ax = params.get(key)
    if not is_vector(ax, 3) or abs(math.hypot(*ax) - 1.0) > 1e-6:
        raise VisionArticError(f"params.{key} must be a unit 3-vector")


def check_pose(pose: object, name: str, translation: str = "translation") -> None:
    """VisionArticError unless ``pose`` (a MODEL.json object; ``name`` names it) holds a
    3-vector ``translation`` [m] and a non-zero 4-vector ``quat_xyzw``."""
    if not (isinstance(pose, Mapping) and is_vector(pose.get(translation), 3)
            and is_vector(pose.get("quat_xyzw"), 4) and any(pose["quat_xyzw"])):
        raise VisionArticError(f"{name} must hold a '{translation}' [3] and a non-zero "
                               "'quat_xyzw' [4]")

