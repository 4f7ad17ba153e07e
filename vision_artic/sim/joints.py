"""Joint functions: the motion of a child part relative to its parent for latent values q.

Every function takes ``q`` of shape (n, dof) and returns transforms (n, 4, 4) in the
parent part's frame; the caller composes them with the child's pose at q = 0
(``parent_T_child(q) = motion(q) @ parent_T_child(0)`` for the parametric joints).
Metres and radians.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.geometry import make_transforms


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64).reshape(3)
    return v / np.linalg.norm(v)


def rotational_motion(q: np.ndarray, axis: np.ndarray, center: np.ndarray) -> np.ndarray:
    """Rotation by ``q`` radians about the line through ``center`` along ``axis``.

    Parameters
    ----------
    q : ndarray of shape (n, 1)
        Angles, radians (right-handed about ``axis``).
    axis : ndarray of shape (3,)
        Direction of the axis in the parent frame (normalised here).
    center : ndarray of shape (3,)
        A point on the axis in the parent frame, metres.

    Returns
    -------
    ndarray of shape (n, 4, 4)
        ``[R, c - R c]``: points on the axis stay fixed.
    """
    q = np.asarray(q, dtype=np.float64).reshape(-1)
    rot = Rotation.from_rotvec(q[:, None] * _unit(axis)[None])
    c = np.asarray(center, dtype=np.float64).reshape(3)
    R = rot.as_matrix().reshape(-1, 3, 3)
    return make_transforms(R, c[None] - R @ c)


def prismatic_motion(q: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Translation by ``q`` metres along ``axis`` (parent frame), (n, 1) -> (n, 4, 4)."""
    q = np.asarray(q, dtype=np.float64).reshape(-1)
    return make_transforms(None, q[:, None] * _unit(axis)[None])


def planar_motion(q: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Translation ``q[:, 0] * axes[0] + q[:, 1] * axes[1]`` without turning.

    Parameters
    ----------
    q : ndarray of shape (n, 2)
        Displacements along the two axes, metres.
    axes : ndarray of shape (2, 3)
        Two orthonormal directions spanning the plane, parent frame.
    """
    q = np.asarray(q, dtype=np.float64).reshape(-1, 2)
    return make_transforms(None, q @ np.asarray(axes, dtype=np.float64).reshape(2, 3))


def garage_rail_point(s: np.ndarray, panel_length: float, straight: float,
                      radius: float) -> np.ndarray:
    """Point of the top rail at arc length ``s`` from the closed position.

    The rail lies in the (y, z) plane of the closed panel's frame (y into the building,
    z up; origin at the bottom edge of the closed panel): straight up from
    (0, ``panel_length``) for ``straight`` metres, then a quarter circle of ``radius``
    onto the horizontal ceiling, then horizontal along +y.

    Returns
    -------
    ndarray of shape (n, 2)
        (y, z) of the top edge, metres.
    """
    s = np.asarray(s, dtype=np.float64).reshape(-1)
    arc = 0.5 * np.pi * radius
    z0 = panel_length + straight
    phi = np.clip((s - straight) / radius, 0.0, 0.5 * np.pi)
    y = np.where(s <= straight, 0.0,
                 np.where(s <= straight + arc, radius * (1.0 - np.cos(phi)),
                          radius + (s - straight - arc)))
    z = np.where(s <= straight, panel_length + s,
                 np.where(s <= straight + arc, z0 + radius * np.sin(phi), z0 + radius))
    return np.stack([y, z], axis=1)


def garage_motion(q: np.ndarray, panel_length: float, straight: float,
                  radius: float) -> np.ndarray:
    """Pose of a garage-door panel relative to its closed pose, (n, 1) -> (n, 4, 4).

    The panel (a rigid segment of ``panel_length`` between its bottom and top edges)
    has its top edge on the rail of :func:`garage_rail_point` at arc length ``q`` and
    its bottom edge on the vertical line y = 0. It rises straight first, then tilts
    about its bottom edge's x axis while rising: a 1-DOF motion that is neither a
    translation nor a rotation about a fixed axis. Needs the top's y < ``panel_length``.
    """
    top = garage_rail_point(q, panel_length, straight, radius)
    ty = np.minimum(top[:, 0], panel_length * (1.0 - 1e-9))
    tilt = np.arcsin(ty / panel_length)  # the panel's up vector becomes (0, sin, cos)
    z_bottom = top[:, 1] - np.sqrt(panel_length**2 - ty**2)
    rot = Rotation.from_rotvec(np.outer(-tilt, [1.0, 0.0, 0.0]))
    t = np.stack([np.zeros_like(z_bottom), np.zeros_like(z_bottom), z_bottom], axis=1)
    return make_transforms(rot.as_matrix().reshape(-1, 3, 3), t)


def four_bar_angles(theta_crank: np.ndarray, ground: np.ndarray, crank: float,
                    coupler: float, rocker: float, branch: float = 1.0
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form loop closure of a planar four-bar linkage.

    Pivots A (crank on the ground) at the origin and D (rocker on the ground) at
    ``ground``; the crank A -> B of length ``crank`` at angle ``theta_crank``, the coupler
    B -> C, the rocker D -> C. C is the intersection of the circles (B, ``coupler``) and
    (D, ``rocker``) on the side ``branch`` (+1: C to the left of the line B -> D).
    Angles are measured in the mechanism's plane from its x axis towards its y axis.

    Parameters
    ----------
    theta_crank : ndarray of shape (n,)
        Crank angles, radians.
    ground : ndarray of shape (2,)
        D - A in the plane, metres.
    crank, coupler, rocker : float
        Link lengths, metres.
    branch : float
        +1 or -1: the assembly mode.

    Returns
    -------
    theta_coupler, theta_rocker : ndarray of shape (n,)
        Absolute angles of B -> C and D -> C, radians.

    Raises
    ------
    ValueError
        Where the loop cannot close (the circles do not meet).
    """
    th = np.asarray(theta_crank, dtype=np.float64).reshape(-1)
    d_pt = np.asarray(ground, dtype=np.float64).reshape(2)
    b = crank * np.stack([np.cos(th), np.sin(th)], axis=1)
    bd = d_pt[None] - b
    dist = np.linalg.norm(bd, axis=1)
    # distance from B along B -> D to the chord through both intersections
    along = (coupler**2 - rocker**2 + dist**2) / (2.0 * dist)
    h2 = coupler**2 - along**2
    if np.any(h2 < -1e-12):
        raise ValueError("four-bar loop cannot close at some crank angles")
    h = np.sqrt(np.maximum(h2, 0.0))
    u = bd / dist[:, None]
    left = np.stack([-u[:, 1], u[:, 0]], axis=1)
    c = b + along[:, None] * u + branch * h[:, None] * left
    bc, dc = c - b, c - d_pt[None]
    return np.arctan2(bc[:, 1], bc[:, 0]), np.arctan2(dc[:, 1], dc[:, 0])
