"""Model classes under test and synthetic ground truth shared by the model tests.

``MODEL_CLASSES`` lists every registered link-model class (of ``LINK_MODELS``) with its
constructor keywords.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vision_artic.geometry import make_transforms
from vision_artic.learning.models import LINK_MODELS

#: (class, extra constructor keywords) of every registered family, as pytest params:
#: generated from LINK_MODELS, so a new family gets every contract test.
MODEL_CLASSES = [pytest.param(cls, {}, id=t) for t, cls in LINK_MODELS.items()]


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


def make_hinge(rng: np.random.Generator, n: int, q_max: float = 1.5,
               radius: float = 0.3) -> dict:
    """Poses (n, 4, 4) of a child turning about a random axis: ``T``, ``axis``, ``center``,
    ``q`` (the true angles, rad, swept 0 -> q_max -> 0 in random order of time).

    parent_T_child(q) = [R_c(axis), center] @ rot_z(q) @ r with r a random rotation and a
    translation of in-plane length ``radius``.
    """
    from vision_artic.geometry import perpendicular_basis

    axis = unit(rng.normal(size=3))
    center = rng.normal(size=3) * 0.3
    u, v = perpendicular_basis(axis)
    hinge = make_transforms(np.column_stack([u, v, axis]), center)[0]
    r = make_transforms(random_rotation(rng), np.array([radius, 0.0, 0.1]))[0]
    q = q_max * np.sin(np.linspace(0, np.pi, n)) ** 2 + rng.normal(scale=0.01, size=n)
    q = np.clip(q, 0.0, q_max)
    Rz = make_transforms(Rotation.from_rotvec(q[:, None] * [0.0, 0.0, 1.0]), np.zeros((n, 3)))
    return {"T": hinge @ Rz @ r, "axis": axis, "center": center, "q": q, "radius": radius}


def make_slider(rng: np.random.Generator, n: int, length: float = 0.4) -> dict:
    """Poses (n, 4, 4) of a child sliding along a random axis with a fixed random
    orientation: ``T``, ``axis``, ``origin``, ``rotation``, ``q`` (metres, 0 -> length -> 0)."""
    axis = unit(rng.normal(size=3))
    origin = rng.normal(size=3) * 0.3
    rot = random_rotation(rng)
    q = length * np.sin(np.linspace(0, np.pi, n)) ** 2
    return {"T": make_transforms(rot, origin + q[:, None] * axis), "axis": axis,
            "origin": origin, "rotation": rot.as_matrix(), "q": q}


#: (name, sigma_position [m], sigma_orientation [rad]) of the noise levels tested.
NOISE_LEVELS = [("clean", 0.0, 0.0), ("1mm", 0.001, np.deg2rad(0.5)),
                ("5mm", 0.005, np.deg2rad(2.0))]
