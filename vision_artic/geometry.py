"""Rigid transforms as 4x4 homogeneous matrices.

Conventions
-----------
- ``a_T_b`` maps points in frame ``b`` into frame ``a``: ``p_a = a_T_b @ p_b``. It is
  the pose of ``b`` in ``a`` (pytransform3d's ``b2a``). Chains read like ``@``:
  ``cam_T_part = cam_T_marker @ marker_T_part``.
- Translations in metres, angles in radians, quaternions scalar-last ``quat_xyzw``
  (``scipy.spatial.transform.Rotation.as_quat()``).
- Arrays of transforms always have shape (n, 4, 4), also for one transform.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.errors import VisionArticError


def check_transforms(T: np.ndarray, name: str = "transforms") -> np.ndarray:
    """Return ``T`` as a float64 array of shape (n, 4, 4); a (4, 4) becomes (1, 4, 4)."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape == (4, 4):
        T = T[None]
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise VisionArticError(f"{name} must have shape (n, 4, 4), got {T.shape}")
    return T


def make_transforms(rotation: Rotation | np.ndarray | None, translation: np.ndarray) -> np.ndarray:
    """Build (n, 4, 4) transforms from rotations and translations (n, 3) in metres.

    ``rotation`` is a ``Rotation`` (single or stacked), an (n, 3, 3) array, or None
    for the identity.
    """
    t = np.atleast_2d(np.asarray(translation, dtype=np.float64))
    n = t.shape[0]
    if rotation is None:
        R = np.broadcast_to(np.eye(3), (n, 3, 3))
    elif isinstance(rotation, Rotation):
        R = rotation.as_matrix()
    else:
        R = np.asarray(rotation, dtype=np.float64)
    R = R.reshape(-1, 3, 3)
    if R.shape[0] == 1 and n > 1:
        R = np.broadcast_to(R, (n, 3, 3))
    if t.shape[0] == 1 and R.shape[0] > 1:
        t = np.broadcast_to(t, (R.shape[0], 3))
    out = np.zeros((R.shape[0], 4, 4))
    out[:, :3, :3] = R
    out[:, :3, 3] = t
    out[:, 3, 3] = 1.0
    return out


def from_pq(position: np.ndarray, quat_xyzw: np.ndarray | None) -> np.ndarray:
    """Transforms (n, 4, 4) from positions (n, 3) [m] and quaternions (n, 4) xyzw."""
    rot = None if quat_xyzw is None else Rotation.from_quat(np.atleast_2d(quat_xyzw))
    return make_transforms(rot, position)


def pose_to_json(T: np.ndarray) -> dict:
    """One pose (4, 4) as MODEL.json writes it: ``{"translation": [3] m, "quat_xyzw": [4]}``
    (the quaternion with qw >= 0)."""
    return {"translation": T[:3, 3].tolist(),
            "quat_xyzw": Rotation.from_matrix(T[:3, :3]).as_quat(canonical=True).tolist()}


def pose_from_json(d: Mapping) -> np.ndarray:
    """The pose (4, 4) of a :func:`pose_to_json` dict."""
    return from_pq(np.asarray([d["translation"]], dtype=np.float64),
                   np.asarray([d["quat_xyzw"]], dtype=np.float64))[0]


def to_pq(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, 3) [m] and unit quaternions (n, 4) xyzw with qw >= 0."""
    T = check_transforms(T)
    q = Rotation.from_matrix(T[:, :3, :3]).as_quat(canonical=True)
    return T[:, :3, 3].copy(), q


def marker_corners(side_m: float) -> np.ndarray:
    """Corners (4, 3) of a square marker's black square in the marker frame, metres.

    OpenCV's marker frame (origin at the centre, x right, y up, z out of the face) and
    detection order: top-left, top-right, bottom-right, bottom-left of the printed marker,
    as ``ArucoDetector`` reports them and ``SOLVEPNP_IPPE_SQUARE`` wants them.
    """
    h = float(side_m) / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` (..., 3) of broadcast vectors (..., 3), the same products and rounding
    as ``np.cross``, without its per-call axis handling (the hinge fit and a quad's
    orientation sensitivity take thousands of small cross products)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def quad_side_lengths(quads: np.ndarray) -> np.ndarray:
    """Side lengths (..., 4) of image quads (..., 4, 2), pixels; side k runs from corner
    k to corner k + 1."""
    d = quads[..., [1, 2, 3, 0], :] - quads  # fancy indexing: cheaper than np.roll
    return np.sqrt((d * d).sum(axis=-1))  # np.linalg.norm's arithmetic, less overhead


def view_angles(cam_T_marker: np.ndarray) -> np.ndarray:
    """Angle (n,) [rad] between each marker's normal (its z axis) and its line of sight to
    the camera: 0 seen head-on, pi/2 edge-on, more when it faces away."""
    cam_T_marker = check_transforms(cam_T_marker, "cam_T_marker")
    z = cam_T_marker[:, :3, 2]
    to_cam = -cam_T_marker[:, :3, 3]
    cos = np.einsum("ni,ni->n", z, to_cam) / np.maximum(np.linalg.norm(to_cam, axis=1), 1e-12)
    return np.arccos(np.clip(cos, -1.0, 1.0))


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms (n, 4, 4) (uses R^T, not a general inverse)."""
    T = check_transforms(T)
    out = np.zeros_like(T)
    Rt = np.swapaxes(T[:, :3, :3], 1, 2)
    out[:, :3, :3] = Rt
    out[:, :3, 3] = -np.einsum("nij,nj->ni", Rt, T[:, :3, 3])
    out[:, 3, 3] = 1.0
    return out


