"""vision-artic: learn kinematic models of articulated objects from marker video.

Pipeline, one subpackage per stage::

    video -> detections -> marker poses -> parts (super-markers)
          -> link models -> kinematic tree -> recording
    io/video  tracking/detect  tracking/poses, tracking/track  parts/
          learning/models/  learning/learn, learning/graph  recording/

The public API is importable from here (``from vision_artic import learn, read_tracks``);
the names are resolved on first use, so importing the package stays cheap for the CLI.
"""

from __future__ import annotations

import importlib
import logging
from typing import Any

from vision_artic.errors import VisionArticError

__version__ = "0.1.0"

#: Public name -> module that defines it.
_API = {
    # core types
    "Tracks": "vision_artic.core.tracks",
    "CameraIntrinsics": "vision_artic.core.camera",
    "PartTracks": "vision_artic.core.part_tracks",
    # files
    "read_tracks": "vision_artic.io.tracks",
    "write_tracks": "vision_artic.io.tracks",
    "read_pose_sources": "vision_artic.io.sources",
    "read_calibration": "vision_artic.io.calibration",
    "write_calibration": "vision_artic.io.calibration",
    "open_frames": "vision_artic.io.video",
    "read_model": "vision_artic.io.model_file",
    "write_model": "vision_artic.io.model_file",
    # stages
    "TrackConfig": "vision_artic.core.track_config",
    "DetectorConfig": "vision_artic.core.track_config",
    "track_video": "vision_artic.tracking.track",
    "MarkerTracker": "vision_artic.tracking.track",
    "GroupingConfig": "vision_artic.core.grouping_config",
    "build_parts": "vision_artic.parts",
    "LearnConfig": "vision_artic.core.learn_config",
    "SelectionConfig": "vision_artic.core.selection_config",
    "learn": "vision_artic.learning.learn",
    "learn_tracks": "vision_artic.learning.learn",
    "KinematicModel": "vision_artic.core.model",
    "select_structure": "vision_artic.learning.structure",
    "Mechanism": "vision_artic.core.mechanism",
    "StructureResult": "vision_artic.learning.structure",
    "LINK_MODELS": "vision_artic.learning.models",
    "register_link_model": "vision_artic.learning.models",
    "evaluate_tracks": "vision_artic.learning.evaluate",
    "refine_model": "vision_artic.refine",
    "ProcessConfig": "vision_artic.pipeline",
    "process_video": "vision_artic.pipeline",
    "build_learnable_parts": "vision_artic.pipeline",
    # live, batch and export
    "LiveConfig": "vision_artic.live",
    "LiveResult": "vision_artic.live",
    "run_live": "vision_artic.live",
    "SourceLost": "vision_artic.live",
    "run_batch": "vision_artic.batch",
    "collect_jobs": "vision_artic.batch",
    "BatchJob": "vision_artic.batch",
    "SummaryRow": "vision_artic.batch",
    "urdf_model": "vision_artic.export.urdf_model",
    "write_urdf": "vision_artic.io.urdf",
    "urdf_xml": "vision_artic.io.urdf",
    # printing and calibration
    "marker_pages": "vision_artic.printing",
    "board_page": "vision_artic.printing",
    "write_pages": "vision_artic.io.pages",
    "PrintedPage": "vision_artic.printing",
    "CoverageReport": "vision_artic.tracking.coverage",
}

__all__ = ["VisionArticError", "__version__", *sorted(_API)]

logging.getLogger(__name__).addHandler(logging.NullHandler())


def __getattr__(name: str) -> Any:
    """Import a public name's module the first time the name is used (PEP 562)."""
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'vision_artic' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))

