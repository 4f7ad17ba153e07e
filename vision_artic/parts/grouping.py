"""Super-markers: group the markers that move rigidly together into parts.

The paper (Sturm et al. 2009, Sec. V) proposes grouping "markers which are rigidly
connected and considering them as a single 'super marker'". :func:`group_markers`
(:class:`RigidPartGrouping`) tests every pair of markers seen together for rigidity
(``vision_artic.parts.rigidity``: a threshold derived from the noise measured in the
data), joins rigid pairs transitively (union-find over a graph) without ever chaining two
markers known to move relative to each other, and estimates each marker's pose in its
part frame (``part_T_marker``), the part frame being the frame of the part's lowest-id
marker. ``vision_artic.parts.fusion`` then computes each part's pose per frame.

Frames and conventions: poses in the tracks are ``cam_T_marker`` (any fixed frame works
as "cam" for the grouping). Relative poses are ``a_T_b = inv(cam_T_a) @ cam_T_b``
(marker b in marker a's frame). Metres, radians.

Grouping and the chaining guard
-------------------------------
Rigid pairs are edges of a graph over markers; its connected components would be the
parts (union-find). Plain components could chain two parts through a marker seen only
briefly, or through a rigid test that passed by chance, so the union-find is constrained:
rigid pairs are merged in order of how decisive their test was (smallest noise per square
root of common frames first) and two groups are never joined when any pair across them
was found moving. Every pair with enough common frames inside a final group is therefore
rigid (so no split is needed afterwards), while unknown pairs are bridged transitively
through known rigid ones.
"""

from __future__ import annotations

import logging

import networkx as nx
import numpy as np

from vision_artic.core.grouping_config import GroupingConfig
from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError
from vision_artic.geometry import invert
from vision_artic.parts.rigidity import PairTest, marker_noise, pair_test

__all__ = ["RigidPartGrouping", "group_markers"]

log = logging.getLogger(__name__)


