"""Learn a kinematic model from part pose tracks (Sturm et al. 2009, III).

Four steps:

1. :func:`~vision_artic.learning.pairs.score_pairs`: every pair of parts (i, j), i
   before j, seen together in at least ``min_common_frames`` frames goes through the
   model selection of
   :mod:`vision_artic.learning.models.selection` on its relative poses Δ_ij = ``i_T_j``
   (candidates, repeated K-fold cross-validation, the cost of Eq. 8).
2. :func:`choose_tree`: the pairs form a graph weighted by the best model's cost (plus
   the Occam term of Eq. 2); its minimum spanning tree rooted at ``p0`` (at ``camera``
   for a static camera, see :meth:`PartTracks.with_static_camera`) is the kinematic
   structure (:mod:`vision_artic.core.model`).
3. :func:`vision_artic.learning.structure.select_structure` (``structure="graph"``,
   the default): from that tree, loop-closing links are added, links removed or
   replaced while the whole graph's cost (every part's pose predicted from the
   mechanism's latent values on held-out frames, plus Eq. 8's penalty on the mechanism's
   DOF) falls; a closed chain keeps its loop links and its DOF, an open one its tree.
4. :func:`orient_links`: where the tree runs j -> i against the direction a pair was
   fitted in, the selected model type is fitted again on ``j_T_i`` (and cross-validated
   again for its held-out error), so every link's parameters are in its parent part's
   frame; loop links keep the direction their pair was fitted in (:func:`loop_links`).
"""

from __future__ import annotations

import dataclasses
import logging
import multiprocessing as mp
import sys
from concurrent.futures import ProcessPoolExecutor

import networkx as nx
import numpy as np

from vision_artic.core.candidates import SelectionResult
from vision_artic.core.learn_config import LearnConfig, UncertaintyConfig
from vision_artic.core.model import KinematicModel, Link, PairResult
from vision_artic.core.part_tracks import CAMERA_PART, PartTracks
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError
from vision_artic.learning.forking import fork_workers
from vision_artic.learning.graph import build_graph, spanning_tree
from vision_artic.learning.models.cross_validation import cross_validate, fit_final
from vision_artic.learning.pairs import auto_n_jobs, candidate_pairs, score_pairs
from vision_artic.learning.structure import select_structure
from vision_artic.learning.threads import single_blas_thread
from vision_artic.learning.uncertainty import (
    annotate_link,
    camera_poses_of,
    link_uncertainty,
)

logger = logging.getLogger(__name__)

def learn(part_tracks: PartTracks, config: LearnConfig | None = None) -> KinematicModel:
    """Learn the kinematic model of the parts in ``part_tracks``.

    Parameters
    ----------
    part_tracks : PartTracks
        Per-part poses ``fixed_T_part`` in one fixed frame.
    config : LearnConfig, optional
        Validated here (:meth:`LearnConfig.validate`).

    Returns
    -------
    KinematicModel
        Root ``camera`` when ``part_tracks`` has that part (a static camera), else ``p0``
        (the lowest part id); links parent -> child; parts named as in ``part_tracks``.

    Raises
    ------
    VisionArticError
        A bad setting; fewer than two parts; two parts sharing too few frames; parts
        not connected to the others by any pair with enough common frames.
    """
    config = config or LearnConfig()
    config.validate()
    part_tracks.check_learnable()
    cfg = config.selection
    if part_tracks.position_only and not cfg.position_only:
        cfg = dataclasses.replace(cfg, position_only=True)
    need = config.needed_frames()
    ids = list(part_tracks.ids)
    pairs = candidate_pairs(part_tracks, need)
    show = sys.stderr.isatty() if config.progress is None else config.progress
    results = score_pairs(pairs, cfg, n_jobs=config.n_jobs, progress=show)
    root = CAMERA_PART if part_tracks.has_static_camera else ids[0]
    try:
        G, tree = choose_tree(ids, results, cfg, root=root)
    except VisionArticError as exc:
        hint = "" if len(ids) == 2 else f" (at least {need} common frames per pair)"
        raise VisionArticError(f"{part_tracks.source}: {exc}{hint}") from None
    dof, loops = None, []
    if config.structure == "graph":
        found = select_structure(part_tracks, G, tree, cfg, root, n_jobs=config.n_jobs)
        dof = found.dof
        keys = {e.key for e in found.edges}
        if keys != {frozenset(e) for e in tree}:
            # the found graph's own minimum spanning tree; the other links close loops
            tree = spanning_tree(G.edge_subgraph(tuple(k) for k in keys), root)
            in_tree = {frozenset(e) for e in tree}
            loops = sorted(G.edges[tuple(k)]["fitted_as"] for k in keys - in_tree)
    links = orient_links(tree, G, part_tracks, cfg) + loop_links(loops, G, cfg)
    annotate_links(links, dataclasses.replace(config.uncertainty, seed=cfg.seed),
                   n_jobs=config.n_jobs, parts=part_tracks)
    settings = cfg.to_dict()
    settings.update(min_common_frames=need, structure=config.structure)
    in_tree = {frozenset(e) for e in tree}
    graph = [PairResult(a=a, b=b, best=r.best,
                        tree_weight=G.edges[a, b]["cost"] if G.has_edge(a, b) else None,
                        in_tree=frozenset((a, b)) in in_tree, candidates=list(r.candidates))
             for (a, b), r in results.items()]
    return KinematicModel(parts=ids,
                          markers={p: [int(m) for m in part_tracks.markers[p]] for p in ids},
                          root=root, links=links, settings=settings,
                          source=part_tracks.source, pairs=graph,
                          names={p: n for p, n in part_tracks.names.items() if p in ids},
                          dof=dof)


