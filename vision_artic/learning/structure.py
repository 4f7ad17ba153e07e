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
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import networkx as nx
import numpy as np
from scipy.linalg import qr

from vision_artic.core.part_tracks import PartTracks
from vision_artic.geometry import invert, relative, rotation_angle, vee_antisym
from vision_artic.learning.forking import ForkedPool, forked_processes
from vision_artic.learning.models import LINK_MODELS, single_blas_thread
from vision_artic.learning.models.base import LinkModel
from vision_artic.learning.models.selection import (
    SelectionConfig,
    SelectionResult,
    complexity_penalty,
    fit_final,
    make_model,
)

logger = logging.getLogger(__name__)

#: A closure direction counts as a constraint when moving the latents over their whole
#: observed range along it changes the closure error by more than this many noise
#: standard deviations.
RANK_TOLERANCE = 1.0
#: Weight of the enforced closure residuals relative to the observations' (noise units).
CLOSURE_WEIGHT = 30.0
#: Fewest frames with every part seen for the whole-graph search (else the tree stays).
MIN_COMMON_FRAMES = 20
#: Most held-out frames scored per fold (evenly spaced).
MAX_TEST_FRAMES = 50
#: Folds of the whole-graph cross-validation.
FOLDS = 2
#: Frames at which a move's effect on the DOF is checked before it is scored.
RANK_FRAMES = 30
#: Finite-difference step of the closure Jacobian, relative to each latent's range.
_FD_STEP = 1e-4
#: Iterations of :func:`batched_levenberg_marquardt` at most.
MAX_ITERATIONS = 30
#: Most rows (frames times finite-difference steps) one call of a residual function
#: evaluates: bounds the stacked arrays (an LLE/GP link's GP mean over 1000 training
#: frames builds one of rows x 1000 x d floats, about 65 MB per latent dimension).
MAX_ROWS = 8192


