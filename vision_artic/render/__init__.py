"""Rendering marker videos with known ground truth (issue 3).

- :mod:`~vision_artic.render.camera`: the camera model (intrinsics, distortion, pose).
- :mod:`~vision_artic.render.markers`: marker textures from ``cv2.aruco``.
- :mod:`~vision_artic.render.raster`: one frame (quads, depth test, distortion, sensor);
  :func:`render_markers_image` for markers given directly in the camera frame.
- :mod:`~vision_artic.render.video`: H.264 encoding through PyAV.
- :mod:`~vision_artic.render.scene`: a simulated object to a video and its ground truth.
- :mod:`~vision_artic.render.charuco`: ChArUco board views for calibration.
"""

from vision_artic.render.camera import Camera, default_camera, default_camera_1080p
from vision_artic.render.markers import marker_texture
from vision_artic.render.raster import Quad, Rasterizer, render_markers_image

__all__ = [
    "Camera", "Quad", "Rasterizer", "default_camera", "default_camera_1080p",
    "marker_texture", "render_markers_image",
]
