"""The URDF joint of a link URDF cannot express (a non-parametric LLE/GP link).

The candidates are fitted, as the learner fits its own, on the observations the link's
model was fitted on (``Link.fit_poses``, stored in MODEL.json under ``fit``): for a
1-DOF link the families that stand for a URDF joint (``urdf_approximation``: revolute
for rotational, prismatic for prismatic), planar for a link of 2 or more DOF. A candidate explains
the link when its mean position error and (with orientations) its mean orientation error
on those observations are each within :data:`EXPLAINS_FACTOR` times the link's own mean
held-out error (MODEL.json's ``error``; the model's own residuals on the observations
when that is missing). The nearest candidate (the smallest such error ratio) is chosen
when it explains the link; otherwise the link becomes a fixed joint at its median
configuration (the model's pose at the per-dimension median latent value of the
observations).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vision_artic.core.link_model import LinkModel
from vision_artic.core.model import Link
from vision_artic.export.planar import PlanarJoint
from vision_artic.learning.models import LINK_MODELS

#: A candidate explains a link when its errors are at most this many times the link's own.
EXPLAINS_FACTOR = 2.0
#: Smallest own error a ratio is taken against (metres or radians): a noise-free link.
_MIN_OWN_ERROR = 1e-6


def _stand_ins(dof: int) -> dict[str, str]:
    """URDF joint type -> the 1-DOF link-model family fitted for it (its
    ``urdf_approximation``), for a link of ``dof`` latent dimensions; planar
    (:class:`PlanarJoint`) for 2 or more."""
    if dof != 1:
        return {"planar": "planar"}
    return {cls.urdf_approximation: t for t, cls in LINK_MODELS.items()
            if cls.urdf_approximation and cls.dofs == (1,)}


@dataclass(frozen=True)
class Approximation:
    """The joint chosen for a link URDF cannot express.

    Attributes
    ----------
    joint_type : {"revolute", "prismatic", "planar", "fixed"}
    model : LinkModel or PlanarJoint or None
        The fitted candidate (``parent_T_child`` poses; its ``project`` gives the joint
        value), None for ``fixed``.
    parent_T_child : ndarray of shape (4, 4) or None
        The median-configuration pose of a ``fixed`` joint, parent frame, metres.
    note : str
        One line saying what was chosen and why (the XML comment and the warning).
    """

    joint_type: str
    model: LinkModel | PlanarJoint | None
    parent_T_child: np.ndarray | None
    note: str


def approximate_link(link: Link) -> Approximation:
    """The nearest URDF joint of ``link`` if it explains the link, else fixed at the
    median configuration (see the module docstring)."""
    T = link.fit_poses
    position_only = bool(link.model.position_only)
    own = _own_errors(link)
    candidates = []
    for joint_type in _stand_ins(link.dof):
        model = _fit(joint_type, link, T)
        err = _mean_errors(model, T, position_only)
        candidates.append((_ratio(err, own), joint_type, model, err))
    ratio, joint_type, model, err = min(candidates, key=lambda c: c[0])
    what = (f"{link.parent}-{link.child}: {link.type} link ({link.dof}-DOF) has no URDF "
            f"joint; the nearest, {joint_type}, has {_describe(err)} on its {len(T)} "
            f"observations against its own {_describe(own)} ({ratio:.2f}x")
    if ratio <= EXPLAINS_FACTOR:
        note = f"{what}, within {EXPLAINS_FACTOR:g}x): exported as {joint_type}"
        if joint_type == "planar":
            c = model.project(T)
            note += (f", observed x {_interval(c[:, 0])} m, y {_interval(c[:, 1])} m, "
                     f"theta {_interval(c[:, 2])} rad")
        return Approximation(joint_type, model, None, note)
    q = np.median(link.model.project(T), axis=0)
    return Approximation("fixed", None, link.model.forward(q[None])[0],
                         f"{what}, over {EXPLAINS_FACTOR:g}x): exported as fixed at the "
                         f"median configuration {_latent(q)}")


def _fit(joint_type: str, link: Link, T: np.ndarray) -> LinkModel | PlanarJoint:
    if joint_type == "planar":
        return PlanarJoint.fit(T)
    m = link.model
    model = LINK_MODELS[_stand_ins(1)[joint_type]](
        sigma_position=m.sigma_position, sigma_orientation=m.sigma_orientation,
        outlier_ratio=m.outlier_ratio, position_only=m.position_only)
    with np.errstate(all="ignore"):
        return model.fit(T)


def _mean_errors(model: LinkModel | PlanarJoint, T: np.ndarray, position_only: bool
                 ) -> tuple[float, float]:
    e_p, e_r = model.errors(T) if isinstance(model, PlanarJoint) else model.residuals(T)
    return float(np.mean(e_p)), (math.nan if position_only else float(np.mean(e_r)))


def _own_errors(link: Link) -> tuple[float, float]:
    """The link's mean held-out error (m, rad); its residuals where MODEL.json has none."""
    stated = [(link.error or {}).get(k) for k in ("position", "orientation")]
    position_only = bool(link.model.position_only)
    if all(s is not None and math.isfinite(s) for s in stated[:1 if position_only else 2]):
        return float(stated[0]), (math.nan if position_only else float(stated[1]))
    return _mean_errors(link.model, link.fit_poses, position_only)


def _ratio(err: tuple[float, float], own: tuple[float, float]) -> float:
    """The larger of the position and the orientation error ratio (NaN terms ignored)."""
    ratios = [e / max(o, _MIN_OWN_ERROR) for e, o in zip(err, own, strict=True)
              if math.isfinite(e) and math.isfinite(o)]
    return max(ratios) if ratios else math.inf


def _describe(err: tuple[float, float]) -> str:
    text = f"{1000 * err[0]:.1f} mm"
    return text if not math.isfinite(err[1]) else f"{text}, {math.degrees(err[1]):.2f} deg"


def _interval(v: np.ndarray) -> str:
    return f"[{np.min(v):.3g}, {np.max(v):.3g}]"


def _latent(q: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.4g}" for v in q) + ")"
