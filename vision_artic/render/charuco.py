"""ChArUco board views rendered with a camera, for the calibration command.

The board (``cv2.aruco.CharucoBoard``: squares across x down, square and marker sides
in metres, a dictionary) is drawn from ``board.generateImage`` at an integer number of
texels per marker module, so that, sampled nearest-neighbour through the exact
homography, its edges land where the geometry puts them. A white paper margin
surrounds it. Views are seeded random poses that cover the image, corners included.

Board frame (OpenCV's ``CharucoBoard``): origin at the top-left corner of the
top-left square, x along the columns, y down the rows, z into the board; the printed
face is seen from -z, so the quad's normal is -z.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.core.dictionaries import DEFAULT_BOARD_DICTIONARY, get_dictionary
from vision_artic.errors import VisionArticError
from vision_artic.geometry import transform_points
from vision_artic.render.backdrop import lighting_field, textured_background
from vision_artic.render.camera import Camera
from vision_artic.render.raster import Quad, Rasterizer


@dataclass
class CharucoSpec:
    """A ChArUco board: ``squares`` (columns, rows), sides in metres, dictionary."""

    squares: tuple[int, int] = (5, 7)
    square_m: float = 0.04
    marker_m: float = 0.03
    dictionary: str = DEFAULT_BOARD_DICTIONARY
    margin_m: float = 0.02

    def board(self) -> cv2.aruco.CharucoBoard:
        """The OpenCV board (sides in metres; the board frame of the module docstring)."""
        return cv2.aruco.CharucoBoard(tuple(self.squares), self.square_m, self.marker_m,
                                      get_dictionary(self.dictionary))


def board_texture(spec: CharucoSpec) -> tuple[np.ndarray, float]:
    """BGRA texture of the board with its white margin, and its texel size in metres."""
    d = get_dictionary(spec.dictionary)
    modules = d.markerSize + 2
    # texels per module k: the marker (modules * k) and the square's rim must be integers
    for k in range(2, 64):
        texel = spec.marker_m / (modules * k)
        sq = spec.square_m / texel
        mg = spec.margin_m / texel
        if abs(sq - round(sq)) < 1e-6 and abs((sq - modules * k) / 2 - round((sq - modules * k)
                                                                               / 2)) < 1e-6 \
                and abs(mg - round(mg)) < 1e-6:
            break
    else:
        raise VisionArticError("ChArUco board: square, marker and margin sizes have no common "
                               "texel size; use e.g. 0.04 / 0.03 / 0.02 m")
    cols, rows = spec.squares
    sq = int(round(spec.square_m / texel))
    img = spec.board().generateImage((cols * sq, rows * sq), marginSize=0, borderBits=1)
    mg = int(round(spec.margin_m / texel))
    img = cv2.copyMakeBorder(img, mg, mg, mg, mg, cv2.BORDER_CONSTANT, value=255)
    tex = np.empty(img.shape + (4,), np.uint8)
    tex[..., :3] = img[..., None]
    tex[..., 3] = 255
    return tex, texel


def random_board_poses(camera: Camera, spec: CharucoSpec, n_views: int,
                       seed: int = 0) -> list[np.ndarray]:
    """Seeded ``cam_T_board`` (4, 4) poses whose board corners all fall inside the image.

    Distances 0.35-0.75 m, tilts up to about 45 degrees, positions spread over a grid of
    the image so that the corners of the image (strongest distortion) are covered.
    """
    rng = np.random.default_rng([seed, 31])
    cols, rows = spec.squares
    w_m, h_m = cols * spec.square_m, rows * spec.square_m
    out: list[np.ndarray] = []
    targets = [(u, v) for v in (0.22, 0.5, 0.78) for u in (0.18, 0.5, 0.82)]
    tries = 0
    while len(out) < n_views:
        tries += 1
        if tries > 20000:
            raise VisionArticError("could not place the ChArUco board in the image")
        u, v = targets[len(out) % len(targets)]
        u += rng.uniform(-0.08, 0.08)
        v += rng.uniform(-0.08, 0.08)
        z = rng.uniform(0.35, 0.75)
        target = np.array([u * camera.width, v * camera.height])
        if camera.intrinsics.is_fisheye:  # the target pixel's ray (its ideal pixel)
            target = camera.undistort_pixels(target)[0]
        ray = np.linalg.solve(camera.K, [target[0], target[1], 1.0])
        centre = ray / ray[2] * z
        # face the camera (board z into the board = away from the camera), then tilt
        tilt = Rotation.from_euler("xyz", rng.uniform(-45, 45, 2).tolist()
                                   + [rng.uniform(-30, 30)], degrees=True)
        R = tilt.as_matrix()
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = centre - R @ np.array([w_m / 2, h_m / 2, 0.0])
        corners = np.array([[0, 0, 0], [w_m, 0, 0], [w_m, h_m, 0], [0, h_m, 0]])
        p = transform_points(T, corners)
        if np.any(p[:, 2] < 0.2) or (R[:, 2] @ T[:3, 3]) <= 0:
            continue
        uv = camera.project(p)
        if np.all((uv[:, 0] > 8) & (uv[:, 0] < camera.width - 9) & (uv[:, 1] > 8)
                  & (uv[:, 1] < camera.height - 9)):
            out.append(T)
    return out


def render_charuco_views(camera: Camera, spec: CharucoSpec | None = None, n_views: int = 18,
                         seed: int = 0, supersample: int = 3, blur: float = 0.5,
                         noise: float = 1.5) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Rendered views (H, W, 3) uint8 of a ChArUco board and their ``cam_T_board``."""
    spec = spec or CharucoSpec()
    tex, texel = board_texture(spec)
    th, tw = tex.shape[:2]
    cols, rows = spec.squares
    rast = Rasterizer(camera, supersample)
    wc, hc = rast.canvas_size
    bg = textured_background(wc, hc, seed + 100)
    images, poses = [], []
    for i, T in enumerate(random_board_poses(camera, spec, n_views, seed)):
        # quad frame: centre of the board, x along columns, y up (= -board y), z out (= -z)
        quad_T = T.copy()
        quad_T[:3, 1] = -T[:3, 1]
        quad_T[:3, 2] = -T[:3, 2]
        quad_T[:3, 3] = T[:3, :3] @ np.array([cols * spec.square_m / 2,
                                               rows * spec.square_m / 2, 0.0]) + T[:3, 3]
        canvas = rast.new_canvas(bg)
        rast.draw(canvas, [Quad(quad_T, tw * texel, th * texel, tex)])
        rng = np.random.default_rng([seed, 32, i])
        light = lighting_field(camera.width, camera.height, rng, 1.0)
        images.append(rast.finish(rast.resolve(canvas), blur, light, noise, rng))
        poses.append(T)
    return images, poses
