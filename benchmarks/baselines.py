"""Plain OpenCV as the comparison tracker of the detection benchmarks and tests: the
default ``cv2.aruco.ArucoDetector`` and ``cv2.solvePnPGeneric`` with
``SOLVEPNP_IPPE_SQUARE``, a pose kept when it is finite and in front of the camera.

The tests import this module too (tests/conftest.py puts benchmarks/ on the path).
Poses are cam_T_marker (4, 4) in metres, corners (4, 2) in pixels in OpenCV's order
(TL, TR, BR, BL), marker frame as in docs/formats.md (x right, y up, z out of the marker).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import cv2
import numpy as np

from vision_artic.core.dictionaries import get_dictionary


@dataclass
class Pose:
    """One marker pose in one frame."""

    frame: int
    marker: int
    centre: np.ndarray  # (2,) pixels
    side_px: float
    T: np.ndarray  # cam_T_marker (4, 4), metres
    corners: np.ndarray  # (4, 2) pixels


def side_px(corners: np.ndarray) -> float:
    """Mean side (pixels) of a quad of corners (4, 2)."""
    return float(np.mean(np.linalg.norm(np.roll(corners, -1, axis=0) - corners, axis=1)))


def marker_object(side: float) -> np.ndarray:
    """Corners (4, 3) of a marker of side ``side`` metres in its frame, OpenCV's order."""
    h = side / 2
    return np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], np.float64)


def view_angle_deg(T: np.ndarray) -> float:
    """Angle (degrees) between a marker's normal and its line of sight; T cam_T_marker."""
    to_cam = -T[:3, 3] / max(np.linalg.norm(T[:3, 3]), 1e-12)
    return float(np.degrees(np.arccos(np.clip(T[:3, 2] @ to_cam, -1.0, 1.0))))


def plain_opencv(frames: Iterable[np.ndarray], dictionary: str,
                 size_of: Callable[[int], float | None], K: np.ndarray,
                 D: np.ndarray) -> list[Pose]:
    """Plain OpenCV's poses in ``frames`` (BGR or grey images, numbered from 0) of the
    markers of ``dictionary`` whose side ``size_of(id)`` (metres) is known, with camera
    matrix ``K`` (3, 3) and distortion ``D``: finite and in front of the camera."""
    det = cv2.aruco.ArucoDetector(get_dictionary(dictionary), cv2.aruco.DetectorParameters())
    out = []
    for i, img in enumerate(frames):
        corners, ids, _ = det.detectMarkers(img)
        if ids is None:
            continue
        for c, m in zip(corners, np.asarray(ids).reshape(-1), strict=True):
            size = size_of(int(m))
            if size is None:
                continue
            c = np.asarray(c, np.float64).reshape(4, 2)
            ok, rvecs, tvecs, _ = cv2.solvePnPGeneric(
                marker_object(size), c.reshape(4, 1, 2), K, D, flags=cv2.SOLVEPNP_IPPE_SQUARE)
            if not ok or len(rvecs) == 0:
                continue
            T = np.eye(4)
            T[:3, :3] = cv2.Rodrigues(np.asarray(rvecs[0], np.float64))[0]
            T[:3, 3] = np.asarray(tvecs[0], np.float64).reshape(3)
            if np.all(np.isfinite(T)) and T[2, 3] > 0:
                out.append(Pose(i, int(m), c.mean(0), side_px(c), T, c))
    return out