def _uncertainty_task(model, T: np.ndarray, ucfg: UncertaintyConfig, cam) -> dict | None:
    with single_blas_thread():
        return link_uncertainty(model, T, ucfg, cam)


def annotate_links(links: list[Link], ucfg: UncertaintyConfig, *, n_jobs: int | None = None,
                   parts: PartTracks | None = None) -> None:
    """Each link's ``uncertainty`` and ``margin_se``
    (:func:`vision_artic.learning.uncertainty.annotate_link`; ``parts``: the part tracks
    learned from, for the systematic term of ``ucfg.tracker``); the error bars of several
    links in forked workers where :func:`auto_n_jobs` (on the links and their fit poses)
    says it pays (``n_jobs`` None) or ``n_jobs`` asks for them."""
    if ucfg.n_boot <= 0:
        for lk in links:
            annotate_link(lk, ucfg)
        return
    if n_jobs is None:
        n_jobs = auto_n_jobs(len(links), sum(len(lk.fit_poses) for lk in links))
    if n_jobs == 1 or len(links) < 2 or not fork_workers():
        with single_blas_thread():
            for lk in links:
                annotate_link(lk, ucfg, parts)
        return
    from joblib import effective_n_jobs
    n_workers = max(1, min(len(links), effective_n_jobs(n_jobs)))
    with ProcessPoolExecutor(n_workers, mp_context=mp.get_context("fork")) as pool:
        futures = [pool.submit(_uncertainty_task, lk.model, lk.fit_poses, ucfg,
                               camera_poses_of(lk, ucfg, parts)) for lk in links]
        for lk, fut in zip(links, futures, strict=True):
            annotate_link(lk, UncertaintyConfig(n_boot=0))  # the margin
            lk.uncertainty = fut.result()


def choose_tree(ids: list[str], results: dict[tuple[str, str], SelectionResult],
                cfg: SelectionConfig, root: str | None = None
                ) -> tuple[nx.Graph, list[tuple[str, str]]]:
    """The graph of the scored pairs and its minimum spanning tree rooted at ``root``
    (default ``ids[0]``).

    The tree's edge weights take the Occam factor of Eq. 2 (Laplace approximation, see
    ``LinkModel.log_occam_factor``) of each pair's chosen model when the costs come from
    the maximum approximation: of two links that explain the data equally well (a
    second drawer seen from the body or from the first drawer, whose relative stroke is
    twice as long), the one whose latent action needs the smaller range wins, as it
    does with the Monte Carlo likelihood. The model chosen per pair is unchanged.

    Returns the graph (see :func:`vision_artic.learning.graph.build_graph`) and the
    tree's (parent, child) pairs breadth-first from the root. VisionArticError when the
    parts are not connected (for two parts: no model could be fitted between them).
    """
    occam = {}
    if cfg.likelihood == "max":
        for key, r in results.items():
            if r.best is not None and r.model is not None:
                with np.errstate(all="ignore"):
                    occam[key] = r.model.log_occam_factor()
    G = build_graph(ids, results, occam)
    root = ids[0] if root is None else root
    try:
        tree = spanning_tree(G, root)
    except VisionArticError:
        if len(ids) == 2:
            raise VisionArticError(f"no link model could be fitted between {ids[0]} and "
                                   f"{ids[1]}") from None
        raise
    return G, tree


def orient_links(tree: list[tuple[str, str]], G: nx.Graph, part_tracks: PartTracks,
                 cfg: SelectionConfig) -> list[Link]:
    """The tree's links parent -> child, each model explaining ``parent_T_child``.

    A pair fitted as ``child_T_parent`` has its selected type fitted again on
    ``parent_T_child`` and cross-validated again for its held-out error (the pair's
    error is kept if that fails); its cost and candidates stay the pair's.
    """
    links = []
    for parent, child in tree:
        sel = G.edges[parent, child]["selection"]
        best = sel.best
        if G.edges[parent, child]["fitted_as"] == (parent, child):
            model, used = sel.model, sel.fit_poses
            err = {"position": best.error_position, "orientation": best.error_orientation}
        else:
            _, T = part_tracks.pair(parent, child)
            model, used = fit_final(best.type, best.dof, T, cfg)
            rev = cross_validate(best.type, best.dof, T, cfg)
            err = ({"position": rev.error_position, "orientation": rev.error_orientation}
                   if rev.ok else {"position": best.error_position,
                                   "orientation": best.error_orientation})
        links.append(Link(parent=parent, child=child, model=model, cost=best.cost, error=err,
                          candidates=list(sel.candidates), n=sel.n, fit_poses=used,
                          likelihood=cfg.likelihood))
    return links


def loop_links(loops: list[tuple[str, str]], G: nx.Graph, cfg: SelectionConfig
               ) -> list[Link]:
    """Loop links (``loop`` True) of the pairs ``loops``, each (a, b) as its pair was
    fitted (the model explains ``a_T_b``), with the pair's cost, error and candidates."""
    out = []
    for a, b in loops:
        sel = G.edges[a, b]["selection"]
        best = sel.best
        out.append(Link(parent=a, child=b, model=sel.model, cost=best.cost,
                        error={"position": best.error_position,
                               "orientation": best.error_orientation},
                        candidates=list(sel.candidates), n=sel.n, fit_poses=sel.fit_poses,
                        likelihood=cfg.likelihood, loop=True))
    return out


def learn_tracks(tracks: Tracks, config: LearnConfig | None = None) -> KinematicModel:
    """:func:`learn` with one part per marker (part ``p<k>`` = k-th lowest marker id)."""
    return learn(PartTracks.from_tracks(tracks), config)
