"""The graph over parts and its spanning tree (Sturm et al. 2009, III.C).

An ``nx.Graph`` over part ids, one edge per pair with a selected link model, weighted by
that model's cost (Eq. 8); the kinematic structure is
``nx.minimum_spanning_tree(G, weight="cost")`` rooted at the part with the lowest id
(``p0``), or at ``camera`` when the tracks' fixed frame is a part, links oriented
parent -> child away from the root.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import networkx as nx

from vision_artic.core.candidates import SelectionResult
from vision_artic.errors import VisionArticError


def build_graph(part_ids: list[str], edges: Mapping[tuple[str, str], SelectionResult],
                occam: Mapping[tuple[str, str], float] | None = None) -> nx.Graph:
    """Graph over parts, one edge per pair (i, j) with a selected model.

    ``edges[(i, j)]`` is the pair's SelectionResult; the edge attributes are ``cost``
    (the tree's weight: the best cost minus ``occam[(i, j)]`` when given),
    ``model_cost`` (the best cost itself) and ``selection`` (and ``fitted_as = (i, j)``:
    the model explains ``i_T_j``).
    """
    G = nx.Graph()
    G.add_nodes_from(part_ids)
    for (i, j), sel in edges.items():
        if sel.best is not None:
            extra = -float(occam.get((i, j), 0.0)) if occam else 0.0
            G.add_edge(i, j, cost=float(sel.best.cost) + extra,
                       model_cost=float(sel.best.cost), selection=sel, fitted_as=(i, j))
    return G


def spanning_tree(G: nx.Graph, root: str) -> list[tuple[str, str]]:
    """Minimum spanning tree by ``cost``, as (parent, child) pairs breadth-first from root.

    Raises VisionArticError naming the parts not connected to the root.
    """
    if root not in G:
        raise VisionArticError(f"root part {root} is not in the graph")
    comp = nx.node_connected_component(G, root)
    if len(comp) != G.number_of_nodes():
        lonely = sorted(set(G.nodes) - comp, key=_part_key)
        raise VisionArticError(
            f"parts {', '.join(lonely)} are not connected to {root}: no chain of part pairs "
            "seen together in enough frames links them")
    T = nx.minimum_spanning_tree(G, weight="cost")
    return list(nx.bfs_edges(T, root, sort_neighbors=lambda ns: sorted(ns, key=_part_key)))


def _part_key(p: str) -> tuple:
    return (int(p[1:]),) if p[1:].isdigit() else (math.inf, p)
