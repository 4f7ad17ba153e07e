"""Rendering marker videos with known ground truth.

- :mod:`~vision_artic.render.camera`: the camera model (intrinsics, distortion, pose).
- :mod:`~vision_artic.render.markers`: marker textures from ``cv2.aruco``.
- :mod:`~vision_artic.render.raster`: one frame (quads, depth test, distortion, sensor).
- :mod:`~vision_artic.render.backdrop`: the textured background and the lighting field.
- :mod:`~vision_artic.render.marker_images`: :func:`render_markers_image`, markers given
  directly in the camera frame.
- :mod:`~vision_artic.render.settings`: :class:`RenderSettings` (light: the command
  line reads its defaults).
- :mod:`~vision_artic.render.scene`: a simulated object to a video and its ground truth.
- :mod:`~vision_artic.render.charuco`: ChArUco board views for calibration.

The names below are imported on first use, so that importing
:mod:`vision_artic.render.settings` does not load OpenCV.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from vision_artic.render.camera import Camera, default_camera, default_camera_1080p
    from vision_artic.render.marker_images import render_markers_image
    from vision_artic.render.markers import marker_texture
    from vision_artic.render.raster import Quad, Rasterizer

_MODULE_OF = {
    "Camera": "camera", "default_camera": "camera", "default_camera_1080p": "camera",
    "marker_texture": "markers",
    "Quad": "raster", "Rasterizer": "raster", "render_markers_image": "marker_images",
}

__all__ = [
    "Camera", "Quad", "Rasterizer", "default_camera", "default_camera_1080p",
    "marker_texture", "render_markers_image",
]


def __getattr__(name: str) -> object:
    if name not in _MODULE_OF:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"vision_artic.render.{_MODULE_OF[name]}"), name)
