"""A printed sheet of square markers seen by a pinhole camera: the sheet's texture from a
``cv2.aruco`` board, a pose for it, and its image (a supersampled homography warp of the
texture with defocus, optional motion blur and lighting gradient, and noise).

Sheet frame (OpenCV's board frame): origin at the top-left corner of the markers'
bounding box, x right, y down, z into the sheet; the printed face is seen from -z.
Lengths in metres, image coordinates in pixels with pixel (0, 0)'s centre at (0, 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.core.dictionaries import get_dictionary


@dataclass
class MarkerSheet:
    """A printed sheet: its texture, the texture's pixels per metre and margin, and each
    marker's pose on the sheet."""

    texture: np.ndarray  # (h, w) uint8: the markers and a white margin of margin_px
    ppm: float  # texture pixels per metre
    margin_px: int
    size_m: tuple[float, float]  # the markers' bounding box (width, height), metres
    markers: list[tuple[int, float, np.ndarray]]  # (printed id, side m, sheet_T_marker (4, 4))


def sheet_from_board(board: cv2.aruco.Board, size_m: tuple[float, float],
                     ppm: float = 6000.0, margin_m: float = 0.02) -> MarkerSheet:
    """The sheet of a ``cv2.aruco`` board whose object points (metres) span
    ``size_m`` from (0, 0), drawn at ``ppm`` pixels per metre with a white margin."""
    m = int(round(margin_m * ppm))
    w, h = int(round(size_m[0] * ppm)), int(round(size_m[1] * ppm))
    tex = board.generateImage((w + 2 * m, h + 2 * m), marginSize=m, borderBits=1)
    markers = []
    for c, mid in zip(board.getObjPoints(), np.asarray(board.getIds()).reshape(-1),
                      strict=True):
        c = np.asarray(c, np.float64).reshape(4, 3)
        T = np.eye(4)
        T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # marker y up and z out of the sheet
        T[:3, 3] = c.mean(axis=0)
        markers.append((int(mid), float(np.linalg.norm(c[1] - c[0])), T))
    return MarkerSheet(tex, ppm, m, size_m, markers)


def layout_sheet(dictionary: str, positions: list[tuple[float, float]], side: float,
                 ids: list[int], ppm: float = 6000.0, margin_m: float = 0.02) -> MarkerSheet:
    """A sheet of square markers of ``dictionary`` (printed ``ids``; ids may repeat),
    side ``side`` metres, top-left corners at ``positions`` (metres, sheet frame)."""
    obj = [np.array([[x, y, 0], [x + side, y, 0], [x + side, y + side, 0], [x, y + side, 0]],
                    np.float32) for x, y in positions]
    xs = [x for x, _ in positions]
    ys = [y for _, y in positions]
    board = cv2.aruco.Board(obj, get_dictionary(dictionary), np.asarray(ids, np.int32))
    return sheet_from_board(board, (max(xs) + side - min(xs), max(ys) + side - min(ys)),
                            ppm, margin_m)


def grid_sheet(dictionary: str, cols: int, rows: int, side: float, gap: float,
               ids: list[int] | None = None, chess: bool = False,
               ppm: float = 6000.0) -> MarkerSheet:
    """A ``cols`` x ``rows`` grid of markers ``gap`` metres apart (ids 0, 1, ... unless
    given); ``chess``: only every other cell, so that markers touch at their corners."""
    cells = [(x, y) for y in range(rows) for x in range(cols) if not chess or (x + y) % 2 == 0]
    ids = list(range(len(cells))) if ids is None else ids
    return layout_sheet(dictionary, [(x * (side + gap), y * (side + gap)) for x, y in cells],
                        side, ids, ppm)


