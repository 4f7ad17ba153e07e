"""The paper's Table I protocol on the simulated microwave, drawer and garage door,
then on the jar lid, the valve and the lamp head (the helical and spherical families).

10 runs; in each, 40 observations drawn at random from a simulated recording, 20 to
learn and 20 to test; every model fitted on the 20 and its mean prediction error (at
the projected latent value) measured on the other 20. Mean +- std over the runs of the
position [mm] and orientation [deg] error per model, beside the paper's numbers; the
best model of a row has the lowest mean position error as printed (0.1 mm), ties
going to the simpler model. Noise
sigma = (10 mm, 1 deg); the microwave and drawer (motion-capture data in the paper) get
0.1 sigma, the garage door 0, 0.1, 1 and 10 sigma; the screw and ball objects 0.1
sigma. ``--fast``: 3 runs.

    python benchmarks/table1.py [--fast]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import parser, quiet, table  # noqa: E402
from measurements import Section  # noqa: E402

from vision_artic.core.part_tracks import PartTracks  # noqa: E402
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.learning.models.cross_validation import make_model  # noqa: E402
from vision_artic.sim import simulate  # noqa: E402

SIGMA = (0.010, np.radians(1.0))
MODELS = [("rotational", 1), ("prismatic", 1), ("lle_gp", 1)]
#: Paper, Table I: (mean mm, std mm, mean deg, std deg) per model (rot, prism, LLE/GP).
PAPER = {
    "microwave": [(1.1, 0.2, 0.1, 0.1), (65.9, 13.7, 23.1, 2.2), (1.5, 1.7, 0.2, 0.2)],
    "drawer": [(67.2, 24.4, 1.6, 0.4), (0.7, 0.1, 0.9, 0.1), (3.6, 6.2, 0.6, 0.1)],
    "garage 0": [(1059.4, 147.4, 0.0, 0.0), (382.3, 265.0, 25.1, 3.9), (8.5, 9.2, 0.4, 0.4)],
    "garage .1s": [(1052.6, 146.1, 0.2, 0.0), (507.7, 353.1, 25.0, 3.7),
                   (18.2, 27.1, 0.9, 1.3)],
    "garage 1s": [(1108.3, 126.6, 2.6, 1.0), (555.9, 387.4, 26.5, 3.4), (47.9, 49.2, 2.8, 2.2)],
    "garage 10s": [(934.4, 289.4, 27.4, 11.8), (510.5, 239.2, 28.9, 1.8),
                   (248.3, 24.1, 16.5, 1.8)],
}
ROWS = [("microwave", "microwave", 0, 0.1, "rotational"),
        ("drawer", "cabinet", 0, 0.1, "prismatic"),
        ("garage 0", "garage_door", 0, 0.0, "lle_gp"),
        ("garage .1s", "garage_door", 0, 0.1, "lle_gp"),
        ("garage 1s", "garage_door", 0, 1.0, "lle_gp"),
        ("garage 10s", "garage_door", 0, 10.0, "lle_gp")]


def link_poses(obj: str, link: int, noise: float, seed: int) -> np.ndarray:
    s = simulate(obj, n_frames=200, seed=seed, noise=(noise * SIGMA[0], noise * SIGMA[1]))
    truth = s.ground_truth()["links"][link]
    pt = PartTracks.from_tracks(s.tracks)
    by_marker = {pt.markers[p][0]: p for p in pt.ids}
    return pt.pair(by_marker[truth["parent_marker"]], by_marker[truth["child_marker"]])[1]


#: Rows of the screw and ball families (no paper numbers): (dataset, object, link,
#: noise in sigmas, right model), with :data:`SCREW_BALL_MODELS`.
SCREW_BALL_ROWS = [("jar lid", "jar_lid", 0, 0.1, "helical"),
                   ("valve", "valve", 0, 0.1, "helical"),
                   ("lamp head", "lamp_head", 0, 0.1, "spherical")]
SCREW_BALL_MODELS = [("rotational", 1), ("prismatic", 1), ("helical", 1), ("spherical", 3),
                     ("lle_gp", 1)]


def _best_model(means: dict) -> str:
    """The model of the lowest mean held-out position error [mm] at the table's
    precision (0.1 mm), ties going to the simpler model (prismatic's 8 parameters, then
    rotational's 10, helical's 11, spherical's 3 latent values, then LLE/GP): a hinge of
    100 m radius fits a drawer's stroke to a few micrometres of the line."""
    order = [k for k in ("prismatic", "rotational", "helical", "spherical", "lle_gp")
             if k in means]
    finite = [k for k in order if np.isfinite(means[k])]
    if not finite:
        return order[0]
    return min(finite, key=lambda k: (round(means[k], 1), order.index(k)))


def _rows(rows, models, runs: int, seed: int, paper: dict | None):
    """The table's cells of ``rows`` for ``models`` over ``runs`` runs, whether the
    right model was best on every row, and the LLE/GP garage check."""
    out, all_ok, gp_ok = [], True, True
    for name, obj, link, noise, right in rows:
        errs = {m: [] for m in models}
        for r in range(runs):
            T = link_poses(obj, link, noise, seed=seed + 100 * r)
            rng = np.random.default_rng(seed + r)
            idx = rng.choice(len(T), size=40, replace=False)
            train, test = T[idx[:20]], T[idx[20:]]
            cfg = SelectionConfig(seed=seed + r,
                                  sigma_position=max(SIGMA[0] * noise, 0.002),
                                  sigma_orientation=max(SIGMA[1] * noise, 0.005))
            for m in models:
                try:
                    model = make_model(*m, cfg).fit(train)
                    e_p, e_r = model.residuals(test)
                    errs[m].append((np.mean(e_p) * 1e3, np.degrees(np.mean(e_r))))
                except Exception as exc:  # report, keep going
                    print(f"{name} run {r}: {m[0]} failed: {exc}")
        cells, means = [name], {}
        for k, m in enumerate(models):
            a = np.array(errs[m]) if errs[m] else np.full((1, 2), np.nan)
            means[m[0]] = a[:, 0].mean()
            cells.append(f"{a[:, 0].mean():7.1f}+-{a[:, 0].std():5.1f} {a[:, 1].mean():5.1f}"
                         f"+-{a[:, 1].std():4.1f}")
            if paper is not None:
                p = paper[name][k]
                cells.append(f"{p[0]:.1f}+-{p[1]:.1f} {p[2]:.1f}+-{p[3]:.1f}")
        best = _best_model(means)
        ok = best == right
        all_ok &= ok
        if obj == "garage_door" and paper is not None:
            gp_ok &= means["lle_gp"] <= paper[name][2][0]
        cells.append(f"{best}{'' if ok else ' (WRONG)'}")
        out.append(cells)
        print(f"{name} done", file=sys.stderr, flush=True)
    header = ["dataset"]
    for m, _ in models:
        header += [f"{m} ours mm/deg"] + (["paper"] if paper is not None else [])
    header.append("best (pos)")
    return table(out, header), all_ok, gp_ok


def main() -> int:
    args = parser(__doc__.splitlines()[0]).parse_args()
    page = Section("table1", args)
    quiet()
    runs = 3 if args.fast else 10
    text, all_ok, gp_ok = _rows(ROWS, MODELS, runs, args.seed, PAPER)
    print(f"Table I protocol: {runs} runs, 20 train / 20 test of 40 random observations")
    print(text)
    print(f"\nright model best on every row: {all_ok}; "
          f"LLE/GP garage errors at most the paper's: {gp_ok}")
    text, sb_ok, _ = _rows(SCREW_BALL_ROWS, SCREW_BALL_MODELS, runs, args.seed, None)
    print("\nThe same protocol on the screw and ball objects (no paper numbers; the "
          "spherical model's latent is 3-D)")
    print(text)
    print(f"\nright model best on every screw and ball row: {sb_ok}")
    page.write()
    return 0


if __name__ == "__main__":
    sys.exit(main())
