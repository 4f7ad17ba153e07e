"""Text reports of models, evaluations and recordings: the one module that formats them.

- :func:`links_table`: the chosen links of a KinematicModel, one line each (``learn``,
  ``process``);
- :func:`model_markdown`: a markdown summary of a KinematicModel (the recording's
  ``summary`` document);
- :func:`evaluation_table`: the rows of :func:`vision_artic.learning.evaluate.evaluate`
  (``evaluate``);
- :func:`recording_text`: the dict of
  :func:`vision_artic.recording.reader.read_recording_summary` (``inspect``).

Lengths are shown in millimetres, angles in degrees, costs as Eq. 8's nats per
held-out observation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vision_artic.learning.kinematics import KinematicModel, Link
from vision_artic.learning.models.selection import CandidateResult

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


# --------------------------------------------------------------------------- models

#: What the reports show for the markers of a part without any (the fixed frame).
_FIXED_FRAME = "none (the fixed frame)"


def links_table(model: KinematicModel) -> str:
    """A short text table of the chosen links (one line each; a loop link's type is
    marked ``(loop)``), then the mechanism's DOF when the model has loops."""
    lines = [f"{'parent':<7} {'child':<7} {'type':<11} {'dof':>3} {'n':>6} {'cost':>9} "
             f"{'pos err [mm]':>12} {'rot err [deg]':>13}  runner-up"]
    for r in map(link_row, model.links):
        ru = r.runner_up
        ru_text = f"{ru.type}/{ru.dof} ({ru.cost:.2f})" if ru is not None else ""
        cost = math.nan if r.cost is None else r.cost
        ep = math.nan if r.position_error_mm is None else r.position_error_mm
        eo = math.nan if r.orientation_error_deg is None else r.orientation_error_deg
        kind = f"{r.type} (loop)" if r.loop else r.type
        lines.append(f"{r.parent:<7} {r.child:<7} {kind:<11} {r.dof:>3} {r.n:>6} "
                     f"{cost:>9.3f} {ep:>12.2f} {eo:>13.2f}  {ru_text}")
    if model.loop_links:
        lines.append(f"closed chain: {len(model.loop_links)} loop link(s), mechanism DOF "
                     f"{model.dof}")
    return "\n".join(lines)


def model_markdown(model: KinematicModel, *, title: str = "Kinematic model") -> str:
    """A markdown summary: parts (their names when any has one; a part without markers is
    the fixed frame, e.g. a static camera), links (loop links marked), the mechanism's
    DOF, candidate costs and axes."""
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
    lines += ["", "| link | type | dof | range | cost | pos. err (mm) | orient. err (deg) |",
              "|---|---|---|---|---|---|---|"]
    for r in rows:
        rng = "; ".join(f"[{lo:.3g}, {hi:.3g}]" for lo, hi in r.range)
        kind = f"{r.type} (loop)" if r.loop else r.type
        lines.append(f"| {r.name} | {kind} | {r.dof} | {rng or '-'} | {_cost(r.cost)} "
                     f"| {_fixed(r.position_error_mm)} | {_fixed(r.orientation_error_deg)} |")
    cand_lines = [f"- **{r.name}**: " + ", ".join(f"{c.type} {_cost(c.cost)}"
                                                  for c in r.candidates)
                  for r in rows if r.candidates]
    if cand_lines:
        lines += ["", "## Candidate costs (lower is better)", "", *cand_lines]
    for r in rows:
        if r.params:
            txt = ", ".join(f"{k} = {np.round(np.asarray(v), 4).tolist()}"
                            for k, v in r.params.items())
            lines.append(f"- {r.name} params (parent frame): {txt}")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- evaluation


def evaluation_table(rows: list[dict]) -> str:
    """Text table of :func:`vision_artic.learning.evaluate.evaluate` rows (millimetres
    and degrees)."""
    lines = [f"{'parent':<7} {'child':<7} {'type':<11} {'n':>6} {'pos err [mm]':>12} "
             f"{'rot err [deg]':>13} {'pos max [mm]':>12} {'rot max [deg]':>13}"]
    for r in rows:
        pe, pm = (_fixed(_scaled(r[k], MM_PER_M)) for k in ("position_error",
                                                            "position_error_max"))
        oe, om = (_fixed(_scaled(r[k], DEG_PER_RAD)) for k in ("orientation_error",
                                                               "orientation_error_max"))
        lines.append(f"{r['parent']:<7} {r['child']:<7} {r['type']:<11} {r['n']:>6} "
                     f"{pe:>12} {oe:>13} {pm:>12} {om:>13}")
    return "\n".join(lines)


# --------------------------------------------------------------------------- recordings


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
        # the MODEL.json dict stored in the recording, shown as stored
        links = model.get("links") or []
        dof = f", mechanism dof {model['dof']}" if model.get("dof") is not None else ""
        lines.append(f"model: root {model.get('root')}, {len(model.get('parts') or [])} parts, "
                     f"{len(links)} links{dof}")
        for part in model.get("parts") or []:
            name = f" ({part['name']})" if part.get("name") else ""
            markers = ", ".join(map(str, part.get("markers") or [])) or _FIXED_FRAME
            lines.append(f"  part {part.get('id')}{name}: markers {markers}")
        for lk in links:
            loop = ", loop" if lk.get("loop") else ""
            lines.append(f"  {lk['parent']} -> {lk['child']}: {lk.get('type')} "
                         f"(dof {lk.get('dof')}{loop}, range {lk.get('range')})")
    if summary.get("summary"):
        lines += ["summary:", *("  " + s for s in summary["summary"].rstrip().splitlines())]
    return "\n".join(lines)
