"""The learned model in a recording: each link drawn in its parent part's frame, the
candidate graph and the chosen tree, the candidates' costs over the models (growth steps)
and the markdown summary (paths: see :mod:`vision_artic.recording.schema`).

A loop link (closing a closed chain) is drawn in :data:`LOOP_COLOUR` instead of the
tree's colours (its path, axis and label, the label saying ``loop``), and the chosen
graph shows it as an undirected magenta edge."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import rerun as rr

from vision_artic.core.model import KinematicModel, Link
from vision_artic.core.part_tracks import PartTracks
from vision_artic.io.model_file import model_to_dict
from vision_artic.learning.models import LINK_MODELS
from vision_artic.recording import schema
from vision_artic.recording.stream import Clock
from vision_artic.recording.style import ghost_axis_length, part_colours, part_label
from vision_artic.recording.uncertainty import log_uncertainty
from vision_artic.report import model_markdown

#: Samples of a 1-DOF link's path (its child origin over the latent range).
PATH_SAMPLES = 64
#: Colour of a loop link's drawings (RGB).
LOOP_COLOUR = [230, 40, 200]


def link_drawings(link: Link, observed: np.ndarray | None = None) -> dict[str, Any]:
    """The 3D drawings of one link in its parent part's frame, the same for every model.

    Ghost poses are the model's ``forward`` over the latent grid of its range
    (:meth:`Link.sample_grid`). A 1-DOF link adds its ``path``: the child origin over the
    latent range (a hinge's arc, a slide's stroke, a screw's helix, an LLE/GP curve).
    The family adds what its :meth:`LinkModel.drawing` gives: an ``axis`` arrow (a
    hinge's or a screw's line, a slide's direction), a ``centre`` point (a ball joint).

    Parameters
    ----------
    link : Link
        A link of a KinematicModel.
    observed : ndarray of shape (n, 4, 4), optional
        Observed ``parent_T_child``, used to place the axis when the model gives no poses.

    Returns
    -------
    dict of str to rerun archetype
        Keys among ``ghosts``, ``ghost_origins``, ``path``, ``axis``, ``centre``,
        ``label``.
    """
    out: dict[str, Any] = {}
    q, S = link.sample_grid()
    ref = None
    if len(S):
        order = np.argsort(q[:, 0]) if q.shape[1] else np.arange(len(S))
        S = S[order]
        ref = S[:, :3, 3]
        length = ghost_axis_length(ref)  # scaled to the link, so a door's fan reads
        axes = []
        for T in S:
            o = T[:3, 3]
            axes += [np.stack([o, o + length * T[:3, j]]) for j in range(3)]
        rgb = np.tile(np.array([[255, 80, 80, 170], [80, 230, 80, 170], [90, 150, 255, 170]],
                               dtype=np.uint8), (len(S), 1))
        out["ghosts"] = rr.LineStrips3D(axes, colors=rgb, radii=-1.5)
        out["ghost_origins"] = rr.Points3D(ref, colors=[220, 220, 220, 200], radii=-2.5)
    if link.dof == 1:
        (lo, hi), = link.latent_range
        path = link.model.forward(np.linspace(lo, hi, PATH_SAMPLES)[:, None])[:, :3, 3]
        out["path"] = rr.LineStrips3D([path], colors=LOOP_COLOUR if link.loop else [255, 200, 0],
                                      radii=-2.0)
        ref = path
    if ref is None and observed is not None and len(observed):
        ref = observed[:, :3, 3]
    anchor = np.mean(ref, axis=0) if ref is not None else np.zeros(3)
    drawn = link.model.drawing(ref)
    if "axis" in drawn:
        origin, vector = drawn["axis"]
        out["axis"] = rr.Arrows3D(origins=[origin], vectors=[vector],
                                  colors=LOOP_COLOUR if link.loop else [0, 160, 255],
                                  radii=-1.5)
    if "centre" in drawn:
        out["centre"] = rr.Points3D([drawn["centre"]],
                                    colors=LOOP_COLOUR if link.loop else [0, 160, 255],
                                    radii=-6.0)
    anchor = drawn.get("anchor", anchor)
    kind = f"{link.type}, loop" if link.loop else link.type
    out["label"] = rr.Points3D([anchor], labels=[f"{link.name}: {kind}"],
                               colors=LOOP_COLOUR if link.loop else [255, 255, 255],
                               radii=-1.0)
    return out


def _graph_positions(ids: list[str]) -> dict[str, np.ndarray]:
    n = max(len(ids), 1)
    ang = np.pi / 2 - 2 * np.pi * np.arange(n) / n
    return {pid: 120.0 * np.array([np.cos(ang[i]), -np.sin(ang[i])])
            for i, pid in enumerate(ids)}


def _fmt_cost(c: float | None) -> str:
    return f"{c:.3g}" if c is not None and np.isfinite(c) else "?"


def log_graph(rec: rr.RecordingStream, model: KinematicModel) -> None:
    """Candidate-link graph and chosen tree (at the current time of ``rec``), with a
    closed chain's loop links in the chosen graph (magenta midpoints, labelled ``loop``).

    Without ``model.pairs`` the chosen links stand in for the candidate pairs.
    """
    ids = list(model.parts)
    pos = _graph_positions(ids)
    labels = [part_label(pid, model.markers.get(pid), model.names) for pid in ids]
    colours = part_colours(ids, model.markers)
    tree = [(lk.parent, lk.child, f"loop {lk.type}" if lk.loop else lk.type, lk.cost)
            for lk in model.links]
    candidates = ([(p.a, p.b, p.best.type if p.best else None,
                    p.best.cost if p.best else None) for p in model.pairs]
                  if model.pairs else tree)
    for path, items, directed in ((schema.GRAPH_CANDIDATES, candidates, False),
                                  (schema.GRAPH_TREE, tree, True)):
        node_ids, node_pos, node_lab, radii, colors = list(ids), [pos[i] for i in ids], \
            list(labels), [12.0] * len(ids), [colours[i] for i in ids]
        edges = []
        for a, b, best, cost in items:
            mid = f"{a}-{b}"
            node_ids.append(mid)
            node_pos.append(0.5 * (pos[a] + pos[b]))
            node_lab.append(f"{best} ({_fmt_cost(cost)})")
            radii.append(3.0)
            # grey reads on dark and light themes; a loop link's midpoint in its colour
            colors.append([*LOOP_COLOUR, 255] if best and best.startswith("loop ")
                          else [128, 128, 128, 255])
            edges += [(a, mid), (mid, b)]
        rec.log(path,
                rr.GraphNodes(node_ids, positions=node_pos, labels=node_lab, radii=radii,
                              colors=colors, show_labels=True),
                rr.GraphEdges(edges, graph_type="directed" if directed else "undirected"))


def _cost_colour(kind: str) -> list[int]:
    """RGBA colour of a candidate kind of :func:`_candidate_name` (its family's
    :meth:`LinkModel.cost_colour`; grey for an unknown family)."""
    for t, cls in LINK_MODELS.items():
        if kind == t:
            return cls.cost_colour(cls.dofs[0])
        if kind.startswith(f"{t}_") and kind.endswith("d") and kind[len(t) + 1:-1].isdigit():
            return cls.cost_colour(int(kind[len(t) + 1:-1]))
    return [200, 200, 200, 255]


def _candidate_name(type_name: str, dof: int) -> str:
    """``rigid``, ``prismatic``, ``rotational``, ``lle_gp_1d``, ``lle_gp_2d``...: a family
    offering several latent dimensions gets the dimension in the name."""
    cls = LINK_MODELS.get(type_name)
    return f"{type_name}_{int(dof)}d" if cls is None or len(cls.dofs) > 1 else type_name


def log_model(rec: rr.RecordingStream, model: KinematicModel, parts: PartTracks | None, *,
              frame: int, clock: Clock, previous: dict[str, str] | None = None,
              title: str = "Kinematic model") -> dict[str, str]:
    """Log one model at ``frame``: summary, graph, link drawings and candidate costs.

    Link drawings of ``previous`` links absent from this model are cleared. Returns the
    parent part of each link of this model, by link name.
    """
    clock.set(rec, frame)
    rec.log(schema.SUMMARY, rr.TextDocument(model_markdown(model, title=title),
                                       media_type=rr.MediaType.MARKDOWN))
    log_graph(rec, model)
    parents = {}
    for lk in model.links:
        parents[lk.name] = lk.parent
        observed = None
        if parts is not None and lk.parent in parts.frames and lk.child in parts.frames:
            _, observed = parts.pair(lk.parent, lk.child)
        base = schema.link_model_path(lk.name)
        rec.log(base, rr.Clear(recursive=True))
        for key, arch in link_drawings(lk, observed).items():
            rec.log(f"{base}/{key}", arch)
        log_uncertainty(rec, lk)
        costs = {_candidate_name(c.type, c.dof): c.cost for c in lk.candidates}
        costs.setdefault(_candidate_name(lk.type, lk.dof), lk.cost)
        for kind, cost in costs.items():
            if np.isfinite(cost):
                rec.log(schema.cost_path(lk.name, kind), rr.Scalars([float(cost)]))
    for gone in sorted(set(previous or {}) - set(parents)):
        rec.log(schema.link_model_path(gone), rr.Clear(recursive=True))
    rec.reset_time()
    return parents


def _log_link_frames(rec: rr.RecordingStream, parents: dict[str, str],
                     parts: PartTracks | None, clock: Clock) -> None:
    """Place each link's drawings with its parent's pose ``cam_T_parent`` over time
    (``parents``: the parent part of each link, by link name)."""
    for name, parent in sorted(parents.items()):
        if parts is None or parent not in parts.frames or len(parts.frames[parent]) == 0:
            continue
        f, T = parts.frames[parent], parts.poses[parent]
        rec.send_columns(schema.link_path(name), indexes=clock.indexes(f),
                         columns=rr.Transform3D.columns(translation=T[:, :3, 3],
                                                        mat3x3=T[:, :3, :3]))


def log_models(rec: rr.RecordingStream, model: KinematicModel, parts: PartTracks | None, *,
               clock: Clock, growth: list[tuple[int, KinematicModel]] | None = None,
               last_frame: int = 0) -> None:
    """The growth models at their frames, then the final ``model`` (static JSON too)."""
    previous: dict[str, str] = {}
    everything: dict[str, str] = {}
    steps = sorted(((int(f), m) for f, m in (growth or [])), key=lambda s: s[0])
    for f, m in steps:
        previous = log_model(rec, m, parts, frame=f, clock=clock, previous=previous,
                             title=f"Kinematic model (frames 0-{f})")
        everything.update(previous)
    # the final model at the last frame (logged after a growth model at that frame, so
    # it is the one a latest-at query sees); without growth at frame 0, seen throughout
    final_frame = max([last_frame] + [f for f, _ in steps]) if steps else 0
    if not steps or steps[-1][1] is not model:
        previous = log_model(rec, model, parts, frame=final_frame, clock=clock,
                             previous=previous)
        everything.update(previous)
    _log_link_frames(rec, everything, parts, clock)
    rec.log(schema.MODEL, rr.DynamicArchetype(schema.MODEL_ARCHETYPE, components={
        schema.MODEL_JSON: [json.dumps(model_to_dict(model), sort_keys=True)]}), static=True)
    for name, kinds in sorted(_cost_paths(model, steps).items()):
        for kind in sorted(kinds):
            # one fixed colour per model kind; points too, so that a cost logged at a
            # single frame is visible
            rgba = _cost_colour(kind)
            rec.log(schema.cost_path(name, kind), rr.SeriesLines(names=[kind], colors=[rgba]),
                    rr.SeriesPoints(names=[kind], colors=[rgba], marker_sizes=[3.0]),
                    static=True)


def _cost_paths(model: KinematicModel, steps: list[tuple[int, KinematicModel]]
                ) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for m in [model] + [s[1] for s in steps]:
        for lk in m.links:
            kinds = out.setdefault(lk.name, set())
            # the names the costs are logged under (lle_gp_1d, lle_gp_2d, not lle_gp)
            kinds.add(_candidate_name(lk.type, lk.dof))
            kinds |= {_candidate_name(c.type, c.dof) for c in lk.candidates}
    return out
