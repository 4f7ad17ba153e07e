"""The structure as a whole: closed kinematic chains and whole-graph model selection.

A *mechanism* is a connected graph over the parts whose edges are link models: a
spanning tree rooted at the root part places every part, and each further edge (a
*loop link*) closes a loop, constraining the tree's latent values. Its degrees of
freedom are

    d = sum of the links' latent dimensions - rank of the loop-closure Jacobian

(the approach of Sturm, Stachniss and Burgard, JAIR 2011): the closure error of every loop
link (the pose its model gives against the pose the tree gives, a 6-vector in noise
units) is differentiated numerically with respect to all links' latent values at the
observed configurations, each latent scaled by its observed range, and the singular
values above :data:`RANK_TOLERANCE` (a closure error of one noise standard deviation
over the whole range) are counted. A planar four-bar has 4 latents and a closure of
rank 3: d = 1.

Whole-graph score (the seed's Eq. 8 over the graph instead of one link): on held-out
frames, the configuration of the mechanism that best explains every part's observed
pose relative to the root is found (the loop closures enforced in their rank-r
directions, a generalisation of the most likely latent value of Eq. 5), and

    cost = -mean over frames of sum over parts of log p(root_T_part | configuration)
           + (d/2) log n_test + (k/2) log n_train / n_test

with the links' observation noise and outlier term, d the mechanism's DOF and k the
sum of the links' parameter counts. The links are fitted again on the training frames
of each of 2 folds; at most :data:`MAX_TEST_FRAMES` held-out frames (where every part is
seen) are scored per fold.

Search (:func:`select_structure`): from the minimum spanning tree, greedily apply the
move that lowers the cost most, until none does: add a loop link (a non-tree pair whose
best model is parametric, if it lowers the DOF), remove a link (keeping the graph
connected) or replace a non-parametric link by such a pair. Each round has O(parts^2)
moves, each scored at most once a round (lazily: a move's gain in an earlier round
bounds its gain now, and the moves are scored in the order of those bounds until none
can beat the best found), so the search is polynomial in the number of parts. A round's
DOF checks and scores are spread over forked worker processes (the moves never scored
before at once, the others a few at a time), taking the same steps as one process.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from vision_artic.core.candidates import SelectionResult
from vision_artic.core.mechanism import Edge, Mechanism
from vision_artic.core.part_tracks import PartTracks
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.geometry import relative
from vision_artic.learning.forking import ForkedPool, forked_processes
from vision_artic.learning.models import LINK_MODELS
from vision_artic.learning.models.cross_validation import (
    complexity_penalty,
    fit_final,
    make_model,
)
from vision_artic.learning.threads import single_blas_thread

logger = logging.getLogger(__name__)

#: Fewest frames with every part seen for the whole-graph search (else the tree stays).
MIN_COMMON_FRAMES = 20
#: Most held-out frames scored per fold (evenly spaced).
MAX_TEST_FRAMES = 50
#: Folds of the whole-graph cross-validation.
FOLDS = 2
#: Frames at which a move's effect on the DOF is checked before it is scored.
RANK_FRAMES = 30
@dataclass
class GraphScore:
    """Cross-validated whole-graph cost of one mechanism (lower is better).

    Attributes
    ----------
    cost : float
        Mean over folds of -mean log-likelihood + penalty, nats per frame.
    nll, penalty : float
        Its two terms.
    dof : int
        The mechanism's degrees of freedom (at the held-out configurations).
    position_error : float
        Mean over parts and held-out frames of the predicted pose's position error
        relative to the root, metres.
    """

    cost: float
    nll: float
    penalty: float
    dof: int
    position_error: float


@dataclass
class StructureResult:
    """The selected mechanism and the search's record.

    Attributes
    ----------
    edges : list of Edge
        The chosen links (their models fitted on all the pairs' frames).
    dof : int
        Mechanism DOF.
    score : GraphScore or None
        Its whole-graph score; None when the search was skipped.
    tree_score : GraphScore or None
        The minimum spanning tree's score.
    steps : list of str
        The moves applied, in order (``+a-b`` adds, ``-a-b`` removes a link, ``+a-b/-c-d``
        puts a-b in place of c-d).
    """

    edges: list[Edge]
    dof: int
    score: GraphScore | None
    tree_score: GraphScore | None
    steps: list[str] = field(default_factory=list)


class GraphScorer:
    """Scores mechanisms over a fixed set of candidate edges on 2-fold held-out frames.

    Parameters
    ----------
    part_tracks : PartTracks
        The parts' poses; only frames where every part is seen are used.
    candidates : mapping of frozenset to (str, str, str, int)
        For every candidate edge: ``(a, b, type, dof)`` of its model (explaining a_T_b).
    config : SelectionConfig
        Noise, outlier ratio, fitting settings and seed.
    root : str
        The fixed part.
    """

    def __init__(self, part_tracks: PartTracks, candidates: Mapping[frozenset, tuple],
                 config: SelectionConfig, root: str) -> None:
        self.cfg = config
        self.root = root
        self.candidates = dict(candidates)
        ids = list(part_tracks.ids)
        common = part_tracks.frames[ids[0]]
        for p in ids[1:]:
            common = np.intersect1d(common, part_tracks.frames[p])
        self.frames = common
        self.poses = {}
        for p in ids:
            idx = np.searchsorted(part_tracks.frames[p], common)
            self.poses[p] = part_tracks.poses[p][idx]
        rng = np.random.default_rng(config.seed)
        fold_of = rng.permutation(len(common)) % FOLDS
        self.folds = [(np.flatnonzero(fold_of != f), np.flatnonzero(fold_of == f))
                      for f in range(FOLDS)]
        self.proto = make_model("rigid", 0, config)
        self.sigma = (config.sigma_position, config.sigma_orientation)
        self._fits: dict[tuple[frozenset, int], Edge | None] = {}
        self.cache: dict[frozenset, GraphScore] = {}

    @property
    def usable(self) -> bool:
        return len(self.frames) >= MIN_COMMON_FRAMES

    def _edge(self, key: frozenset, fold: int) -> Edge | None:
        if (key, fold) not in self._fits:
            a, b, type_name, dof = self.candidates[key]
            train = self.folds[fold][0]
            T = relative(self.poses[a][train], self.poses[b][train])
            try:
                model, _ = fit_final(type_name, dof, T, self.cfg)
                self._fits[key, fold] = Edge(a, b, model)
            except Exception as exc:  # a failing refit rules the edge out
                logger.info("edge %s-%s: refit failed (%s)", a, b, exc)
                self._fits[key, fold] = None
        return self._fits[key, fold]

    def score(self, keys: frozenset) -> GraphScore:
        """The whole-graph cost of the mechanism made of the edges ``keys``."""
        if keys in self.cache:
            return self.cache[keys]
        costs, nlls, pens, dofs, errs = [], [], [], [], []
        for f, (train, test) in enumerate(self.folds):
            edges = [self._edge(k, f) for k in sorted(keys, key=sorted)]
            if any(e is None for e in edges):
                return GraphScore(math.inf, math.inf, math.inf, -1, math.inf)
            test = test[np.unique(np.linspace(0, len(test) - 1,
                                              min(len(test), MAX_TEST_FRAMES)).astype(int))]
            mech = Mechanism(self.root, edges, sigma=self.sigma,
                             position_only=self.cfg.position_only)
            poses = {p: self.poses[p][test] for p in mech.parts}
            theta0 = mech.initial_configurations(poses)
            rank = mech.constraint_rank(theta0) if mech.loops else 0
            theta, root_T = mech.fit_configurations(poses, rank)
            ll = mech.log_likelihood(theta, root_T, self.proto)
            d = max(0, mech.n_latent - rank)
            k = float(sum(e.model.effective_n_params() for e in edges))
            pen = complexity_penalty(d, k, len(train), len(test))
            nlls.append(-float(np.mean(ll)))
            pens.append(pen)
            costs.append(nlls[-1] + pen)
            dofs.append(d)
            pred = mech.part_poses(theta)
            errs.append(float(np.mean([np.linalg.norm(pred[p][:, :3, 3] - root_T[p][:, :3, 3],
                                                      axis=1).mean()
                                       for p in mech.parts if p != self.root])))
        out = GraphScore(float(np.mean(costs)), float(np.mean(nlls)), float(np.mean(pens)),
                         int(np.median(dofs)), float(np.mean(errs)))
        self.cache[keys] = out
        return out


def _connected(keys: frozenset, parts: list[str]) -> bool:
    G = nx.Graph()
    G.add_nodes_from(parts)
    G.add_edges_from(tuple(k) for k in keys)
    return nx.is_connected(G)


#: The running search's scorer and DOF function, for the forked workers' tasks.
_SEARCH: tuple[GraphScorer, Callable[[frozenset], int]] | None = None
#: Fewest DOF checks or link refits spread over forked workers (each takes a few
#: milliseconds).
MIN_FORKED_TASKS = 8


def _score_task(keys: frozenset) -> tuple[GraphScore, dict]:
    """A forked worker's score of the mechanism ``keys``, with the edge refits it made
    (for the parent's cache)."""
    scorer = _SEARCH[0]
    before = set(scorer._fits)
    sc = scorer.score(keys)
    return sc, {f: e for f, e in scorer._fits.items() if f not in before}


def _fit_task(key_fold: tuple[frozenset, int]) -> Edge | None:
    """A forked worker's refit of one candidate link on one fold's training frames."""
    return _SEARCH[0]._edge(*key_fold)


def _dof_task(keys: frozenset) -> int:
    """A forked worker's DOF of the mechanism ``keys``."""
    return _SEARCH[1](keys)


@single_blas_thread()
def select_structure(part_tracks: PartTracks, G: nx.Graph, tree: list[tuple[str, str]],
                     config: SelectionConfig, root: str, n_jobs: int | None = None
                     ) -> StructureResult:
    """The mechanism of lowest whole-graph cost, searched greedily from the tree.

    Parameters
    ----------
    part_tracks : PartTracks
        The parts' poses.
    G : nx.Graph
        The pairs' graph (:func:`vision_artic.learning.graph.build_graph`): edge
        attributes ``selection`` (SelectionResult) and ``fitted_as`` (the model explains
        ``fitted_as[0]_T_fitted_as[1]``).
    tree : list of (str, str)
        The minimum spanning tree's (parent, child) pairs.
    config : SelectionConfig
        The selection's settings (noise, outlier ratio, seed).
    root : str
        The root part.
    n_jobs : int or None
        Forked worker processes scoring the mechanisms of a round (joblib's meaning,
        -1 = every CPU; None: min(2, CPUs); 1, or where workers are not forked
        (:func:`vision_artic.learning.forking.fork_workers`): in this process). The
        moves never scored before (all of the first round's) are scored over the
        workers at once, the others a few at a time in the order of their bounds; the
        search takes the same steps as in one process (a move's bound is the gain it
        was scored at when the search reached it, as there).

    Returns
    -------
    StructureResult
        Its edges carry the pairs' final models. Moves: add a non-tree pair whose best
        model is parametric and which lowers the mechanism's DOF (checked first at
        :data:`RANK_FRAMES` frames, without scoring), remove a link keeping the graph
        connected, or put such a parametric pair in place of a non-parametric link
        (keeping the graph connected and its DOF at most the same); the best move is
        applied while it lowers the cost. With fewer than
        :data:`MIN_COMMON_FRAMES` frames where every part is seen, the tree is kept.
    """
    def spec(a: str, b: str) -> tuple:
        sel: SelectionResult = G.edges[a, b]["selection"]
        fa, fb = G.edges[a, b]["fitted_as"]
        return (fa, fb, sel.best.type, int(sel.best.dof))

    def final_edges(keys: frozenset) -> list[Edge]:
        out = []
        for k in sorted(keys, key=sorted):
            a, b = tuple(k)
            fa, fb = G.edges[a, b]["fitted_as"]
            out.append(Edge(fa, fb, G.edges[a, b]["selection"].model))
        return out

    def nonparametric(key: frozenset) -> bool:
        best = G.edges[tuple(key)]["selection"].best
        return best is None or LINK_MODELS[best.type].nonparametric

    tree_keys = frozenset(frozenset(e) for e in tree)
    loop_candidates = {frozenset((a, b)) for a, b in G.edges
                       if frozenset((a, b)) not in tree_keys
                       and not nonparametric(frozenset((a, b)))}
    specs = {k: spec(*tuple(k)) for k in tree_keys | loop_candidates}
    scorer = GraphScorer(part_tracks, specs, config, root)
    if not scorer.usable or not loop_candidates:
        why = ("no parametric non-tree pair" if scorer.usable else
               f"only {len(scorer.frames)} frames with every part seen")
        logger.info("structure: the tree is kept (%s)", why)
        edges = final_edges(tree_keys)
        return StructureResult(edges, sum(e.dof for e in edges), None, None)
    current = tree_keys
    best = tree_score = None
    steps = []
    parts = list(part_tracks.ids)
    sample = {p: scorer.poses[p][np.unique(np.linspace(0, len(scorer.frames) - 1,
                                                       RANK_FRAMES).astype(int))]
              for p in parts}
    dof_cache: dict[frozenset, int] = {}
    gains: dict[str, float] = {}

    # each candidate link's latents at the sample, for every DOF check (and worker)
    projected = {e.key: e.model.project(relative(sample[e.a], sample[e.b]))
                 for e in final_edges(frozenset(specs)) if e.dof}

    def rank_dof(keys: frozenset, at: str) -> int:
        mech = Mechanism(at, final_edges(keys), sigma=scorer.sigma,
                         position_only=config.position_only)
        return mech.dof_at(mech.initial_configurations(sample, projected))

    def dof(keys: frozenset) -> int:
        """The mechanism's DOF at the sample frames: a tree's is its links'; a graph with
        one loop loses the rank of that loop's closure alone."""
        if keys not in dof_cache:
            total = sum(G.edges[tuple(k)]["selection"].best.dof for k in keys)
            if len(keys) == len(parts) - 1:
                dof_cache[keys] = total
            elif len(keys) == len(parts):
                loop = frozenset(frozenset(e) for e in nx.find_cycle(nx.Graph(
                    [tuple(k) for k in keys])))
                own = sum(G.edges[tuple(k)]["selection"].best.dof for k in loop)
                dof_cache[keys] = total - own + rank_dof(loop, next(iter(next(iter(loop)))))
            else:
                dof_cache[keys] = rank_dof(keys, root)
        return dof_cache[keys]

    def dofs(pool: ForkedPool, keys: list[frozenset]) -> None:
        """:func:`dof` of every key set, the new ones over the pool's workers."""
        todo = list(dict.fromkeys(k for k in keys if k not in dof_cache))
        if len(todo) < MIN_FORKED_TASKS:
            pool = ForkedPool(1)
        dof_cache.update(zip(todo, pool.map(_dof_task, todo), strict=True))

    def prefetch(pool: ForkedPool, keys: list[frozenset]) -> None:
        """Score the new mechanisms ``keys`` over the pool's workers into the scorer's
        cache, with their edges' refits."""
        todo = [k for k in dict.fromkeys(keys) if k not in scorer.cache]
        if len(todo) < 2 or pool.n <= 1:
            return
        for k, (sc, fits) in zip(todo, pool.map(_score_task, todo), strict=True):
            scorer.cache[k] = sc
            for f, e in fits.items():
                scorer._fits.setdefault(f, e)

    global _SEARCH
    _SEARCH = (scorer, dof)
    pool = ForkedPool(forked_processes(n_jobs))
    try:
        while True:
            # a link that does not lower the mechanism's DOF only adds parameters
            adds = [(current | {k}, f"+{'-'.join(sorted(k))}")
                    for k in loop_candidates | tree_keys if k not in current]
            # a parametric link in place of a non-parametric one of the loop it closes
            swaps = [((current | {k}) - {r}, f"+{'-'.join(sorted(k))}/-{'-'.join(sorted(r))}")
                     for k in loop_candidates if k not in current
                     for r in current if nonparametric(r)
                     and _connected((current | {k}) - {r}, parts)]
            dofs(pool, [current] + [m[0] for m in adds + swaps])
            pool.restart()  # the workers' copies lack these DOFs and the scores to come
            moves = [m for m in adds if dof(m[0]) < dof(current)]
            moves += [(current - {k}, f"-{'-'.join(sorted(k))}") for k in current
                      if len(current) > len(parts) - 1 and _connected(current - {k}, parts)]
            moves += [m for m in swaps if dof(m[0]) <= dof(current)]
            # lazy greedy (Minoux): a move's gain of an earlier round bounds its gain
            # now; moves are scored in the order of those bounds until none can beat the
            # best
            moves.sort(key=lambda m: -gains.get(m[1], math.inf))
            if moves and best is None:
                # the tree's links refitted on each fold's training frames over the
                # workers, then scored here
                todo = [(k, f) for k in sorted(current, key=sorted) for f in range(FOLDS)]
                if len(todo) >= MIN_FORKED_TASKS:
                    scorer._fits.update(zip(todo, pool.map(_fit_task, todo), strict=True))
                    pool.restart()
                best = tree_score = scorer.score(current)
            chosen = None
            for i, (keys, name) in enumerate(moves):
                bound = gains.get(name, math.inf)
                if chosen is not None and bound <= chosen[0]:
                    break
                if keys not in scorer.cache:
                    # the moves scored in any case (never scored: no bound) over the
                    # workers at once; else the next ones the search may reach
                    ahead = [m[0] for m in moves[i:] if m[1] not in gains]
                    if math.isfinite(bound) or len(ahead) < 2:
                        ahead = [m[0] for m in moves[i:i + pool.n]
                                 if chosen is None or gains.get(m[1], math.inf) > chosen[0]]
                    prefetch(pool, ahead)
                sc = scorer.score(keys)
                gains[name] = best.cost - sc.cost
                if chosen is None or gains[name] > chosen[0]:
                    chosen = (gains[name], keys, name, sc)
            pool.restart()
            if chosen is None or not chosen[0] > 0:
                break
            _, keys, name, sc = chosen
            logger.info("structure: %s lowers the cost %.3f -> %.3f (dof %d)", name,
                        best.cost, sc.cost, sc.dof)
            current, best = keys, sc
            steps.append(name)
    finally:
        pool.restart()
        _SEARCH = None
    edges = final_edges(current)
    if best is None:
        logger.info("structure: the tree is kept (no link would lower the DOF)")
        return StructureResult(edges, dof(current), None, None)
    return StructureResult(edges, best.dof, best, tree_score, steps)
