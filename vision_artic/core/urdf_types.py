"""URDF joints, links and robots as data: what a link-model family says it is written
as (:meth:`vision_artic.core.link_model.LinkModel.urdf_joints`), what
:mod:`vision_artic.export` builds and :mod:`vision_artic.io.urdf` writes."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class UrdfJoint:
    """One URDF joint.

    Attributes
    ----------
    name, type, parent, child : str
        ``type`` one of fixed, revolute, continuous, prismatic, planar.
    origin : ndarray of shape (4, 4)
        ``parent_T_joint``: the joint frame in the parent link's frame (metres); the
        child link's frame is the joint frame moved by the joint value.
    axis : ndarray of shape (3,) or None
        Unit axis in the joint frame (rotation / sliding direction / plane normal).
    limits : (float, float) or None
        Lower and upper joint value (radians or metres).
    source : LinkModel or PlanarJoint or None
        The model whose ``project`` maps ``parent_T_child`` poses of the link to this
        joint's value (the link's own model when exported as such, the fitted
        approximation otherwise); None for fixed joints.
    note : str or None
        Why the joint is what it is, when it is not the link's own type.
    mimic : (str, float, float) or None
        ``(joint, multiplier, offset)``: this joint's value is ``multiplier`` times the
        named joint's plus ``offset`` (URDF ``<mimic>``; a screw's advance, metres per
        radian).
    latent_index : int
        Which latent dimension of ``source`` is this joint's value (a 3-DOF ball joint
        written as three revolute joints).
    """

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray | None = None
    limits: tuple[float, float] | None = None
    source: Any = None
    note: str | None = None
    mimic: tuple[str, float, float] | None = None
    latent_index: int = 0


@dataclass(frozen=True)
class UrdfLink:
    """One URDF link.

    Attributes
    ----------
    name : str
        A part id, or ``<child>_hinge`` for a revolute joint's frame link.
    box_center, box_size : ndarray of shape (3,) or None
        The visual box, axis-aligned in the link frame (metres); None for a frame link
        (no visual, no inertia).
    """

    name: str
    box_center: np.ndarray | None = None
    box_size: np.ndarray | None = None


@dataclass
class UrdfModel:
    """Links and joints of one URDF robot, parents before children; ``notes``: every
    approximation or omission, one line each (each also logged as a warning)."""

    name: str
    links: list[UrdfLink]
    joints: list[UrdfJoint]
    notes: list[str] = field(default_factory=list)
    source: str = ""
