"""How far another fit's parameters lie from a fitted link's: the deviation vectors the
families' ``uncertainty_deviations`` hooks return, in degrees and millimetres."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.geometry import perpendicular_basis


def axis_deviation_deg(axis: np.ndarray, other: np.ndarray) -> np.ndarray:
    """Deviation (2,) [deg] of the line direction ``other`` (3,) from unit ``axis`` (3,),
    sign-free: its angle, along its direction in the basis of
    :func:`perpendicular_basis` of ``axis``."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    b = np.asarray(other, dtype=np.float64)
    b = b / np.linalg.norm(b)
    if a @ b < 0:
        b = -b
    u, v = perpendicular_basis(a)
    t = np.array([b @ u, b @ v])
    s = float(np.linalg.norm(t))
    ang = math.degrees(math.atan2(s, float(a @ b)))
    return t / s * ang if s > 0 else np.zeros(2)


def line_deviation_mm(axis: np.ndarray, center: np.ndarray, other_axis: np.ndarray,
                      other_center: np.ndarray) -> np.ndarray:
    """Offset (2,) [mm] of the line (``other_center``, ``other_axis``) from the line
    (``center``, unit ``axis``) where it crosses the plane through ``center`` normal to
    ``axis``, in the basis of :func:`perpendicular_basis` of ``axis`` (metres in)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    c = np.asarray(center, dtype=np.float64)
    b = np.asarray(other_axis, dtype=np.float64)
    b = b / np.linalg.norm(b)
    d = np.asarray(other_center, dtype=np.float64)
    ab = float(a @ b)
    if abs(ab) > 1e-6:
        d = d + ((c - d) @ a) / ab * b
    u, v = perpendicular_basis(a)
    return 1000.0 * np.array([(d - c) @ u, (d - c) @ v])


def point_deviation_mm(point: np.ndarray, other: np.ndarray) -> np.ndarray:
    """``other - point`` (3,) in millimetres (metres in)."""
    return 1000.0 * (np.asarray(other, dtype=np.float64) - np.asarray(point, dtype=np.float64))


def rotation_deviation_deg(quat_xyzw: Sequence[float], other_xyzw: Sequence[float]
                           ) -> np.ndarray:
    """Rotation vector (3,) [deg] of ``R^T R_other`` for two scalar-last quaternions."""
    R = Rotation.from_quat(np.asarray(quat_xyzw, dtype=np.float64))
    S = Rotation.from_quat(np.asarray(other_xyzw, dtype=np.float64))
    return np.degrees((R.inv() * S).as_rotvec())
