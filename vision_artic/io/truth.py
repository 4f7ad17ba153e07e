"""Ground-truth JSON of simulated and rendered scenes (``ground_truth.json``).

The content is the simulator's ``SimResult.ground_truth()`` (plus, for a rendered
scene, the camera and render settings); see ``docs/formats.md``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from vision_artic.errors import VisionArticError
from vision_artic.io.atomic import read_text, write_text_atomic


def write_ground_truth(path: str | os.PathLike, ground_truth: dict) -> Path:
    """Write ``ground_truth`` (JSON-ready) as indented JSON, atomically; returns the path."""
    write_text_atomic(path, json.dumps(ground_truth, indent=2) + "\n")
    return Path(path)


def read_ground_truth(path: str | os.PathLike) -> dict:
    """The ground truth written by :func:`write_ground_truth`; VisionArticError naming the
    file when it is missing, unreadable or not a JSON object."""
    text = read_text(path, "ground truth")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise VisionArticError(f"{path}: ground truth is not JSON (line {exc.lineno}: "
                               f"{exc.msg})") from None
    if not isinstance(data, dict):
        raise VisionArticError(f"{path}: ground truth must be a JSON object")
    return data
