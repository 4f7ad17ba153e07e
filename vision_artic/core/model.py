"""The kinematic structure: graph over parts, spanning tree, loops, generative model.

Structure (Sturm et al. 2009, III.C): an ``nx.Graph`` over part ids, one edge per pair
with a selected link model, weighted by that model's cost (Eq. 8); the kinematic
structure is ``nx.minimum_spanning_tree(G, weight="cost")`` rooted at the part with the
lowest id (``p0``), or at ``camera`` when the tracks' fixed frame is a part (a static
camera, a part without markers), links oriented parent -> child away from the root. Every link model
explains ``parent_T_child``, its parameters in the parent part's frame.

A closed chain adds loop links (``Link.loop``) to the tree: each joins two parts the
tree already places and constrains the tree's latent values; the model's ``dof`` is then
the mechanism's (:mod:`vision_artic.core.mechanism`), not the sum of its links'.

The :class:`KinematicModel` is generative: ``sample_configurations`` draws latent values
inside each link's observed range (for a closed chain: ``dof`` independent ones, the
others solved from the loop closure) and gives ``root_T_part`` of every part;
``predict_part_poses`` maps given latent values to part poses; ``project_part_poses``
finds the latent values that best explain observed part poses (jointly, loops closed).

These are the domain objects every stage passes on (learner, model file, evaluation,
recording, reports); MODEL.json reading and writing is :mod:`vision_artic.io.model_file`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from vision_artic.core.candidates import CandidateResult
from vision_artic.core.link_model import LinkModel
from vision_artic.core.mechanism import Edge, Mechanism
from vision_artic.errors import VisionArticError
from vision_artic.geometry import check_transforms, relative

#: Latent values per dimension of :func:`latent_grid` (25 for 1-DOF, a 7 x 7 grid for
#: 2-DOF, 5 x 5 x 5 for 3-DOF).
SAMPLES_PER_DOF = {1: 25, 2: 7, 3: 5}
#: A sampled configuration of a closed chain closes its loops when its closure error
#: along the constrained directions is below this, in noise units.
CLOSED_TOLERANCE = 0.05


def latent_grid(latent_range: np.ndarray) -> np.ndarray:
    """Evenly spaced latent values (m, dof) over a range (dof, 2): 25, 7x7 or 5x5x5.

    A range of no dimension (a rigid link) gives one empty latent value, shape (1, 0).
    """
    dof = len(latent_range)
    if dof == 0:
        return np.zeros((1, 0))
    k = SAMPLES_PER_DOF.get(dof, 4)
    axes = [np.linspace(lo, hi, k) for lo, hi in latent_range]
    return np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)


@dataclass
class Link:
    """One link of the tree: ``model`` explains ``parent_T_child``.

    Attributes
    ----------
    parent, child : str
        Part ids; the model's parameters are in the parent part's frame.
    model : LinkModel
        The fitted link model.
    cost : float
        The selected model's Eq. 8 cost (NaN when unknown).
    error : dict
        Its mean held-out prediction error, ``{"position": metres, "orientation":
        radians}`` (values None or NaN when unknown).
    candidates : list of CandidateResult
        Every candidate's cross-validation result.
    n : int
        Number of common frames of the pair.
    fit_poses : ndarray of shape (m, 4, 4)
        The observations ``parent_T_child`` the final model was fitted on.
    likelihood : {"max", "mc"}
        The likelihood the costs were computed with.
    loop : bool
        The link closes a loop: both its parts are placed by the tree's links, and its
        model constrains their latent values.
    uncertainty : dict or None
        Error bars of the fitted parameters (MODEL.json's ``uncertainty``, see
        :mod:`vision_artic.learning.uncertainty`); None when not computed.
    margin_se : float or None
        Standard errors by which the chosen type's cost beat the runner-up's.
    """

    parent: str
    child: str
    model: LinkModel
    cost: float
    error: dict
    candidates: list[CandidateResult]
    n: int
    fit_poses: np.ndarray
    likelihood: str = "max"
    loop: bool = False
    uncertainty: dict | None = None
    margin_se: float | None = None

    @property
    def name(self) -> str:
        """``parent-child``."""
        return f"{self.parent}-{self.child}"

    @property
    def type(self) -> str:
        return self.model.type_name

    @property
    def dof(self) -> int:
        return int(self.model.n_dof)

    @property
    def latent_range(self) -> np.ndarray:
        """(dof, 2) observed [min, max] of the latent action."""
        return np.asarray(self.model.latent_range_, dtype=np.float64).reshape(-1, 2)

    def sample_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """Latent values (m, dof) of :func:`latent_grid` over the range and their poses
        ``parent_T_child`` (m, 4, 4) by the model."""
        q = latent_grid(self.latent_range)
        return q, self.model.forward(q)


@dataclass
class PairResult:
    """One candidate pair of parts (an edge of the graph the tree was chosen from).

    Attributes
    ----------
    a, b : str
        Part ids, ``a`` before ``b``; the pair's models explain ``a_T_b``.
    best : CandidateResult or None
        The selected candidate (one of ``candidates``), None when none could be fitted.
    tree_weight : float or None
        The pair's edge weight in the spanning tree (the best cost plus the Occam term),
        None without a best candidate.
    in_tree : bool
        The pair is a link of the tree.
    candidates : list of CandidateResult
        Every candidate's cross-validation result.
    """

    a: str
    b: str
    best: CandidateResult | None
    tree_weight: float | None
    in_tree: bool
    candidates: list[CandidateResult] = field(default_factory=list)


@dataclass
class KinematicModel:
    """A kinematic tree of parts and link models.

    Attributes
    ----------
    parts : list of str
        Part ids ``p0, p1, ...`` (and ``camera`` for a static camera).
    markers : dict of str to list of int
        Marker ids of each part (the first one defines the part frame); none for the
        part that is the tracks' fixed frame (``camera``).
    root : str
        The root part (fixed; its frame is the frame of every ``root_T_part``).
    links : list of Link
        Tree edges, parents before children (breadth-first from the root), then the
        loop links (``loop`` True) of a closed chain.
    settings : dict
        The learner's settings (JSON-ready).
    source : str
        Where the observations came from.
    pairs : list of PairResult
        Every candidate pair of parts (the graph the spanning tree was chosen from, the
        paper's Fig. 2).
    names : dict of str to str
        Names of the parts that have one (from the bodies' names: TUM file stems, ROS
        topics or tf frames), by part id.
    dof : int or None
        Degrees of freedom of the whole mechanism; None (default) for a tree means the
        sum of its links' (a model with loop links must state it).
    """

    parts: list[str]
    markers: dict[str, list[int]]
    root: str
    links: list[Link]
    settings: dict = field(default_factory=dict)
    source: str = ""
    pairs: list[PairResult] = field(default_factory=list)
    names: dict[str, str] = field(default_factory=dict)
    dof: int | None = None

    def __post_init__(self) -> None:
        if self.dof is None:
            if self.loop_links:
                raise VisionArticError("a kinematic model with loop links needs its "
                                       "mechanism's dof")
            self.dof = sum(lk.dof for lk in self.links)

    @property
    def tree_links(self) -> list[Link]:
        """The spanning tree's links (parents before children)."""
        return [lk for lk in self.links if not lk.loop]

    @property
    def loop_links(self) -> list[Link]:
        """The links that close loops."""
        return [lk for lk in self.links if lk.loop]

    def mechanism(self) -> Mechanism:
        """The links as a :class:`~vision_artic.core.mechanism.Mechanism` (its tree
        is this model's tree; noise of the first link's model)."""
        weights = {frozenset((lk.parent, lk.child)): float(lk.loop) for lk in self.links}
        m0 = self.links[0].model if self.links else None
        sigma = (m0.sigma_position, m0.sigma_orientation) if m0 is not None else (0.01, 0.05)
        return Mechanism(self.root, [Edge(lk.parent, lk.child, lk.model) for lk in self.links],
                         weights=weights, sigma=sigma,
                         position_only=bool(m0 is not None and m0.position_only))

    def _q_by_link(self, theta: np.ndarray, mech: Mechanism) -> dict[str, np.ndarray]:
        return {(lk.name if lk.loop else lk.child):
                theta[:, mech.slices[frozenset((lk.parent, lk.child))]] for lk in self.links}

    def predict_part_poses(self, q_by_link: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """``root_T_part`` (n, 4, 4) of every part for latent values of every link.

        Parameters
        ----------
        q_by_link : dict of str to ndarray of shape (n, dof)
            Latent action of each tree link, keyed by the link's child part id (each part
            but the root has exactly one parent in the tree). Rigid links and loop links
            may be omitted (the tree places every part; the latent values should satisfy
            the loops, see :meth:`sample_configurations`).
        """
        n = None
        for lk in self.tree_links:
            if lk.dof:
                if lk.child not in q_by_link:
                    raise KeyError(f"latent values of link {lk.parent}->{lk.child} missing")
                n = len(np.atleast_2d(q_by_link[lk.child]))
                break
        n = 1 if n is None else n
        out = {self.root: np.broadcast_to(np.eye(4), (n, 4, 4)).copy()}
        for lk in self.tree_links:
            q = (np.asarray(q_by_link[lk.child], dtype=np.float64).reshape(n, lk.dof)
                 if lk.dof else np.zeros((n, 0)))
            out[lk.child] = out[lk.parent] @ lk.model.forward(q)
        return out

    def sample_configurations(self, n: int, random_state: int | np.random.Generator | None = None
                              ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Draw n configurations: latent values uniform inside each link's observed range.

        For a closed chain, ``dof`` independent latent values are drawn (chosen by
        :meth:`Mechanism.independent_latents` at a closed configuration in the middle of
        the ranges) and the others solved from the loop closure; a solution outside the
        links' observed ranges (widened by 5%) or not closing the loops within
        :data:`CLOSED_TOLERANCE` (another assembly branch) is drawn again.

        Returns
        -------
        q_by_link : dict of str to ndarray of shape (n, dof)
            Keyed by child part id for tree links, by link name (``parent-child``) for
            loop links.
        root_T_part : dict of str to ndarray of shape (n, 4, 4)
            Every part's pose in the root part's frame, metres.
        """
        rng = np.random.default_rng(random_state)
        if not self.loop_links:
            q_by_link = {}
            for lk in self.links:
                lo, hi = lk.latent_range[:, 0], lk.latent_range[:, 1]
                q_by_link[lk.child] = lo + rng.random((n, lk.dof)) * (hi - lo)
            return q_by_link, self.predict_part_poses(q_by_link)
        mech = self.mechanism()
        theta = self._sample_closed(n, rng, mech)
        return self._q_by_link(theta, mech), mech.part_poses(theta)

    def _ranges(self, mech: Mechanism) -> np.ndarray:
        out = np.zeros((mech.n_latent, 2))
        for lk in self.links:
            out[mech.slices[frozenset((lk.parent, lk.child))]] = lk.latent_range
        return out

    def _sample_closed(self, n: int, rng: np.random.Generator, mech: Mechanism,
                       rounds: int = 20) -> np.ndarray:
        """(n, n_latent) closed configurations of ``mech`` (this model's
        :meth:`mechanism`), see :meth:`sample_configurations`."""
        rank = mech.n_latent - int(self.dof)
        ranges = self._ranges(mech)
        width = ranges[:, 1] - ranges[:, 0]
        lo, hi = ranges[:, 0] - 0.05 * width - 1e-9, ranges[:, 1] + 0.05 * width + 1e-9
        mid = ranges.mean(axis=1)[None]
        indep = mech.independent_latents(mid)[: int(self.dof)]
        starts, _ = mech.solve_closure(mid, indep, rank)
        indep = mech.independent_latents(starts)[: int(self.dof)]
        accepted: list[np.ndarray] = []
        for _ in range(rounds):
            k = 2 * (n - sum(len(a) for a in accepted)) + 4
            draw = ranges[indep, 0] + rng.random((k, len(indep))) * width[indep]
            pool = np.vstack([starts] + accepted)
            d = (draw[:, None, :] - pool[None, :, indep]) / np.where(width[indep] > 0,
                                                                     width[indep], 1.0)
            start = pool[np.argmin(np.sum(d * d, axis=2), axis=1)].copy()
            start[:, indep] = draw
            theta, left = mech.solve_closure(start, indep, rank)
            ok = (left < CLOSED_TOLERANCE) & np.all((theta >= lo) & (theta <= hi), axis=1)
            accepted.append(theta[ok])
            if sum(len(a) for a in accepted) >= n:
                return np.vstack(accepted)[:n]
        raise VisionArticError(f"{self.source}: could not draw {n} configurations that close "
                               "the model's loops inside the links' observed ranges")

    def project_part_poses(self, poses: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Most likely latent value (n, dof) of each link for observed part poses.

        ``poses`` maps part ids to ``fixed_T_part`` (n, 4, 4) in one common fixed frame
        and the same n frames (all parts seen). Keys as in :meth:`sample_configurations`.
        A closed chain's configurations are found jointly, the loops closed
        (:meth:`Mechanism.fit_configurations`); a tree's link by link.
        """
        if self.loop_links:
            mech = self.mechanism()
            theta, _ = mech.fit_configurations(
                {p: check_transforms(poses[p]) for p in mech.parts},
                rank=mech.n_latent - int(self.dof))
            return self._q_by_link(theta, mech)
        out = {}
        for lk in self.links:
            if lk.dof:
                out[lk.child] = lk.model.project(relative(check_transforms(poses[lk.parent]),
                                                          check_transforms(poses[lk.child])))
            else:
                out[lk.child] = np.zeros((len(poses[lk.child]), 0))
        return out
