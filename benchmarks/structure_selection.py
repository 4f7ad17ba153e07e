"""Whole-graph structure selection against the minimum spanning tree, open and closed
objects of the simulator.

For every object: a training recording (300 frames, noise 2 mm / 0.01 rad, seed s) and
a held-out one (another trajectory, seed s + 100). The pairs are selected once
(default candidates, :func:`vision_artic.learning.learn.score_pairs`), then two
structures are compared: the minimum spanning tree (the learner before closed chains)
and :func:`vision_artic.learning.structure.select_structure`. Each structure's
mechanism explains the held-out observations by its most likely configuration
(``Mechanism.fit_configurations``: every part's pose relative to the root, loop
closures enforced), and its predicted part poses are compared with the simulator's
noiseless ones: mean and largest position error over parts and frames (mm). Columns: the
mechanism's DOF found (truth in brackets), links (loops), whether its links are the
truth's, the seconds of the pair selection and of the structure search, and the load
average when the row started (2 cores, shared machine). In lazy tongs every pair of an
``a`` and a ``b`` bar turns about a fixed (virtual) pivot, so a 1-DOF graph of other
a-b links than the physical pins is as right: its links are not the truth's.

    python benchmarks/structure_selection.py [--fast] [--seed N] [--objects a,b,...]
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import parser, quiet, table  # noqa: E402
from measurements import Section  # noqa: E402

from vision_artic.core.mechanism import Edge, Mechanism
from vision_artic.core.selection_config import SelectionConfig  #noqa: E402
from vision_artic.geometry import relative  # noqa: E402
from vision_artic.learning.learn import choose_tree  # noqa: E402
from vision_artic.learning.pairs import candidate_pairs, score_pairs  # noqa: E402
from vision_artic.learning.structure import select_structure  #noqa: E402
from vision_artic.parts.fusion import build_parts  # noqa: E402
from vision_artic.sim import simulate  # noqa: E402
from vision_artic.sim.catalog import make_object  # noqa: E402
from vision_artic.sim.linkages import lazy_tongs  # noqa: E402

NOISE = (0.002, 0.01)
OBJECTS = ("yard_stick", "cabinet", "microwave", "lamp_arm", "four_bar", "scissor",
           "lazy_tongs_5")


def _object(name: str):
    return lazy_tongs(int(name.rsplit("_", 1)[1])) if name.startswith("lazy_tongs_") \
        else make_object(name)


def _truth(sim, pt) -> set[frozenset]:
    by_markers = {tuple(sorted(ms)): pid for pid, ms in pt.markers.items()}
    part_of = {p["name"]: by_markers.get(tuple(sorted(p["markers"])))
               for p in sim.ground_truth()["parts"]}
    return {frozenset((part_of[lk["parent"]], part_of[lk["child"]]))
            for lk in sim.ground_truth()["links"]}


def _held_out_error(edges: list[Edge], root: str, test_sim, pt) -> tuple[float, float]:
    """Mean and max position error (m) of every part's predicted pose relative to the
    root against the held-out simulation's noiseless poses."""
    frame_marker = {pid: ms[0] for pid, ms in pt.markers.items()}
    true = {pid: test_sim.cam_T_marker[m] for pid, m in frame_marker.items()}
    _, test_parts = build_parts(test_sim.tracks)
    assert test_parts.markers == pt.markers, "held-out grouping differs"
    common = test_parts.frames[root]
    for p in test_parts.ids:
        common = np.intersect1d(common, test_parts.frames[p])
    obs = {p: test_parts.poses[p][np.searchsorted(test_parts.frames[p], common)]
           for p in test_parts.ids}
    mech = Mechanism(root, edges, sigma=NOISE)
    theta, _ = mech.fit_configurations(obs)
    pred = mech.part_poses(theta)
    errs = [np.linalg.norm(pred[p][:, :3, 3]
                           - relative(true[root][common], true[p][common])[:, :3, 3], axis=1)
            for p in pt.ids if p != root]
    e = np.concatenate(errs)
    return float(e.mean()), float(e.max())


def main(argv: list[str] | None = None) -> int:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--objects", default=",".join(OBJECTS))
    args = p.parse_args(argv)
    page = Section("structure_selection", args)
    quiet()
    n_frames = 150 if args.fast else 300
    cfg = SelectionConfig()
    rows = []
    for name in args.objects.split(","):
        load = os.getloadavg()[0]
        obj = _object(name)
        sim = simulate(obj, n_frames=n_frames, seed=args.seed, noise=NOISE)
        test = simulate(_object(name), n_frames=n_frames, seed=args.seed + 100, noise=NOISE)
        _, pt = build_parts(sim.tracks)
        root = pt.ids[0]
        t0 = time.perf_counter()
        results = score_pairs(candidate_pairs(pt, 4), cfg)
        G, tree = choose_tree(list(pt.ids), results, cfg, root=root)
        t_pairs = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = select_structure(pt, G, tree, cfg, root)
        t_struct = time.perf_counter() - t0
        truth = _truth(sim, pt)
        tree_edges = [Edge(*G.edges[a, b]["fitted_as"], G.edges[a, b]["selection"].model)
                      for a, b in tree]
        tree_dof = sum(e.dof for e in tree_edges)
        for label, edges, dof, secs in (("MST", tree_edges, tree_dof, "-"),
                                        ("whole graph", res.edges, res.dof,
                                         f"{t_struct:.1f}")):
            mean_e, max_e = _held_out_error(edges, root, test, pt)
            n_loops = len(edges) - (len(pt.ids) - 1)
            rows.append([name, len(pt.ids), label, f"{dof} ({obj.dof})",
                         f"{len(edges)} ({n_loops})",
                         "yes" if {e.key for e in edges} == truth else "no",
                         f"{1e3 * mean_e:.2f}", f"{1e3 * max_e:.2f}", f"{t_pairs:.1f}", secs,
                         f"{load:.1f}"])
        print(table(rows[-2:], HEADER), file=sys.stderr, flush=True)
    print()
    print(table(rows, HEADER))
    page.write()
    return 0


HEADER = ["object", "parts", "structure", "dof (truth)", "links (loops)", "truth's links",
          "mean err [mm]", "max err [mm]", "pairs [s]", "search [s]", "load"]

if __name__ == "__main__":
    raise SystemExit(main())
