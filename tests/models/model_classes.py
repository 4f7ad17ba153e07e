"""Model classes under test and synthetic ground truth shared by the model tests.

``MODEL_CLASSES`` lists every link-model class with its constructor keywords; the LLE/GP
model is included when ``vision_artic.models.lle_gp`` exists (another part of the
project) and reported as skipped otherwise.
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vision_artic.geometry import make_transforms
from vision_artic.models.prismatic import PrismaticLink
from vision_artic.models.rigid import RigidLink
from vision_artic.models.rotational import RotationalLink


def _lle_gp_param():
    try:
        cls = importlib.import_module("vision_artic.models.lle_gp").LleGpLink
    except (ImportError, AttributeError) as exc:
        return pytest.param(None, {}, id="lle_gp",
                            marks=pytest.mark.skip(reason=f"LleGpLink not available: {exc}"))
    return pytest.param(cls, {"n_components": 1}, id="lle_gp")


#: (class, extra constructor keywords) of every model, as pytest params.
MODEL_CLASSES = [
    pytest.param(RigidLink, {}, id="rigid"),
    pytest.param(PrismaticLink, {}, id="prismatic"),
    pytest.param(RotationalLink, {}, id="rotational"),
    _lle_gp_param(),
]


def random_rotation(rng: np.random.Generator) -> Rotation:
    return Rotation.from_rotvec(rng.normal(size=3) * 1.5)


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def add_noise(T: np.ndarray, sigma_p: float, sigma_r: float,
              rng: np.random.Generator) -> np.ndarray:
    """Gaussian noise: sigma_p [m] per position axis, sigma_r [rad] per rotation-vector axis."""
    out = T.copy()
    out[:, :3, 3] += rng.normal(scale=sigma_p, size=(len(T), 3))
    out[:, :3, :3] = Rotation.from_rotvec(rng.normal(scale=sigma_r, size=(len(T), 3))
                                          ).as_matrix() @ T[:, :3, :3]
    return out


def flip(T: np.ndarray, frac: float, rng: np.random.Generator
         ) -> tuple[np.ndarray, np.ndarray]:
    """Replace ``frac`` of the poses by "flipped" ones: orientation turned by 150 deg about
    an axis in the child's x-y plane, position displaced by 3 to 5 cm. Returns the poses
    and the mask of flipped ones."""
    out = T.copy()
    n = len(T)
    idx = rng.choice(n, size=max(1, int(round(frac * n))), replace=False)
    for i in idx:
        a = rng.uniform(0, 2 * np.pi)
        in_plane = np.array([np.cos(a), np.sin(a), 0.0])
        out[i, :3, :3] = T[i, :3, :3] @ Rotation.from_rotvec(np.deg2rad(150) * in_plane
                                                             ).as_matrix()
        out[i, :3, 3] += unit(rng.normal(size=3)) * rng.uniform(0.03, 0.05)
    mask = np.zeros(n, dtype=bool)
    mask[idx] = True
    return out, mask


def position_only(T: np.ndarray) -> np.ndarray:
    """The same poses with identity rotations (what position-only tracks give)."""
    return make_transforms(None, T[:, :3, 3])


def axis_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two lines' directions in degrees (sign ignored)."""
    c = abs(float(np.dot(unit(a), unit(b))))
    return float(np.degrees(np.arccos(min(c, 1.0))))


def point_line_distance(x: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> float:
    d = unit(direction)
    v = x - origin
    return float(np.linalg.norm(v - np.dot(v, d) * d))
