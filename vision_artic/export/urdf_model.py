"""A KinematicModel as URDF links and joints (the data :mod:`vision_artic.io.urdf` writes).

- Links: one per part, named by the part id, its frame the part frame (the part's
  lowest-id marker's frame, as in MODEL.json; ``camera`` for a static camera). Each
  carries a box: the part frame's origin and the point of its hinge axis nearest to it
  (for a part on a revolute joint), padded by :data:`BOX_PAD_M`, at least
  :data:`MIN_BOX_M` (a marker-sized square in the marker plane).
- Joints ``<parent>__<child>``: each family writes its own
  (:meth:`~vision_artic.core.link_model.LinkModel.urdf_joints`): rigid ->
  ``fixed``, prismatic -> ``prismatic``, rotational -> ``revolute``, helical -> a
  revolute and a prismatic joint coupled by ``<mimic>``, spherical -> three revolute
  joints through the centre; a link whose family writes none (LLE/GP) becomes the joint
  :func:`vision_artic.export.approximate.approximate_link` chooses (revolute, prismatic,
  planar, or fixed at the median configuration), with a note.
- URDF turns a revolute joint's child about an axis through the child link's origin,
  and a part frame is rarely on its hinge: the revolute joint ``<parent>__<child>`` ends
  in a frame link ``<child>_hinge`` (origin on the axis, z = the axis, x towards the
  part's origin at q = 0, the model's ``parent_T_hinge``) and a fixed joint
  ``<child>_hinge__<child>`` carries the part (``hinge_T_child``). Frame links between
  a family's joints are named ``<child>_<role>``. A joint exported as such takes the
  MODEL.json latent value (radians, metres), its limits the observed range.
- A link that closes a loop (``Link.loop``) has no place in URDF's tree: it is left out,
  with a note (the URDF then moves the loop's parts independently).

The forward kinematics of the result reproduce the model's ``root_T_part`` for every
configuration of the links written as their own family's joints.
"""

from __future__ import annotations

import dataclasses
import logging
from collections import defaultdict
from collections.abc import Mapping

import numpy as np

from vision_artic.core.model import KinematicModel, Link
from vision_artic.core.urdf_types import UrdfJoint, UrdfLink, UrdfModel
from vision_artic.export.approximate import approximate_link

log = logging.getLogger(__name__)

#: Smallest box side per axis of the part frame (x, y, z), metres.
MIN_BOX_M = np.array([0.05, 0.05, 0.02])
#: Padding of a part's box around its points, metres.
BOX_PAD_M = 0.01


def urdf_model(model: KinematicModel, name: str) -> UrdfModel:
    """The URDF links and joints of ``model`` (see the module docstring); robot ``name``."""
    order, notes = _tree_links(model)
    joints: list[UrdfJoint] = []
    links = [_part_link(model.root, None)]
    for lk in order:
        new = _link_joints(lk)
        joints += new
        notes += [j.note for j in new if j.note]
        frames = [j.child for j in new if j.child != lk.child]
        last = next((j for j in new if j.child == lk.child), None)
        attach = (_attachment(last) if last is not None and last.type == "fixed"
                  and last.parent in frames else None)
        links.append(_part_link(lk.child, attach))
        links += [UrdfLink(f) for f in frames]
    for note in notes:
        log.warning("%s", note)
    return UrdfModel(name, links, joints, notes, model.source)


def urdf_joint_values(model: KinematicModel, q_by_child: Mapping[str, np.ndarray]
                      ) -> dict[str, float]:
    """The URDF configuration ({joint name: value}, radians or metres) of the moving,
    not mimicking, joints :func:`urdf_model` writes, for one configuration of the model:
    ``q_by_child`` maps each tree link's child part to its latent values (dof,) (as
    :meth:`KinematicModel.sample_configurations` gives them, one row). A family's own
    joints take :meth:`LinkModel.urdf_values`; an approximated link's joint
    ``<parent>__<child>`` takes the latent value itself (meaningful where it was
    approximated as revolute or prismatic)."""
    cfg: dict[str, float] = {}
    for lk in _tree_links(model)[0]:
        if not lk.dof:
            continue
        q = np.asarray(q_by_child[lk.child], dtype=np.float64).reshape(1, -1)
        name = f"{lk.parent}__{lk.child}"
        own = lk.model.urdf_joints(name, lk.parent, lk.child)
        if own is None:
            cfg[name] = float(q[0, 0])
            continue
        values = lk.model.urdf_values(q)[0]
        cfg.update({j.name: float(values[j.latent_index]) for j in own
                    if j.type != "fixed" and j.mimic is None})
    return cfg


def _tree_links(model: KinematicModel) -> tuple[list[Link], list[str]]:
    """The links of the tree, breadth-first from the root, and a note per loop link left
    out."""
    children, notes = defaultdict(list), []
    for lk in model.links:
        if lk.loop:
            notes.append(f"{lk.parent}-{lk.child}: {lk.type} link closes a loop; a URDF is "
                         "a tree: left out")
        else:
            children[lk.parent].append(lk)
    order, queue = [], [model.root]
    while queue:
        for lk in children.pop(queue.pop(0), []):
            order.append(lk)
            queue.append(lk.child)
    notes += [f"{lk.parent}-{lk.child}: {lk.type} link not connected to the root "
              f"{model.root}: left out" for lks in children.values() for lk in lks]
    return order, notes


def _link_joints(lk: Link) -> list[UrdfJoint]:
    """The joints of one tree link: those its family writes
    (:meth:`LinkModel.urdf_joints`), else the approximation's."""
    name = f"{lk.parent}__{lk.child}"
    own = lk.model.urdf_joints(name, lk.parent, lk.child)
    if own is not None:
        return own
    a = approximate_link(lk)
    if a.joint_type == "planar":
        return [UrdfJoint(name, "planar", lk.parent, lk.child, a.model.parent_T_joint,
                          axis=a.model.axis, source=a.model, note=a.note)]
    if a.joint_type == "fixed":
        return [UrdfJoint(name, "fixed", lk.parent, lk.child, a.parent_T_child, note=a.note)]
    joints = a.model.urdf_joints(name, lk.parent, lk.child)
    return [dataclasses.replace(joints[0], note=a.note), *joints[1:]]


def _attachment(last: UrdfJoint) -> np.ndarray:
    """The point of the z axis of a frame link nearest to its part's origin, in the part
    frame (metres), from the fixed joint ``last`` carrying the part (a hinge's axis)."""
    frame_T_child = last.origin
    child_T_frame = np.linalg.inv(frame_T_child)
    return child_T_frame[:3, :3] @ np.array([0.0, 0.0, frame_T_child[2, 3]]) + child_T_frame[:3, 3]


def _part_link(part: str, attachment: np.ndarray | None) -> UrdfLink:
    points = np.zeros((1, 3)) if attachment is None else np.vstack([np.zeros(3), attachment])
    lo, hi = points.min(axis=0), points.max(axis=0)
    return UrdfLink(part, (lo + hi) / 2, np.maximum(hi - lo + 2 * BOX_PAD_M, MIN_BOX_M))