def sheet_pose(sheet: MarkerSheet, centre_cam: np.ndarray, tilt_deg: float,
               tilt_axis: float, roll_deg: float,
               centre_sheet: np.ndarray | None = None) -> np.ndarray:
    """cam_T_sheet (4, 4) placing the sheet's centre (or the sheet point
    ``centre_sheet``) at ``centre_cam`` (metres, camera frame), turned by ``roll_deg``
    in its plane, then tilted by ``tilt_deg`` about the image-plane axis at angle
    ``tilt_axis`` (radians from the camera's x axis)."""
    axis = np.array([math.cos(tilt_axis), math.sin(tilt_axis), 0.0])
    R = (Rotation.from_rotvec(np.radians(tilt_deg) * axis)
         * Rotation.from_euler("z", roll_deg, degrees=True)).as_matrix()
    cs = (np.array([sheet.size_m[0] / 2, sheet.size_m[1] / 2, 0.0]) if centre_sheet is None
          else centre_sheet)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(centre_cam, np.float64) - R @ cs
    return T


def _motion_kernel(blur_px: float, direction: float) -> np.ndarray:
    """A normalised line kernel ``blur_px`` pixels long at ``direction`` radians."""
    n = int(math.ceil(blur_px)) | 1
    k = np.zeros((n, n), np.float32)
    c = n // 2
    for t in np.linspace(-blur_px / 2, blur_px / 2, 4 * n):
        x, y = c + t * math.cos(direction), c + t * math.sin(direction)
        k[int(round(y)), int(round(x))] += 1
    return k / k.sum()


def render_sheet(sheet: MarkerSheet, K: np.ndarray, width: int, height: int,
                 cam_T_sheet: np.ndarray, rng: np.random.Generator, *,
                 supersample: int = 3, lighting: bool = False, defocus_px: float = 0.5,
                 blur_px: float = 0.0, blur_dir: float | None = None,
                 noise: float = 2.0) -> np.ndarray:
    """The sheet seen by the undistorted camera ``K`` (3, 3) at ``cam_T_sheet``: a BGR
    image (height, width, 3) uint8, grey.

    Paper and ink at grey levels 230 and 30 over a smooth random background, drawn at
    ``supersample`` times the resolution and area-averaged down; ``lighting``: a
    left-to-right and top-to-bottom gradient (x0.75-1.15); then a Gaussian defocus of
    ``defocus_px``, a linear motion blur of ``blur_px`` pixels at ``blur_dir`` radians
    (drawn from ``rng`` when None) and Gaussian noise of std ``noise`` grey levels.
    """
    ss = supersample
    s, m = sheet.ppm, sheet.margin_px
    A = np.array([[1 / s, 0, (0.5 - m) / s], [0, 1 / s, (0.5 - m) / s], [0, 0, 1]])
    S = np.array([[ss, 0, (ss - 1) / 2], [0, ss, (ss - 1) / 2], [0, 0, 1]])
    H = S @ K @ np.c_[cam_T_sheet[:3, :2], cam_T_sheet[:3, 3]] @ A
    bg = rng.uniform(40, 200, (height // 40 + 2, width // 40 + 2)).astype(np.float32)
    bg = cv2.resize(bg, (width * ss, height * ss), interpolation=cv2.INTER_CUBIC)
    ink = sheet.texture.astype(np.float32) * (200.0 / 255.0) + 30.0
    img = cv2.warpPerspective(ink, H, (width * ss, height * ss), dst=bg,
                              flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_TRANSPARENT)
    img = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)
    if lighting:
        gx = np.linspace(0.75, 1.05, width, dtype=np.float32)[None, :]
        img = img * (gx + np.linspace(0, 0.1, height, dtype=np.float32)[:, None])
    if defocus_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), defocus_px)
    if blur_px > 0:
        direction = rng.uniform(0, np.pi) if blur_dir is None else blur_dir
        img = cv2.filter2D(img, -1, _motion_kernel(blur_px, direction))
    if noise > 0:
        img = img + rng.normal(0, noise, img.shape).astype(np.float32)
    return cv2.cvtColor(np.clip(img, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)
