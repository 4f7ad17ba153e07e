"""Markers floating in front of a background, as a camera sees them.

Poses are ``cam_T_marker`` (OpenCV's marker frame: x right, y up, z out of the face),
metres.
"""

from __future__ import annotations

import numpy as np

from vision_artic.core.dictionaries import DEFAULT_DICTIONARY
from vision_artic.errors import VisionArticError
from vision_artic.geometry import check_transforms
from vision_artic.render.backdrop import lighting_field, textured_background
from vision_artic.render.camera import Camera
from vision_artic.render.markers import marker_texture, quad_scale
from vision_artic.render.raster import MARKER_DEPTH_BIAS_M, Quad, Rasterizer
from vision_artic.render.settings import DEFAULT_QUIET_MODULES


def marker_quads(markers: list[tuple[int, float, np.ndarray]], dictionary: str,
                 quiet_modules: int = DEFAULT_QUIET_MODULES,
                 depth_bias_m: float = MARKER_DEPTH_BIAS_M) -> list[Quad]:
    """Quads of markers ``(id, side_m, cam_T_marker)``, quiet zone included."""
    scale = quad_scale(dictionary, quiet_modules)
    out = []
    for marker_id, side_m, cam_T_marker in markers:
        if not side_m > 0:
            raise VisionArticError(f"marker {marker_id}: side must be positive, got {side_m}")
        T = check_transforms(cam_T_marker, f"cam_T_marker of marker {marker_id}")[0]
        tex = marker_texture(dictionary, int(marker_id), quiet_modules)
        out.append(Quad(T, side_m * scale, side_m * scale, tex, depth_bias_m, int(marker_id)))
    return out


def _background_image(background, rast: Rasterizer, seed: int) -> np.ndarray:
    wc, hc = rast.canvas_size
    if background is None or (isinstance(background, str) and background == "texture"):
        return textured_background(wc, hc, seed)
    if isinstance(background, (int, float, np.integer, np.floating)):
        return np.full((hc, wc, 3), int(np.clip(background, 0, 255)), np.uint8)
    bg = np.asarray(background)
    if bg.shape == (3,):
        return np.broadcast_to(np.clip(bg, 0, 255).astype(np.uint8), (hc, wc, 3)).copy()
    if bg.ndim == 3 and bg.shape[2] == 3:
        return bg.astype(np.uint8)
    raise VisionArticError(
        f"background must be 'texture', a gray level, a BGR triple or an (h, w, 3) image, "
        f"got an array of shape {bg.shape}")


def render_markers_image(camera: Camera, markers: list[tuple[int, float, np.ndarray]],
                         dictionary: str = DEFAULT_DICTIONARY, supersample: int = 4,
                         background: str | float | tuple | np.ndarray | None = "texture",
                         blur: float = 0.0, noise: float = 0.0, seed: int = 0,
                         quiet_modules: int = DEFAULT_QUIET_MODULES,
                         lighting: float = 0.0,
                         rasterizer: Rasterizer | None = None) -> np.ndarray:
    """Render markers floating in front of a background, as ``camera`` sees them.

    Parameters
    ----------
    camera : Camera
        Intrinsics, lens distortion and image size (its pose is not used).
    markers : list of (int, float, ndarray of shape (4, 4))
        ``(marker id, side of the black square in metres, cam_T_marker)``: the
        marker's pose in the camera frame (OpenCV marker frame: x right, y up, z out).
        Markers facing away from the camera are not drawn; overlaps are resolved by
        depth.
    dictionary : str
        ``cv2.aruco`` dictionary name.
    supersample : int
        Samples per pixel along each axis (anti-aliasing).
    background : 'texture', gray level, BGR triple or ndarray of shape (h, w, 3)
        ``'texture'`` (or None): a seeded textured background. An image is stretched
        over the undistorted field of view.
    blur : float
        Gaussian defocus blur, standard deviation in pixels.
    noise : float
        Additive Gaussian sensor noise, standard deviation in gray levels.
    seed : int
        Seeds the background texture, the lighting and the noise.
    quiet_modules : int
        Width of the white quiet zone around each marker, in modules.
    lighting : float
        Strength of the lighting gradient and vignetting (0: none, 1: about +-15%).
    rasterizer : Rasterizer, optional
        Reuse one built for this camera and supersampling (building its distortion maps
        is the slow part).

    Returns
    -------
    ndarray of shape (camera.height, camera.width, 3), uint8
        BGR image. Marker corners land at ``camera.project`` of the marker's corners.
    """
    rast = rasterizer
    if rast is None or rast.camera is not camera or rast.s != int(supersample):
        rast = Rasterizer(camera, supersample)
    canvas = rast.new_canvas(_background_image(background, rast, seed))
    rast.draw(canvas, marker_quads(markers, dictionary, quiet_modules))
    rng = np.random.default_rng([int(seed), 1])
    light = (lighting_field(camera.width, camera.height, rng, lighting)
             if lighting > 0 else None)
    return rast.finish(rast.resolve(canvas), blur, light, noise, rng)
