"""OpenCV's predefined marker dictionaries by name (shared by detection, calibration and
rendering), and the project's default dictionaries.

``cv2`` is imported on first use, so that the command line can take its defaults from
here without loading OpenCV.
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

from vision_artic.errors import VisionArticError, suggest

if TYPE_CHECKING:
    import cv2

#: Dictionary of the project's markers (tracking and rendering).
DEFAULT_DICTIONARY = "DICT_APRILTAG_36h11"
#: Dictionary of the calibration's ChArUco board.
DEFAULT_BOARD_DICTIONARY = "DICT_6X6_250"


def dictionary_names() -> list[str]:
    """The OpenCV predefined dictionary names accepted by ``--dict`` (``DICT_...``), each
    dictionary once: of OpenCV's two spellings of an AprilTag family (``..._36h11`` and
    ``..._36H11``, the same dictionary) the documented lower-case one."""
    import cv2

    names = [n for n in dir(cv2.aruco) if n.startswith("DICT_")
             and isinstance(getattr(cv2.aruco, n), int)]
    by_key: dict[str, str] = {}
    for n in names:
        if n.upper() not in by_key or n != n.upper():
            by_key[n.upper()] = n
    return sorted(by_key.values())


@lru_cache(maxsize=32)
def get_dictionary(name: str) -> cv2.aruco.Dictionary:
    """The predefined dictionary called ``name`` (e.g. ``DICT_APRILTAG_36h11``).

    Raises :class:`VisionArticError` for an unknown name, listing the valid ones.
    """
    import cv2

    key = name.strip()
    if not key.upper().startswith("DICT_"):
        key = "DICT_" + key
    value = getattr(cv2.aruco, key, None)
    if not isinstance(value, int):
        # case-insensitive match (DICT_APRILTAG_36H11 and DICT_APRILTAG_36h11 both exist)
        matches = [n for n in dictionary_names() if n.lower() == key.lower()]
        if not matches:
            names = dictionary_names()
            close = suggest(key, names)
            hint = f"did you mean {close}? " if close else ""
            raise VisionArticError(
                f"unknown marker dictionary {name!r}; {hint}use one of {', '.join(names)}")
        value = getattr(cv2.aruco, matches[0])
    return cv2.aruco.getPredefinedDictionary(value)
