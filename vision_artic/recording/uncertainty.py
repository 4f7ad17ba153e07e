"""A link's error bars in a recording: a cone around its axis, an ellipsoid at its hinge
point (a sphere at a ball's centre), the bars' text beside them, and the type's margin
beside its costs (paths under :func:`~vision_artic.recording.schema.link_model_path` and
:func:`~vision_artic.recording.schema.cost_path`; the bars: MODEL.json's ``uncertainty``
and ``margin_se``, :mod:`vision_artic.learning.uncertainty`)."""

from __future__ import annotations

import math

import numpy as np
import rerun as rr
from scipy.spatial.transform import Rotation

from vision_artic.core.candidates import is_close_call
from vision_artic.core.model import Link
from vision_artic.geometry import perpendicular_basis
from vision_artic.learning.uncertainty_text import format_uncertainty
from vision_artic.recording import schema

#: Colour of the error-bar drawings (RGBA).
BAR_COLOUR = [255, 140, 0, 160]
#: Lines from the apex to the rim of a cone.
CONE_LINES = 12
#: Half-thickness of a hinge line's ellipsoid along the axis, metres.
FLAT_M = 0.002


def _reference(link: Link) -> np.ndarray | None:
    """Child origins the link's drawing is placed by (its path, else its ghost poses)."""
    if link.dof == 1:
        (lo, hi), = link.latent_range
        return link.model.forward(np.linspace(lo, hi, 32)[:, None])[:, :3, 3]
    _, S = link.sample_grid()
    return S[:, :3, 3] if len(S) else None


def cone_strips(apex: np.ndarray, vector: np.ndarray, half_angle: float) -> list[np.ndarray]:
    """Line strips of a double cone about the segment ``apex - vector`` to ``apex +
    vector`` (metres), opening by ``half_angle`` radians: its two rims and the lines
    from the apex to them."""
    length = float(np.linalg.norm(vector))
    a = vector / length
    u, v = perpendicular_basis(a)
    r = length * math.tan(half_angle)
    t = np.linspace(0.0, 2 * math.pi, CONE_LINES + 1)
    ring = r * (np.outer(np.cos(t), u) + np.outer(np.sin(t), v))
    strips = []
    for s in (1.0, -1.0):
        rim = apex + s * vector + ring
        strips.append(rim)
        strips += [np.stack([apex, p]) for p in rim[:-1]]
    return strips


def uncertainty_drawings(link: Link) -> dict[str, object]:
    """The rerun archetypes of a link's error bars, in its parent part's frame, by path
    suffix: ``axis_cone`` (``axis_deg_95`` about the axis the family draws),
    ``hinge_region`` (``center_mm_95``: a disc-like ellipsoid across a hinge or screw
    line, a sphere at a ball's centre), ``bars`` (the bars' text); empty without bars."""
    unc = link.uncertainty or {}
    if not unc:
        return {}
    out: dict[str, object] = {}
    drawn = link.model.drawing(_reference(link))
    text = format_uncertainty(link)
    anchor = None
    if "axis" in drawn and unc.get("axis_deg_95"):
        origin, vector = (np.asarray(x, dtype=np.float64) for x in drawn["axis"])
        half = 0.5 * vector
        apex = origin + half
        out["axis_cone"] = rr.LineStrips3D(
            cone_strips(apex, half, math.radians(unc["axis_deg_95"])), colors=BAR_COLOUR,
            radii=-0.75)
        anchor = apex
    r = unc.get("center_mm_95")
    if r:
        r = r / 1000.0
        params = link.model.params_dict()
        if "axis" in params and "axis" in drawn:
            a = np.asarray(params["axis"], dtype=np.float64)
            c = drawn.get("anchor", anchor if anchor is not None else params["center"])
            u, v = perpendicular_basis(a / np.linalg.norm(a))
            quat = Rotation.from_matrix(np.column_stack([u, v, a / np.linalg.norm(a)])).as_quat()
            out["hinge_region"] = rr.Ellipsoids3D(centers=[c], half_sizes=[[r, r, FLAT_M]],
                                                  quaternions=[rr.Quaternion(xyzw=quat)],
                                                  colors=BAR_COLOUR)
            anchor = np.asarray(c, dtype=np.float64)
        elif "centre" in drawn or "center" in params:
            c = drawn.get("centre", params.get("center"))
            out["hinge_region"] = rr.Ellipsoids3D(centers=[c], half_sizes=[[r, r, r]],
                                                  colors=BAR_COLOUR)
            anchor = np.asarray(c, dtype=np.float64)
    if text and anchor is not None:
        out["bars"] = rr.Points3D([anchor], labels=[text], colors=BAR_COLOUR, radii=-1.0)
    return out


def log_uncertainty(rec: rr.RecordingStream, link: Link) -> None:
    """Log :func:`uncertainty_drawings` under the link's model path and the type margin
    as a text beside its costs (``plots/cost/<link>/margin``), at the current time."""
    base = schema.link_model_path(link.name)
    for key, arch in uncertainty_drawings(link).items():
        rec.log(f"{base}/{key}", arch)
    if link.margin_se is not None:
        close = " (close call)" if is_close_call(link.margin_se) else ""
        rec.log(schema.cost_path(link.name, "margin"),
                rr.TextLog(f"{link.type} by {link.margin_se:.1f} SE over the runner-up{close}",
                           level="WARN" if close else "INFO"))


#: Root of the live guidance's text logs (one entity per link).
GUIDANCE = "guidance"


def log_guidance(rec: rr.RecordingStream, frame: int, t: float,
                 lines: list[tuple[str, str, bool]]) -> None:
    """Log a live model's guidance at ``frame`` (``t`` seconds): per (link name, line,
    confident) a ``TextLog`` at ``guidance/<link>`` (level ``WARN`` until confident)."""
    rec.set_time(schema.FRAME_TIMELINE, sequence=int(frame))
    rec.set_time(schema.TIME_TIMELINE, duration=float(t))
    for name, line, ok in lines:
        rec.log(f"{GUIDANCE}/{name}", rr.TextLog(line, level="INFO" if ok else "WARN"))