def _rows_in_chunks(fun, x: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``fun(x, rows)`` evaluated at most :data:`MAX_ROWS` rows at a time."""
    if len(x) <= MAX_ROWS:
        return fun(x, rows)
    return np.vstack([fun(x[s:s + MAX_ROWS], rows[s:s + MAX_ROWS])
                      for s in range(0, len(x), MAX_ROWS)])


def forward_differences(fun, x: np.ndarray, rows: np.ndarray, r: np.ndarray,
                        step: np.ndarray | float) -> np.ndarray:
    """Jacobians (m, R, D) of ``fun`` at the rows x (m, D) of the problems ``rows`` (m,),
    whose residuals are r (m, R): forward differences of ``step`` (scalar or (D,)) per
    column, the D steps of every row evaluated in one call of ``fun``."""
    m, D = x.shape
    if D == 0 or m == 0:
        return np.zeros((m, r.shape[1], D))
    h = np.broadcast_to(np.asarray(step, dtype=np.float64), (D,))
    X = x[None, :, :] + h[:, None, None] * np.eye(D)[:, None, :]  # (D, m, D)
    F = _rows_in_chunks(fun, X.reshape(D * m, D), np.tile(rows, D)).reshape(D, m, -1)
    return np.moveaxis((F - r[None]) / h[:, None, None], 0, -1)


def batched_levenberg_marquardt(fun, x0: np.ndarray, max_iter: int = MAX_ITERATIONS,
                                step: float = 1e-6, tol: float = 1e-9, jac=None
                                ) -> np.ndarray:
    """Minimise ``sum(r[i] ** 2)`` for every row i of x independently.

    The configurations of different frames do not interact, so each frame's small
    problem (a few latents) is solved by its own Levenberg-Marquardt iteration, all
    frames at once: ``fun(x, rows)`` maps the rows x (m, D) of the problems ``rows``
    (m,), indices into the n rows of x0, to their residuals r (m, R); the Jacobian is
    taken by forward differences of ``step`` (:func:`forward_differences`: the D steps
    of all rows still moving in one call); a row stops moving once its cost falls by
    less than ``tol`` relatively. (``scipy.optimize.least_squares`` sees one problem of
    n * D unknowns and solves its block-diagonal system by LSMR, about 5x slower here.)
    ``jac(x, rows, r, step)``, if given, returns those forward differences (m, R, D)
    itself (a caller that knows which residuals each column moves).
    """
    x = np.array(x0, dtype=np.float64)
    n, D = x.shape
    r = _rows_in_chunks(fun, x, np.arange(n))
    cost = np.sum(r * r, axis=1)
    lam = np.full(n, 1e-3)
    active = np.ones(n, dtype=bool)
    for _ in range(max_iter):
        act = np.flatnonzero(active)
        if not len(act):
            break
        J = (forward_differences(fun, x[act], act, r[act], step) if jac is None
             else jac(x[act], act, r[act], step))
        A = np.einsum("nrd,nre->nde", J, J)
        g = np.einsum("nrd,nr->nd", J, r[act])
        damp = lam[act, None] * (np.diagonal(A, axis1=1, axis2=2) + 1e-12)
        A[:, np.arange(D), np.arange(D)] += damp
        dx = -np.linalg.solve(A, g[..., None])[..., 0]
        r_new = _rows_in_chunks(fun, x[act] + dx, act)
        c_new = np.sum(r_new * r_new, axis=1)
        c_old = cost[act]
        better = c_new < c_old
        done = better & (c_old - c_new <= tol * np.maximum(c_old, 1e-30))
        moved = act[better]
        x[moved] += dx[better]
        r[moved], cost[moved] = r_new[better], c_new[better]
        lam[act] = np.where(better, lam[act] * 0.3, lam[act] * 10.0)
        active[act] = ~done & (lam[act] < 1e6) & (np.max(np.abs(dx), axis=1) > 1e-10)
    return x


@dataclass
class Edge:
    """One link of a mechanism: ``model`` explains ``a_T_b``.

    Attributes
    ----------
    a, b : str
        Part ids.
    model : LinkModel
        Fitted link model (parameters in ``a``'s frame).
    """

    a: str
    b: str
    model: LinkModel

    @property
    def key(self) -> frozenset:
        return frozenset((self.a, self.b))

    @property
    def dof(self) -> int:
        return int(self.model.n_dof)

    def pose(self, q: np.ndarray, parent: str) -> np.ndarray:
        """``parent_T_other`` (n, 4, 4) for latent values q (n, dof), ``parent`` one of
        the edge's parts."""
        return self.oriented(self.model.forward(q), parent)

    def oriented(self, a_T_b: np.ndarray, parent: str) -> np.ndarray:
        """The edge's model pose ``a_T_b`` as ``parent_T_other``."""
        return a_T_b if parent == self.a else invert(a_T_b)


class Mechanism:
    """A spanning tree plus loop links over parts, with its closure and DOF.

    Parameters
    ----------
    root : str
        The fixed part.
    edges : sequence of Edge
        Connected over the parts; the tree is their minimum spanning tree by
        ``weights`` (default: in order), the rest are loop links.
    weights : mapping of frozenset to float, optional
        Edge weights for choosing the tree (lower first).
    sigma : (float, float)
        Position (metres) and orientation (radians) noise of the links.
    position_only : bool
        Observations without orientations.

    Attributes
    ----------
    tree : list of (str, str, Edge)
        (parent, child, edge) breadth-first from the root.
    loops : list of Edge
        The loop-closing edges.
    slices : dict of frozenset to slice
        Columns of each edge's latent values in a configuration vector (n, n_latent).
    """

    def __init__(self, root: str, edges: Sequence[Edge],
                 weights: Mapping[frozenset, float] | None = None,
                 sigma: tuple[float, float] = (0.01, 0.05), position_only: bool = False
                 ) -> None:
        self.root = root
        self.edges = list(edges)
        self.sigma = (float(sigma[0]), float(sigma[1]))
        self.position_only = bool(position_only)
        G = nx.Graph()
        G.add_node(root)
        for i, e in enumerate(self.edges):
            w = weights.get(e.key, float(i)) if weights else float(i)
            G.add_edge(e.a, e.b, weight=w, edge=e)
        T = nx.minimum_spanning_tree(G, weight="weight")
        self.parts = sorted(G.nodes)
        self.tree = [(p, c, G.edges[p, c]["edge"])
                     for p, c in nx.bfs_edges(T, root, sort_neighbors=sorted)]
        in_tree = {e.key for _, _, e in self.tree}
        self.loops = [e for e in self.edges if e.key not in in_tree]
        self.slices: dict[frozenset, slice] = {}
        k = 0
        for e in [e for _, _, e in self.tree] + self.loops:
            self.slices[e.key] = slice(k, k + e.dof)
            k += e.dof
        self.n_latent = k
        scale = []
        for e in [e for _, _, e in self.tree] + self.loops:
            rng = np.asarray(getattr(e.model, "latent_range_", np.zeros((e.dof, 2))),
                             dtype=np.float64).reshape(e.dof, 2)
            w = rng[:, 1] - rng[:, 0]
            scale += list(np.where(w > 1e-9, w, 1.0))
        #: (n_latent,) each latent's observed range (radians or metres; 1 if none)
        self.latent_scale = np.asarray(scale, dtype=np.float64)

    # -- kinematics ------------------------------------------------------------------
    def part_poses(self, theta: np.ndarray, parts: set[str] | None = None
                   ) -> dict[str, np.ndarray]:
        """``root_T_part`` (n, 4, 4) of every part (or of ``parts``, which must hold
        each of its parts' parents) for configurations theta (n, n_latent) (through the
        tree; loop links' latents unused)."""
        theta = np.atleast_2d(theta)
        n = len(theta)
        out = {self.root: np.broadcast_to(np.eye(4), (n, 4, 4)).copy()}
        for parent, child, e in self.tree:
            if parts is None or child in parts:
                T = e.model.forward(theta[:, self.slices[e.key]])
                out[child] = out[parent] @ e.oriented(T, parent)
        return out

    def _closure_support(self) -> tuple[set[str], np.ndarray]:
        """The parts whose poses the loop closures read (the loop links' parts and
        their ancestors) and the latents (indices) they depend on: those of the tree
        links to these parts and of the loop links; the others leave the closure
        unchanged, bit for bit."""
        if getattr(self, "_support", None) is None:
            parent_of = {c: (p, e) for p, c, e in self.tree}
            parts, cols = {self.root}, []
            for e in self.loops:
                cols += range(self.n_latent)[self.slices[e.key]]
                for q in (e.a, e.b):
                    while q != self.root and q not in parts:
                        parts.add(q)
                        cols += range(self.n_latent)[self.slices[parent_of[q][1].key]]
                        q = parent_of[q][0]
            self._support = (parts, np.array(sorted(set(cols)), dtype=np.intp))
        return self._support

    def _noise_vec(self, T: np.ndarray) -> np.ndarray:
        """(n, 6) pose errors of transforms T (n, 4, 4) in noise units: translation /
        sigma_p, then sin(angle) * axis / sigma_r (the rotation vector for small angles,
        far cheaper than its logarithm); (n, 3) with positions only."""
        t = T[:, :3, 3] / self.sigma[0]
        if self.position_only:
            return t
        return np.hstack([t, 0.5 * vee_antisym(T[:, :3, :3]) / self.sigma[1]])

    def closure(self, theta: np.ndarray, poses: dict[str, np.ndarray] | None = None
                ) -> np.ndarray:
        """Closure errors (n, 6 * n_loops) in noise units (3 per loop with positions
        only): each loop link's pose against the tree's, in its child's frame."""
        theta = np.atleast_2d(theta)
        if not self.loops:
            return np.zeros((len(theta), 0))
        poses = self.part_poses(theta, self._closure_support()[0]) if poses is None else poses
        out = []
        for e in self.loops:
            via_tree = relative(poses[e.a], poses[e.b])
            via_link = e.model.forward(theta[:, self.slices[e.key]])
            out.append(self._noise_vec(invert(via_link) @ via_tree))
        return np.hstack(out)

    def closure_jacobian(self, theta: np.ndarray) -> np.ndarray:
        """(n, n_closure, n_latent) derivative of :meth:`closure` with respect to the
        range-scaled latents (noise units per whole observed range)."""
        theta = np.atleast_2d(theta)
        rows = np.arange(len(theta))
        cols = self._closure_support()[1]  # the other columns are zero

        def closure_at(x: np.ndarray, r: np.ndarray) -> np.ndarray:
            th = theta[r]
            th[:, cols] = x
            return self.closure(th)

        c = self.closure(theta)
        J = np.zeros((len(theta), c.shape[1], self.n_latent))
        J[:, :, cols] = forward_differences(closure_at, theta[:, cols], rows, c,
                                            _FD_STEP * self.latent_scale[cols])
        return J * self.latent_scale

    def constraint_rank(self, theta: np.ndarray) -> int:
        """Rank of the loop closure at configurations theta (n, n_latent): the median
        over the configurations of the singular values above :data:`RANK_TOLERANCE`."""
        if not self.loops:
            return 0
        s = np.linalg.svd(self.closure_jacobian(theta), compute_uv=False)
        return int(np.median(np.sum(s > RANK_TOLERANCE, axis=1)))

    def dof_at(self, theta: np.ndarray) -> int:
        """Degrees of freedom of the mechanism at configurations theta (n, n_latent)."""
        return max(0, self.n_latent - self.constraint_rank(theta))

    def _bases(self, theta: np.ndarray, rank: int) -> np.ndarray:
        """(n, rank, n_closure): the closure's constrained directions per configuration
        (its Jacobian's leading left singular vectors)."""
        U, _, _ = np.linalg.svd(self.closure_jacobian(theta), full_matrices=False)
        return np.transpose(U[:, :, :rank], (0, 2, 1))

    # -- configurations ----------------------------------------------------------------
    def initial_configurations(self, poses: Mapping[str, np.ndarray],
                               cache: dict[frozenset, np.ndarray] | None = None
                               ) -> np.ndarray:
        """(n, n_latent) each link's most likely latent value for observed part poses
        (``fixed_T_part`` (n, 4, 4) in one fixed frame), independently; ``cache`` keeps
        each link's values by its key, for other mechanisms with that link at the same
        poses."""
        n = len(poses[self.root])
        theta = np.zeros((n, self.n_latent))
        for e in self.edges:
            if e.dof:
                q = None if cache is None else cache.get(e.key)
                if q is None:
                    q = e.model.project(relative(poses[e.a], poses[e.b]))
                    if cache is not None:
                        cache[e.key] = q
                theta[:, self.slices[e.key]] = q
        return theta

    def fit_configurations(self, poses: Mapping[str, np.ndarray], rank: int | None = None
                           ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The configurations (n, n_latent) that best explain observed part poses.

        Every part's pose relative to the root against the prediction, in noise units,
        with the loop closures enforced (weight :data:`CLOSURE_WEIGHT`) along their
        ``rank`` constrained directions (default: :meth:`constraint_rank`), starting
        from :meth:`initial_configurations`. Returns the configurations and the
        observed ``root_T_part`` of every part.
        """
        root_T = {p: relative(poses[self.root], poses[p]) for p in self.parts}
        theta0 = self.initial_configurations(poses)
        n, D = theta0.shape
        if D == 0:
            return theta0, root_T
        if rank is None:
            rank = self.constraint_rank(theta0)
        basis = self._bases(theta0, rank) if (self.loops and rank) else None
        movers = [p for p in self.parts if p != self.root]
        obs_inv = {p: invert(root_T[p]) for p in movers}

        def residuals(x: np.ndarray, rows: np.ndarray) -> np.ndarray:
            theta = x * self.latent_scale
            pred = self.part_poses(theta)
            res = [self._noise_vec(obs_inv[p][rows] @ pred[p]) for p in movers]
            if basis is not None:
                c = self.closure(theta, pred)
                res.append(CLOSURE_WEIGHT * np.einsum("nrc,nc->nr", basis[rows], c))
            return np.hstack(res)

        width = 3 if self.position_only else 6
        blocks = {p: slice(width * i, width * (i + 1)) for i, p in enumerate(movers)}
        n_part_cols = width * len(movers)
        closure_cols = list(self._closure_support()[1])
        loop_parts = sorted({q for e in self.loops for q in (e.a, e.b)})
        chunk = max(1, MAX_ROWS // max(D, 1))

        def jacobian(x: np.ndarray, rows: np.ndarray, r: np.ndarray, step: float
                     ) -> np.ndarray:
            """:func:`forward_differences` of ``residuals`` (the same steps and
            differences), each part's pose stepped only along the latents that move it
            (those of the links from the root to it: the other columns of its residuals
            are zero, bit for bit), each link's model evaluated at its own steps only,
            and the closure along the latents it depends on; at most
            :data:`MAX_ROWS` stacked rows at a time."""
            m = len(x)
            if m > chunk:
                return np.concatenate([jacobian(x[s:s + chunk], rows[s:s + chunk],
                                                r[s:s + chunk], step)
                                       for s in range(0, m, chunk)])
            J = np.zeros((m, r.shape[1], D))
            steps = step * np.eye(D)
            theta = x * self.latent_scale
            pred = {self.root: np.broadcast_to(np.eye(4), (m, 4, 4)).copy()}
            # cols[p]: the latents moving p's pose; moved[p]: its poses stepped along
            # each of them (len(cols[p]) * m, 4, 4), one block of m rows per latent
            cols: dict[str, list[int]] = {self.root: []}
            moved: dict[str, np.ndarray] = {}
            for parent, child, e in self.tree:
                sl = self.slices[e.key]
                local = e.oriented(e.model.forward(theta[:, sl]), parent)
                pred[child] = pred[parent] @ local
                own = list(range(D)[sl])
                stacks = []
                if cols[parent]:
                    stacks.append(moved[parent] @ np.tile(local, (len(cols[parent]), 1, 1)))
                if own:
                    X = (x[None] + steps[own][:, None, :]).reshape(-1, D) * self.latent_scale
                    stacks.append(np.tile(pred[parent], (len(own), 1, 1))
                                  @ e.oriented(e.model.forward(X[:, sl]), parent))
                cols[child] = cols[parent] + own
                if not stacks:
                    continue
                moved[child] = np.concatenate(stacks)
                k = len(cols[child])
                F = self._noise_vec(np.tile(obs_inv[child][rows], (k, 1, 1)) @ moved[child])
                b = blocks[child]
                J[:, b, cols[child]] = np.moveaxis(
                    (F.reshape(k, m, -1) - r[None, :, b]) / step, 0, -1)
            if basis is not None and closure_cols:
                k = len(closure_cols)
                X = (x[None] + steps[closure_cols][:, None, :]).reshape(-1, D)
                poses = {}
                for q in loop_parts:
                    at = {j: i for i, j in enumerate(cols[q])}
                    poses[q] = np.concatenate([moved[q][at[j] * m:(at[j] + 1) * m]
                                               if j in at else pred[q]
                                               for j in closure_cols])
                c = self.closure(X * self.latent_scale, poses)
                cl = CLOSURE_WEIGHT * np.einsum("nrc,nc->nr", np.tile(basis[rows], (k, 1, 1)), c)
                J[:, n_part_cols:, closure_cols] = np.moveaxis(
                    (cl.reshape(k, m, -1) - r[None, :, n_part_cols:]) / step, 0, -1)
            return J

        with np.errstate(all="ignore"):
            x = batched_levenberg_marquardt(residuals, theta0 / self.latent_scale,
                                            jac=jacobian)
        return x * self.latent_scale, root_T

    def log_likelihood(self, theta: np.ndarray, root_T_part: Mapping[str, np.ndarray],
                       proto: LinkModel) -> np.ndarray:
        """(n,) sum over the parts of log p(root_T_part | configuration): ``proto``'s
        observation model (noise, outlier term) on each part's predicted pose."""
        pred = self.part_poses(theta)
        ll = np.zeros(len(theta))
        for p in self.parts:
            if p == self.root:
                continue
            e_p = np.linalg.norm(pred[p][:, :3, 3] - root_T_part[p][:, :3, 3], axis=1)
            e_r = rotation_angle(pred[p][:, :3, :3], root_T_part[p][:, :3, :3])
            if self.position_only:
                e_r = np.zeros_like(e_r)
            ll += proto.log_obs(e_p, e_r)
        return ll

    # -- generative use ----------------------------------------------------------------
    def independent_latents(self, theta: np.ndarray) -> np.ndarray:
        """Indices (d,) of latents that fix the others through the loop closure, chosen
        at configurations theta (n, n_latent) (column-pivoted QR of the closure's null
        space)."""
        rank = self.constraint_rank(theta)
        d = self.n_latent - rank
        if not self.loops or rank == 0:
            return np.arange(self.n_latent)
        J = np.median(self.closure_jacobian(theta), axis=0)
        _, _, vt = np.linalg.svd(J)
        null = vt[rank:].T  # (n_latent, d)
        _, _, piv = qr(null.T, pivoting=True)
        return np.sort(piv[:d])

    def solve_closure(self, theta_start: np.ndarray, independent: np.ndarray,
                      rank: int) -> tuple[np.ndarray, np.ndarray]:
        """Configurations (n, n_latent): the ``independent`` latents as in theta_start,
        the others solved for the loop closure (least squares on its ``rank``
        constrained directions) from theta_start; and the remaining closure error along
        those directions (n,), noise units (0 where the loops close)."""
        theta_start = np.atleast_2d(np.asarray(theta_start, dtype=np.float64))
        n, D = theta_start.shape
        dep = np.setdiff1d(np.arange(D), independent)
        if not self.loops or len(dep) == 0 or rank == 0:
            return theta_start.copy(), np.zeros(n)
        basis = self._bases(theta_start, rank)
        scale = self.latent_scale[dep]

        def residuals(x: np.ndarray, rows: np.ndarray) -> np.ndarray:
            theta = theta_start[rows]
            theta[:, dep] = x * scale
            return np.einsum("nrc,nc->nr", basis[rows], self.closure(theta))

        with np.errstate(all="ignore"):
            x = batched_levenberg_marquardt(residuals, theta_start[:, dep] / scale,
                                            max_iter=3 * MAX_ITERATIONS, tol=1e-14)
        out = theta_start.copy()
        out[:, dep] = x * scale
        return out, np.linalg.norm(residuals(x, np.arange(n)), axis=1)


# ---------------------------------------------------------------------------------------
# Whole-graph selection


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
        The pairs' graph (:func:`vision_artic.learning.kinematics.build_graph`): edge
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
