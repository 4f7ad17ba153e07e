"""A printed page as a camera sees it: the page's raster as one textured quad.

The page frame: origin at the page's top-left corner, x right, y down the page, z into
the paper (the frame of a ChArUco board printed on it, shifted by where the board lies),
metres. The page image (gray or BGR, e.g. the PDF rasterised) is stretched over the
page's physical size, so what the camera sees is at the printed scale.
"""

from __future__ import annotations

import numpy as np

from vision_artic.render.backdrop import lighting_field, textured_background
from vision_artic.render.camera import Camera
from vision_artic.render.charuco import CharucoSpec, random_board_poses
from vision_artic.render.raster import Quad, Rasterizer


def _quad_T(cam_T_page: np.ndarray, page_size_m: tuple[float, float]) -> np.ndarray:
    """The quad frame (page centre, x right, y up the page, z out of the printed face)."""
    T = np.array(cam_T_page, dtype=np.float64)
    out = T.copy()
    out[:3, 1] = -T[:3, 1]
    out[:3, 2] = -T[:3, 2]
    out[:3, 3] = T[:3, :3] @ np.array([page_size_m[0] / 2, page_size_m[1] / 2, 0.0]) + T[:3, 3]
    return out


def render_page_views(camera: Camera, page_image: np.ndarray,
                      page_size_m: tuple[float, float], cam_T_pages: list[np.ndarray],
                      supersample: int = 3, blur: float = 0.5, noise: float = 1.5,
                      seed: int = 0) -> list[np.ndarray]:
    """Views (H, W, 3) uint8 BGR of a printed page in front of a textured background.

    Parameters
    ----------
    camera : Camera
        Intrinsics, lens and image size.
    page_image : ndarray of shape (h, w) or (h, w, 3), uint8
        The page's raster; its pixels cover ``page_size_m`` exactly.
    page_size_m : (float, float)
        The paper's width and height, metres.
    cam_T_pages : list of ndarray of shape (4, 4)
        The page frame (module docstring) in the camera frame, metres.
    supersample, blur, noise, seed
        As :func:`~vision_artic.render.marker_images.render_markers_image` (blur: Gaussian
        sigma in pixels; noise: gray levels; with a lighting gradient and vignetting).
    """
    img = np.asarray(page_image, dtype=np.uint8)
    tex = np.empty(img.shape[:2] + (4,), np.uint8)
    tex[..., :3] = img[..., None] if img.ndim == 2 else img[..., :3]
    tex[..., 3] = 255
    rast = Rasterizer(camera, supersample)
    wc, hc = rast.canvas_size
    bg = textured_background(wc, hc, seed + 200)
    out = []
    for i, T in enumerate(cam_T_pages):
        canvas = rast.new_canvas(bg)
        rast.draw(canvas, [Quad(_quad_T(T, page_size_m), page_size_m[0], page_size_m[1],
                                tex)])
        rng = np.random.default_rng([seed, 33, i])
        light = lighting_field(camera.width, camera.height, rng, 1.0)
        out.append(rast.finish(rast.resolve(canvas), blur, light, noise, rng))
    return out


def board_page_poses(camera: Camera, squares: tuple[int, int], square_m: float,
                     board_origin_m: tuple[float, float], n_views: int,
                     seed: int = 0) -> list[np.ndarray]:
    """Seeded ``cam_T_page`` poses that put a board printed at ``board_origin_m`` (page
    metres) fully in the image, spread over it and tilted
    (:func:`~vision_artic.render.charuco.random_board_poses`)."""
    spec = CharucoSpec(squares=tuple(squares), square_m=square_m, marker_m=square_m / 2)
    board_T_page = np.eye(4)
    board_T_page[:2, 3] = [-board_origin_m[0], -board_origin_m[1]]
    return [T @ board_T_page for T in random_board_poses(camera, spec, n_views, seed)]
