"""Text reports of models, evaluations and recordings: the one module that formats them.

- :func:`model_text`: a KinematicModel in a person's units (``learn``, ``process``,
  ``live``, ``inspect``): each part's markers, the links' table, what each link moves
  (:func:`motion_text`: degrees and millimetres/centimetres from the family's
  ``latent_units``; a family without units, LLE/GP, through its forward poses) and its
  candidates (:func:`candidate_text`; a pruned one says what it could not beat);
- :func:`links_table`: the chosen links of a KinematicModel, one line each;
- :func:`model_markdown`: a markdown summary of a KinematicModel (the recording's
  ``summary`` document);
- :func:`evaluation_table`: the rows of :func:`vision_artic.learning.evaluate.evaluate`
  (``evaluate``), with what each link was seen to move in that recording;
- :func:`recording_text`: the dict of
  :func:`vision_artic.recording.reader.read_recording_summary` (``inspect``).

Lengths are shown in millimetres, angles in degrees, costs as Eq. 8's nats per
held-out observation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vision_artic.core.candidates import CandidateResult
from vision_artic.core.link_model import LinkModel
from vision_artic.core.model import KinematicModel, Link, latent_grid
from vision_artic.learning.evaluate import LinkEvaluation
from vision_artic.learning.models import LINK_MODELS

#: Millimetres per metre and degrees per radian.
MM_PER_M = 1e3
DEG_PER_RAD = 180 / math.pi


def _finite(x: float | None) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def _scaled(x: float | None, scale: float) -> float | None:
    x = _finite(x)
    return None if x is None else x * scale


def _fixed(x: float | None, missing: str = "-") -> str:
    """``x`` with two decimals, ``missing`` when unknown."""
    return missing if x is None else f"{x:.2f}"


def _cost(x: float | None) -> str:
    """A cost to three significant digits, ``?`` when unknown."""
    x = _finite(x)
    return "?" if x is None else f"{x:.3g}"


def ranked_candidates(candidates: list[CandidateResult]) -> list[CandidateResult]:
    """Candidates by rising cost, those without a cost (failed, pruned) last."""
    def key(c: CandidateResult) -> float:
        cost = _finite(c.cost)
        return math.inf if cost is None else cost
    return sorted(candidates, key=key)


@dataclass
class LinkRow:
    """What the reports show of one link (None: unknown)."""

    name: str
    loop: bool  #: the link closes a loop
    parent: str
    child: str
    type: str
    dof: int
    n: int
    cost: float | None
    position_error_mm: float | None
    orientation_error_deg: float | None
    range: list[tuple[float, float]]
    candidates: list[CandidateResult]  #: ranked, see :func:`ranked_candidates`
    runner_up: CandidateResult | None  #: the cheapest scored candidate of another kind
    params: dict[str, list[float]]  #: ``axis`` and ``center`` (parent frame) when present


def link_row(link: Link) -> LinkRow:
    """The report row of one link."""
    ranked = ranked_candidates(link.candidates)
    others = [c for c in ranked if _finite(c.cost) is not None
              and (c.type, c.dof) != (link.type, link.dof)]
    params = link.model.params_dict()
    return LinkRow(
        name=link.name, loop=link.loop, parent=link.parent, child=link.child, type=link.type,
        dof=link.dof,
        n=int(link.n), cost=_finite(link.cost),
        position_error_mm=_scaled(link.error.get("position"), MM_PER_M),
        orientation_error_deg=_scaled(link.error.get("orientation"), DEG_PER_RAD),
        range=[(float(lo), float(hi)) for lo, hi in link.latent_range],
        candidates=ranked, runner_up=others[0] if others else None,
        params={k: np.asarray(v, dtype=np.float64).tolist() for k, v in params.items()
                if k in ("axis", "center")})


# --------------------------------------------------------------------------- a person's units

#: Lengths of at least this are shown in centimetres, shorter ones in millimetres.
CM_FROM_M = 0.1
#: A side of the box around an LLE/GP link's motion shorter than this fraction of the
#: longest is not shown.
MINOR_EXTENT = 0.1


def length_text(x_m: float, like: float | None = None) -> str:
    """A length in metres as ``4.1 mm``, ``41 mm`` or ``41.2 cm`` (centimetres from
    ``CM_FROM_M``); the unit and decimals chosen by ``like`` (default ``x_m``)."""
    ref = abs(x_m if like is None else like)
    if ref >= CM_FROM_M:
        return f"{x_m * 100:.0f} cm" if ref >= 1 else f"{x_m * 100:.1f} cm"
    return f"{x_m * MM_PER_M:.1f} mm" if ref < 0.01 else f"{x_m * MM_PER_M:.0f} mm"


def angle_text(x_rad: float) -> str:
    """An angle in radians as degrees, ``69.8°``."""
    return f"{x_rad * DEG_PER_RAD:.1f}°"


def _span(lo: float, hi: float, unit: str) -> str:
    """``0.0° to 69.8°``, ``0.0 to 41.2 cm``."""
    if unit == "rad":
        return f"{angle_text(lo)} to {angle_text(hi)}"
    like = max(abs(lo), abs(hi))
    return f"{length_text(lo, like).split()[0]} to {length_text(hi, like)}"


def latent_unit(model: LinkModel, i: int) -> str:
    """The unit of latent dimension ``i`` of ``model`` (its family's ``latent_units``;
    one entry holds for every dimension; none: ``""``)."""
    units = type(model).latent_units
    return units[min(i, len(units) - 1)] if units else ""


def motion_extents(points: np.ndarray) -> list[float]:
    """The sides (metres, longest first) of the smallest box around ``points`` (n, 3)
    that lies along their principal directions, its first two sides turned in their
    plane to the smallest area (rotating calipers over the convex hull): a table slid
    over a rectangle 80 cm x 60 cm gives 80 and 60 whichever way it went."""
    from scipy.spatial import ConvexHull, QhullError

    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    p = p - p.mean(axis=0)
    axes = np.linalg.svd(p, full_matrices=False)[2]
    along = p @ axes.T
    ext = list(along.max(axis=0) - along.min(axis=0))
    flat = along[:, :2]
    try:
        hull = flat[ConvexHull(flat).vertices]
    except (QhullError, ValueError):  # collinear or too few points: the box as it is
        return sorted(ext, reverse=True)
    edges = np.roll(hull, -1, axis=0) - hull
    best = None
    for e in edges / np.maximum(np.linalg.norm(edges, axis=1, keepdims=True), 1e-12):
        u = hull @ e
        v = hull @ np.array([-e[1], e[0]])
        w, h = float(np.ptp(u)), float(np.ptp(v))
        if best is None or w * h < best[0] * best[1]:
            best = (w, h)
    return sorted([*best, ext[2]], reverse=True)


def forward_motion_text(model: LinkModel, q: np.ndarray) -> str:
    """What the child does at latent values ``q`` (m, dof) by ``model.forward``: the
    sides of the smallest box around its origin's positions (:func:`motion_extents`,
    ``slides 80 cm x 110 cm``; sides under ``MINOR_EXTENT`` of the longest left out) and
    its largest turn from the mean orientation (``turns ±5.0°``)."""
    from scipy.spatial.transform import Rotation

    T = model.forward(np.asarray(q, dtype=np.float64))
    ext = motion_extents(T[:, :3, 3])
    ext = [e for e in ext if e >= MINOR_EXTENT * max(ext)] if max(ext) > 0 else []
    out = []
    if ext and max(ext) >= 1e-3:
        out.append("slides " + " x ".join(length_text(e) for e in sorted(ext)))
    if not getattr(model, "position_only", False):
        R = Rotation.from_matrix(T[:, :3, :3])
        turn = float(np.max((R * R.mean().inv()).magnitude()))
        if turn >= np.deg2rad(0.5):
            out.append(f"turns ±{angle_text(turn)}")
    return ", ".join(out) or "barely moves"


def motion_text(model: LinkModel, latent_range: np.ndarray | None = None, *,
                latents: np.ndarray | None = None) -> str:
    """What a link moves over a latent range (dof, 2) (default: its observed range), in
    a person's units: ``turns 0.0° to 69.8°``, ``slides 0 to 41.2 cm``, for several
    dimensions joined by ``x``. A family whose latent has no unit (``""`` in its
    ``latent_units``, LLE/GP) is described through its forward poses
    (:func:`forward_motion_text`) at ``latents`` (m, dof), the latent values of the
    observations, else over a grid of the range (whose corners the observations may
    never have reached)."""
    rng = np.asarray(model.latent_range_ if latent_range is None else latent_range,
                     dtype=np.float64).reshape(-1, 2)
    if len(rng) == 0:
        return "fixed"
    units = [latent_unit(model, i) for i in range(len(rng))]
    if "" in units:
        q = latent_grid(rng) if latents is None or len(latents) == 0 else latents
        return forward_motion_text(model, q)
    verbs = {"rad": "turns", "m": "slides"}
    out = []
    for unit in dict.fromkeys(units):
        spans = [_span(lo, hi, unit) for (lo, hi), u in zip(rng, units, strict=True)
                 if u == unit]
        out.append(f"{verbs.get(unit, 'moves')} {' x '.join(spans)}")
    return ", ".join(out)


def link_motion_text(link: Link) -> str:
    """:func:`motion_text` of a link over its observed range; a family without latent
    units at the latent values of the observations it was fitted on."""
    model = link.model
    latents = None
    if link.dof and "" in type(model).latent_units and len(link.fit_poses):
        latents = model.project(link.fit_poses)
    return motion_text(model, latents=latents)


def markers_text(model: KinematicModel, part: str) -> str:
    """``markers 0, 4, 8 (3)`` of a part (all of them), ``no markers (the fixed frame)``
    for a part without any."""
    ms = model.markers.get(part) or []
    if not ms:
        return "no markers (the fixed frame)"
    return f"marker {ms[0]}" if len(ms) == 1 else \
        f"markers {', '.join(map(str, ms))} ({len(ms)})"


def kind_name(type_name: str, dof: int) -> str:
    """``rotational``, or ``lle_gp/2`` for a family offering several latent dimensions."""
    family = LINK_MODELS.get(type_name)
    return type_name if family is not None and len(family.dofs) == 1 else \
        f"{type_name}/{int(dof)}"


def candidate_name(c: CandidateResult) -> str:
    """:func:`kind_name` of a candidate."""
    return kind_name(c.type, c.dof)


def growth_text(steps: list[tuple[int, KinematicModel]]) -> str:
    """The models of growth steps (last frame, model) as one line, repeats counted:
    ``rigid, prismatic x3, lle_gp/2`` (a model of several links: its links' kinds
    joined by ``+``)."""
    kinds = ["+".join(kind_name(lk.type, lk.dof) for lk in m.links) or "-" for _, m in steps]
    out: list[list] = []
    for k in kinds:
        if out and out[-1][0] == k:
            out[-1][1] += 1
        else:
            out.append([k, 1])
    return ", ".join(k if n == 1 else f"{k} x{n}" for k, n in out)


def candidate_text(c: CandidateResult, link: Link | None = None) -> str:
    """One candidate for a report: ``prismatic 4.5``; a pruned one ``lle_gp/2 not fitted:
    cannot beat rotational -8.6`` (the link's chosen model); a failed one with why."""
    name = candidate_name(c)
    if c.pruned:
        if link is not None and _finite(link.cost) is not None:
            return f"{name} not fitted: cannot beat {link.type} {link.cost:.3g}"
        return f"{name} not fitted: its cost is at least {c.bound:.3g}"
    if c.failed:
        return f"{name} failed ({c.failed})"
    return f"{name} {_cost(c.cost)}"


def model_text(model: KinematicModel) -> str:
    """A KinematicModel for a person: each part's markers, the links' table
    (:func:`links_table`), what each link moves (:func:`motion_text`) and its candidates
    (:func:`candidate_text`), cheapest first."""
    labels = {p: f"{p} ({model.names[p]})" if model.names.get(p) else p for p in model.parts}
    width = max(map(len, labels.values()), default=2)
    lines = ["parts:"]
    for p in model.parts:
        lines.append(f"  {labels[p]:<{width}}  {markers_text(model, p)}")
    lines.append(links_table(model))
    for lk in model.links:
        kind = f"{lk.type} (loop)" if lk.loop else lk.type
        lines.append(f"{lk.name} {kind}: {link_motion_text(lk)}")
        if lk.candidates:
            lines.append("  candidates: " + candidates_text(lk))
    return "\n".join(lines)


def candidates_text(link: Link) -> str:
    """A link's candidates on one line, cheapest first: the scored ones with their cost,
    and the failed ones, then the pruned ones together (``not fitted (cannot beat rigid
    -16.3): prismatic, rotational``)."""
    ranked = ranked_candidates(link.candidates)
    groups = [", ".join(candidate_text(c, link) for c in ranked if not c.pruned)]
    pruned = [c for c in ranked if c.pruned]
    if pruned and _finite(link.cost) is not None:
        groups.append(f"not fitted (cannot beat {link.type} {link.cost:.3g}): "
                      + ", ".join(candidate_name(c) for c in pruned))
    elif pruned:
        groups.append(", ".join(candidate_text(c, link) for c in pruned))
    return "; ".join(g for g in groups if g)


# --------------------------------------------------------------------------- models

#: What the reports show for the markers of a part without any (the fixed frame).
_FIXED_FRAME = "none (the fixed frame)"


def links_table(model: KinematicModel) -> str:
    """A short text table of the chosen links (one line each; a loop link's type is
    marked ``(loop)``), then the mechanism's DOF when the model has loops."""
    rows = [link_row(lk) for lk in model.links]
    tw = max([11] + [len(r.type) + (7 if r.loop else 0) for r in rows])
    lines = [f"{'parent':<7} {'child':<7} {'type':<{tw}} {'dof':>3} {'n':>6} {'cost':>9} "
             f"{'pos err [mm]':>12} {'rot err [deg]':>13}  runner-up"]
    for r in rows:
        ru = r.runner_up
        ru_text = f"{kind_name(ru.type, ru.dof)} ({ru.cost:.2f})" if ru is not None else ""
        cost = math.nan if r.cost is None else r.cost
        ep = math.nan if r.position_error_mm is None else r.position_error_mm
        eo = math.nan if r.orientation_error_deg is None else r.orientation_error_deg
        kind = f"{r.type} (loop)" if r.loop else r.type
        lines.append(f"{r.parent:<7} {r.child:<7} {kind:<{tw}} {r.dof:>3} {r.n:>6} "
                     f"{cost:>9.3f} {ep:>12.2f} {eo:>13.2f}  {ru_text}")
    if model.loop_links:
        lines.append(f"closed chain: {len(model.loop_links)} loop link(s), mechanism DOF "
                     f"{model.dof}")
    return "\n".join(lines)


def model_markdown(model: KinematicModel, *, title: str = "Kinematic model") -> str:
    """A markdown summary: parts with all their markers (their names when any has one; a
    part without markers is the fixed frame, e.g. a static camera), links (loop links
    marked) with what each moves (:func:`motion_text`), the mechanism's DOF, candidate
    costs (:func:`candidates_text`) and axes."""
    rows = [link_row(lk) for lk in model.links]
    named = bool(model.names)
    n_loops = sum(r.loop for r in rows)
    loops = (f" ({n_loops} closing {'a loop' if n_loops == 1 else 'loops'})"
             if n_loops else "")
    lines = [f"# {title}", "",
             f"**root** `{model.root}` · {len(model.parts)} parts · {len(rows)} links{loops}"
             f" · **mechanism DOF {model.dof}**", "",
             "| part | name | markers |" if named else "| part | markers |",
             "|---|---|---|" if named else "|---|---|"]
    for p in model.parts:
        markers = ", ".join(str(m) for m in model.markers[p]) or _FIXED_FRAME
        name = f" {model.names.get(p, '-')} |" if named else ""
        lines.append(f"| {p} |{name} {markers} |")
    lines += ["", "| link | type | dof | moves | cost | pos. err (mm) | orient. err (deg) |",
              "|---|---|---|---|---|---|---|"]
    for r, lk in zip(rows, model.links, strict=True):
        kind = f"{r.type} (loop)" if r.loop else r.type
        lines.append(f"| {r.name} | {kind} | {r.dof} | {link_motion_text(lk)} "
                     f"| {_cost(r.cost)} | {_fixed(r.position_error_mm)} "
                     f"| {_fixed(r.orientation_error_deg)} |")
    cand_lines = [f"- **{lk.name}**: {candidates_text(lk)}"
                  for lk in model.links if lk.candidates]
    if cand_lines:
        lines += ["", "## Candidate costs (lower is better)", "", *cand_lines]
    for r in rows:
        if r.params:
            txt = ", ".join(f"{k} = {np.round(np.asarray(v), 4).tolist()}"
                            for k, v in r.params.items())
            lines.append(f"- {r.name} params (parent frame): {txt}")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- evaluation


def evaluation_table(rows: list[LinkEvaluation], model: KinematicModel | None = None
                     ) -> str:
    """Text table of :func:`vision_artic.learning.evaluate.evaluate` rows (millimetres
    and degrees); with the ``model``, then what each link was seen to move in the
    recording (:func:`motion_text` over the latent values the observations took)."""
    lines = [f"{'parent':<7} {'child':<7} {'type':<11} {'n':>6} {'pos err [mm]':>12} "
             f"{'rot err [deg]':>13} {'pos max [mm]':>12} {'rot max [deg]':>13}"]
    for r in rows:
        pe, pm = (_fixed(_scaled(x, MM_PER_M)) for x in (r.position_error,
                                                         r.position_error_max))
        oe, om = (_fixed(_scaled(x, DEG_PER_RAD)) for x in (r.orientation_error,
                                                            r.orientation_error_max))
        lines.append(f"{r.parent:<7} {r.child:<7} {r.type:<11} {r.n:>6} "
                     f"{pe:>12} {oe:>13} {pm:>12} {om:>13}")
    if model is not None:
        for r, lk in zip(rows, model.links, strict=True):
            if lk.dof == 0:
                continue
            seen = "not seen" if r.latent_range is None else \
                motion_text(lk.model, r.latent_range, latents=r.latents)
            lines.append(f"{lk.name} {lk.type}: seen here {seen} (learned: "
                         f"{link_motion_text(lk)})")
    return "\n".join(lines)


# --------------------------------------------------------------------------- recordings


def _stored_model_text(d: dict) -> str:
    """:func:`model_text` of a MODEL.json dict (a recording's copy); its parts and links
    as stored when it cannot be read back as a model."""
    from vision_artic.errors import VisionArticError
    from vision_artic.io.model_file import model_from_dict

    try:
        return model_text(model_from_dict(d, source="the recording's model"))
    except VisionArticError as exc:
        lines = [f"(read as stored: {exc})"]
        for part in d.get("parts") or []:
            markers = ", ".join(map(str, part.get("markers") or [])) or _FIXED_FRAME
            lines.append(f"part {part.get('id')}: markers {markers}")
        for lk in d.get("links") or []:
            lines.append(f"{lk.get('parent')} -> {lk.get('child')}: {lk.get('type')} "
                         f"(dof {lk.get('dof')}, range {lk.get('range')})")
        return "\n".join(lines)


def recording_text(summary: dict) -> str:
    """Human-readable text of
    :func:`vision_artic.recording.reader.read_recording_summary`'s dict."""
    lines = [f"recording {summary['path']}",
             f"  application id: {summary['application_id']}",
             f"  recording id:   {summary['recording_id']}",
             f"  blueprint:      {'yes' if summary['blueprint'] else 'no'}",
             f"  video:          {'yes' if summary['video'] else 'no'}",
             "timelines:"]
    if summary.get("views"):
        lines.insert(-1, "  views:          " + ", ".join(
            f"{v['name']} ({v['kind']} of {v['origin']})" for v in summary["views"]))
    for name, tl in summary["timelines"].items():
        unit = " s" if tl["kind"] != "sequence" else ""
        fmt = (lambda v: f"{v:.6g}") if tl["kind"] != "sequence" else str
        lines.append(f"  {name} ({tl['kind']}): {fmt(tl['min'])} .. {fmt(tl['max'])}{unit}")
    lines.append(f"entities ({len(summary['entities'])}):")
    width = max((len(e["path"]) for e in summary["entities"]), default=10)
    for e in summary["entities"]:
        arch = ", ".join(f"{a} ({n})" for a, n in sorted(e["archetypes"].items()))
        tag = " static" if e["static"] else ""
        lines.append(f"  {e['path']:<{width}}  {e['rows']:>6} rows{tag}  {arch}")
    names = summary.get("marker_names") or {}
    markers = [f"{m} ({names[str(m)]})" if str(m) in names else str(m)
               for m in summary["markers"]]
    lines.append(f"tracks: {summary['n_track_rows']} rows of markers "
                 f"{', '.join(markers) or '-'}")
    model = summary.get("model")
    if model is None:
        lines.append("model: none")
    else:
        # the MODEL.json dict stored in the recording, in a person's units
        links = model.get("links") or []
        dof = f", mechanism dof {model['dof']}" if model.get("dof") is not None else ""
        lines.append(f"model: root {model.get('root')}, {len(model.get('parts') or [])} parts, "
                     f"{len(links)} links{dof}")
        lines += ["  " + s for s in _stored_model_text(model).splitlines()]
    if summary.get("summary"):
        lines += ["summary:", *("  " + s for s in summary["summary"].rstrip().splitlines())]
    return "\n".join(lines)