def relative(w_T_a: np.ndarray, w_T_b: np.ndarray) -> np.ndarray:
    """``a_T_b = inv(w_T_a) @ w_T_b``: pose of b in a's frame (the paper's Δ_ab)."""
    return invert(w_T_a) @ check_transforms(w_T_b)


def transform_points(a_T_b: np.ndarray, p_b: np.ndarray) -> np.ndarray:
    """Map points (m, 3) in frame b through one transform (4, 4) into frame a."""
    a_T_b = np.asarray(a_T_b, dtype=np.float64).reshape(4, 4)
    p_b = np.atleast_2d(p_b)
    return p_b @ a_T_b[:3, :3].T + a_T_b[:3, 3]


def to_vec6(T: np.ndarray) -> np.ndarray:
    """(n, 6) vectors: translation [m] then rotation vector [rad]."""
    T = check_transforms(T)
    return np.hstack([T[:, :3, 3], Rotation.from_matrix(T[:, :3, :3]).as_rotvec()])


def from_vec6(v: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_vec6`: (n, 6) -> (n, 4, 4)."""
    v = np.atleast_2d(np.asarray(v, dtype=np.float64))
    return make_transforms(Rotation.from_rotvec(v[:, 3:6]), v[:, :3])


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angle [rad] of ``R_a^T R_b`` for broadcastable stacks of rotations (..., 3, 3)."""
    tr = np.einsum("...ji,...ji->...", R_a, R_b)
    # angle from the trace, clipped: robust for tiny and near-pi angles alike
    return np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))


def pose_errors(T_hat: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position error [m] and orientation error [rad] between two (n, 4, 4) stacks."""
    T_hat = check_transforms(T_hat)
    T = check_transforms(T)
    dp = np.linalg.norm(T_hat[:, :3, 3] - T[:, :3, 3], axis=1)
    return dp, rotation_angle(T_hat[:, :3, :3], T[:, :3, :3])


def mean_transform(T: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Mean of rigid transforms (1, 4, 4): arithmetic mean of translations and the
    chordal L2 mean of rotations (``Rotation.mean``), not a mean of quaternion components."""
    T = check_transforms(T)
    rot = Rotation.from_matrix(T[:, :3, :3]).mean(weights=weights)
    if weights is None:
        t = T[:, :3, 3].mean(axis=0)
    else:
        w = np.asarray(weights, dtype=np.float64)
        t = (T[:, :3, 3] * w[:, None]).sum(axis=0) / w.sum()
    return make_transforms(rot, t[None])


# ---- SO(3) helpers on stacks of 3x3 matrices (broadcasting) -------------------------------
_EYE3 = np.eye(3)


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices ``[v]x`` (..., 3, 3) of vectors (..., 3): ``[v]x w = v x w``."""
    v = np.asarray(v, dtype=np.float64)
    K = np.zeros(v.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2] = -v[..., 2], v[..., 1]
    K[..., 1, 0], K[..., 1, 2] = v[..., 2], -v[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -v[..., 1], v[..., 0]
    return K


def vee_antisym(M: np.ndarray) -> np.ndarray:
    """``vee(M - M^T)`` (..., 3) of matrices (..., 3, 3); for M = R_n(a) it is 2 sin(a) n."""
    return np.stack([M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0],
                     M[..., 1, 0] - M[..., 0, 1]], axis=-1)


def rot_about(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) by ``angle`` (...) [rad] about unit ``axis`` (..., 3).

    Rodrigues' formula ``cos a I + sin a [n]x + (1 - cos a) n n^T``, broadcasting
    ``axis[..., :]`` against ``angle`` (the same matrices as
    ``Rotation.from_rotvec(angle * axis).as_matrix()``, without flattening the stacks).
    """
    angle = np.asarray(angle, dtype=np.float64)
    axis = np.asarray(axis, dtype=np.float64)
    shape = np.broadcast_shapes(axis.shape[:-1], angle.shape)
    n = np.broadcast_to(axis, shape + (3,))
    c = np.cos(angle)[..., None, None]
    s = np.sin(angle)[..., None, None]
    return c * _EYE3 + s * skew(n) + (1.0 - c) * (n[..., :, None] * n[..., None, :])


def perpendicular_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (3,) completing unit ``n`` (3,) to a right-handed basis (u, v, n)."""
    n = np.asarray(n, dtype=np.float64)
    ref = _EYE3[int(np.argmin(np.abs(n)))]
    u = np.cross(n, ref)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def canonical_sign(v: np.ndarray) -> np.ndarray:
    """``v`` (3,) or its negative, whichever has its largest-magnitude component positive
    (a direction of a line, e.g. an axis, with a reproducible sign)."""
    v = np.asarray(v, dtype=np.float64)
    return v if v[int(np.argmax(np.abs(v)))] >= 0 else -v
