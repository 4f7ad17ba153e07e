"""A mechanism: a spanning tree of link models plus loop links, its closure and DOF.

Its degrees of freedom are ``sum of the links' latent dimensions - rank of the
loop-closure Jacobian`` (Sturm, Stachniss and Burgard, JAIR 2011): the closure error of
every loop link, in noise units, differentiated with respect to all latents (each scaled
by its observed range); singular values above :data:`RANK_TOLERANCE` count.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import networkx as nx
import numpy as np
from scipy.linalg import qr

from vision_artic.core.closure_solver import (
    _FD_STEP,
    MAX_ITERATIONS,
    MAX_ROWS,
    batched_levenberg_marquardt,
    forward_differences,
)
from vision_artic.core.link_model import LinkModel
from vision_artic.geometry import invert, relative, rotation_angle, vee_antisym

#: A closure direction counts as a constraint when moving the latents over their whole
#: observed range along it changes the closure error by more than this many noise
#: standard deviations.
RANK_TOLERANCE = 1.0
#: Weight of the enforced closure residuals relative to the observations' (noise units).
CLOSURE_WEIGHT = 30.0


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