class RigidPartGrouping:
    """Group markers that move rigidly together into parts (super-markers).

    Estimator style: ``RigidPartGrouping(config).fit(tracks)`` returns ``self``. The test
    is described in ``vision_artic.parts.rigidity``, the grouping in this module's
    docstring.

    Parameters
    ----------
    config : GroupingConfig, optional
        Test settings; defaults when None.

    Attributes
    ----------
    labels_ : dict of int to int
        Marker id -> group index.
    groups_ : list of list of int
        Ascending marker ids per group; groups ordered by their first (lowest) id.
    part_T_marker_ : dict of int to ndarray of shape (4, 4)
        Pose of each marker in its part frame (maps marker-frame points into the frame
        of the group's lowest-id marker, so identity for that one), metres. Estimated by
        chaining the robust mean relative poses along a maximum spanning tree of the
        group's rigid pairs (weighted by their number of common frames). Identity
        rotation for position-only tracks, whose part poses carry no orientation.
    pair_tests_ : dict of (int, int) to PairTest
        The rigidity test of each marker pair (a, b), a < b, seen together in at least
        one frame: status, measured noise (metres, radians), spread, test statistics and
        the robust mean pose ``a_T_b`` of b in a's frame.
    marker_noise_ : dict of int to MarkerNoise
        Each marker's own noise (per-axis RMS: camera-frame position in metres,
        orientation in radians) from second differences of its track; absent for
        markers with too few consecutive frames.
    position_only_ : bool
        The tracks had no orientation (the test used distances between markers).
    """

    def __init__(self, config: GroupingConfig | None = None) -> None:
        self.config = config

    def fit(self, tracks: Tracks) -> RigidPartGrouping:
        """Test all marker pairs of ``tracks`` and group them. Returns ``self``.

        ``tracks`` holds ``cam_T_marker`` observations, metres; "cam" may be any fixed
        frame (only relative poses between markers are tested).
        """
        cfg = self.config if self.config is not None else GroupingConfig()
        cfg.validate()
        if len(tracks) == 0:
            raise VisionArticError(f"{tracks.source}: no marker observations to group")
        po = tracks.position_only
        ids = tracks.markers
        series = {}
        for m in ids:
            fr, T = tracks.marker_poses(m)
            series[m] = (fr, T)
        self.position_only_ = po
        self.marker_noise_ = {}
        for m in ids:
            nz = marker_noise(*series[m], cfg, po)
            if nz is not None:
                self.marker_noise_[m] = nz
        self.pair_tests_ = {}
        for i, a in enumerate(ids):
            for b in ids[i + 1:]:
                fa, Ta = series[a]
                fb, Tb = series[b]
                if len(np.intersect1d(fa, fb)) == 0:
                    continue
                self.pair_tests_[(a, b)] = pair_test(
                    fa, Ta, fb, Tb, self.marker_noise_.get(a), self.marker_noise_.get(b),
                    cfg, po)
        groups = self._merge(ids)
        G = nx.Graph()
        G.add_nodes_from(ids)
        for (a, b), st in self.pair_tests_.items():
            if st.rigid:
                G.add_edge(a, b, capacity=float(st.n_common))
        self.groups_ = sorted((sorted(int(m) for m in g) for g in groups), key=lambda g: g[0])
        self.labels_ = {m: gi for gi, g in enumerate(self.groups_) for m in g}
        self.part_T_marker_ = {}
        for g in self.groups_:
            self.part_T_marker_.update(self._offsets(G.subgraph(g), g))
        del groups
        log.info("%s: %d markers -> %d parts %s", tracks.source, len(ids), len(self.groups_),
                 self.groups_)
        return self

    def _moving(self, a: int, b: int) -> bool:
        s = self.pair_tests_.get((min(a, b), max(a, b)))
        return s is not None and s.status == "moving"

    def _merge(self, ids: list[int]) -> list[set[int]]:
        """Union-find over rigid pairs with the chaining guard built in.

        Rigid pairs are merged in order of how decisive their test was (smallest
        measured noise per square root of the number of common frames first: a rigid
        verdict from a precise pair is stronger evidence than one from a noisy pair,
        whose test could have missed a small motion); two groups
        are joined only if no pair across them is known to move ("moving" is a
        significant rejection, "rigid" only a failure to reject). So every pair with
        enough common frames inside a final group is rigid, while unknown pairs are
        bridged transitively.
        """
        cfg = self.config if self.config is not None else GroupingConfig()

        def sensitivity(st: PairTest) -> float:
            # smallest relative motion the pair's tests resolve, in units of the resolution
            rel = st.pos_noise_m / max(cfg.resolution_m, 1e-9)
            if st.rot_noise_rad is not None:
                rel = max(rel, st.rot_noise_rad / max(cfg.resolution_rad, 1e-9))
            return rel / np.sqrt(st.n_common)

        rigid = sorted((k for k, st in self.pair_tests_.items() if st.rigid),
                       key=lambda k: sensitivity(self.pair_tests_[k]))
        group_of = {m: {m} for m in ids}
        for a, b in rigid:
            ga, gb = group_of[a], group_of[b]
            if ga is gb or any(self._moving(x, y) for x in ga for y in gb):
                continue
            ga |= gb
            for m in gb:
                group_of[m] = ga
        unique = {id(g): g for g in group_of.values()}
        return list(unique.values())

    def _offsets(self, H: nx.Graph, group: list[int]) -> dict[int, np.ndarray]:
        """part_T_marker for one group by chaining mean relative poses from its root."""
        root = group[0]
        out = {root: np.eye(4)}
        if len(group) == 1:
            return out
        tree = nx.maximum_spanning_tree(H, weight="capacity")
        for parent, child in nx.bfs_edges(tree, root):
            s = self.pair_tests_[(min(parent, child), max(parent, child))]
            p_T_c = s.a_T_b if parent < child else invert(s.a_T_b)[0]
            if self.position_only_:
                p_T_c = np.eye(4)
            out[child] = out[parent] @ p_T_c
        return out

    def part_ids(self) -> list[str]:
        """Part ids ``p0, p1, ...`` in the order of ``groups_``."""
        return [f"p{i}" for i in range(len(self.groups_))]


def group_markers(tracks: Tracks, config: GroupingConfig | None = None) -> RigidPartGrouping:
    """Group the markers of ``tracks`` into rigid parts: ``RigidPartGrouping(config).fit``.

    ``tracks``: ``cam_T_marker`` observations in any fixed frame, metres.
    """
    return RigidPartGrouping(config).fit(tracks)
