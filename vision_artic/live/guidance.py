"""Has the camera seen enough? Per link of a live model: are its error bars within the
targets, and if not, what would help.

A link is confident when each of its 95% error bars (MODEL.json's ``uncertainty``) is
within its target: the axis (``axis_deg_95``) and a rigid or LLE/GP link's orientation
within ``target_axis_deg``, the hinge line or ball centre (``center_mm_95``) and a rigid
or LLE/GP link's position within ``target_position_mm``. A link without error bars is
not. The defaults are what a robot grasping a handle needs: the handle of a door 0.4 m
from its hinge moves some 10 mm off its predicted arc over a quarter turn when the axis
is 1.5° off.

Hints for a link that is not confident: a narrow range seen ("open it further: 25° of
range seen"), a marker of one of its parts often out of view ("a marker of p1 (id 7) is
out of view 40% of the time"), a close call between two types.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from vision_artic.core.candidates import is_close_call
from vision_artic.core.model import KinematicModel, Link
from vision_artic.core.process_config import Targets
from vision_artic.learning.uncertainty_text import format_uncertainty

#: A turn seen below this (degrees) or a slide below this (metres) is worth widening.
NARROW_TURN_DEG = 60.0
NARROW_SLIDE_M = 0.15
#: A marker out of view more than this fraction of the frames is worth a hint.
OUT_OF_VIEW = 0.2

#: Which target each error bar is held to: "axis" (degrees) or "position" (mm).
_TARGET_OF = {"axis_deg_95": "axis", "orientation_deg_95": "axis",
              "center_mm_95": "position", "position_mm_95": "position"}


@dataclass
class LinkVerdict:
    """One link's state: ``confident``, ``bars`` (its error bars, printed), ``hints``."""

    name: str
    type: str
    confident: bool
    bars: str
    hints: list[str] = field(default_factory=list)

    def line(self) -> str:
        """One line to announce."""
        head = f"{self.name} {self.type}"
        if self.confident:
            return f"{head} confident: {self.bars}"
        why = "; ".join(self.hints) or "keep filming"
        return f"{head} not yet ({self.bars or 'no error bars yet'}): {why}"


def link_confident(link: Link, targets: Targets) -> bool:
    """Every error bar of ``link`` the targets cover is within its target; False
    without any."""
    unc = link.uncertainty or {}
    checked = [(v, targets.axis_deg if _TARGET_OF[k] == "axis" else targets.position_mm)
               for k, v in unc.items() if k in _TARGET_OF]
    return bool(checked) and all(v is not None and v <= t for v, t in checked)


def link_hints(link: Link, targets: Targets, seen: Mapping[int, int], n_frames: int,
               markers: Mapping[str, list[int]]) -> list[str]:
    """What would narrow the error bars of a link that is not confident: a wider range,
    markers kept in view, the type's close call; ``seen`` frames per marker id of the
    ``n_frames`` tracked, ``markers`` each part's marker ids."""
    hints = []
    units = link.model.latent_units
    if link.dof == 1 and units:
        lo, hi = link.latent_range[0]
        if units[0] == "rad" and math.degrees(hi - lo) < NARROW_TURN_DEG:
            hints.append(f"open it further: {math.degrees(hi - lo):.0f}° of range seen")
        elif units[0] == "m" and hi - lo < NARROW_SLIDE_M:
            hints.append(f"move it further: {100 * (hi - lo):.0f} cm of travel seen")
    if n_frames > 0:
        worst = None
        for part in (link.parent, link.child):
            for m in markers.get(part, []):
                out = 1.0 - seen.get(int(m), 0) / n_frames
                if out > OUT_OF_VIEW and (worst is None or out > worst[0]):
                    worst = (out, part, int(m))
        if worst is not None:
            hints.append(f"a marker of {worst[1]} (id {worst[2]}) is out of view "
                         f"{worst[0]:.0%} of the time")
    if is_close_call(link.margin_se):
        hints.append(f"its type is a close call ({link.margin_se:.1f} SE): move it through "
                     "its whole range")
    if not hints:
        hints.append("keep filming the same motion")
    return hints


def assess(model: KinematicModel, targets: Targets, seen: Mapping[int, int],
           n_frames: int) -> list[LinkVerdict]:
    """A verdict per link of ``model`` (see :func:`link_confident`, :func:`link_hints`)."""
    out = []
    for lk in model.links:
        ok = link_confident(lk, targets)
        bars = format_uncertainty(lk)
        hints = [] if ok else link_hints(lk, targets, seen, n_frames, model.markers)
        out.append(LinkVerdict(lk.name, lk.type, ok, bars, hints))
    return out


def all_confident(verdicts: list[LinkVerdict]) -> bool:
    """At least one link, every one confident."""
    return bool(verdicts) and all(v.confident for v in verdicts)
