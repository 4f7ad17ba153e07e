"""Where learning spends its CPU time, today's code beside a baseline commit's: the
stages and link families of learning learn_speed.py's synthetic tracks, profiled.

Each code version learns the same tracks (``learn_speed.synthetic_tracks``) in a fresh
process importing it (the baseline exported by ``git archive``, as learn_speed.py does),
in one process (``n_jobs=1``: the profile sees all the work), without the links' error
bars (the baseline computes none), under ``cProfile`` timed by the process's CPU clock.
The table gives the cumulative CPU seconds of each stage and family (by the functions'
names in either layout), then the functions whose own time differs most. The profiler
slows Python-heavy code more than numerical code, and the machine may be shared: compare
the two columns, not the figures with learn_speed.py's.

    python benchmarks/learn_profile.py [--sizes PxF] [--baseline-ref COMMIT] [--top N]
"""

from __future__ import annotations

import os
import pstats
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import IMPORT_FROM_ARGV1, export_tree, parser, table  # noqa: E402
from learn_speed import synthetic_tracks  # noqa: E402
from measurements import Section  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
#: The commit learning speed is compared with (issue 23: beside fa5ec1e).
BASELINE_REF = "fa5ec1e"

#: Learns an .npz's tracks in one process under cProfile (CPU clock), dumps the stats.
RUNNER = IMPORT_FROM_ARGV1 + r"""
import cProfile, logging, time, warnings
warnings.filterwarnings("ignore")
logging.basicConfig(level=logging.ERROR)
import numpy as np
path, out = sys.argv[2:4]
from vision_artic.core.tracks import Tracks
from vision_artic.learning.learn import LearnConfig, learn_tracks
config = LearnConfig(progress=False, n_jobs=1)
if hasattr(config, "uncertainty"):
    config.uncertainty.n_boot = 0
d = np.load(path)
tracks = Tracks(d["frame"], d["time"], d["marker"], d["p"], d["q"], source="synthetic")
prof = cProfile.Profile(time.process_time)
prof.runcall(learn_tracks, tracks, config)
prof.dump_stats(out)
"""

#: Stages and families: (row, function names (file stem, name) in either layout).
STAGES = [
    ("learning (total)", [("learn", "learn_tracks")]),
    ("pairs' selection", [("learn", "score_pairs"), ("pairs", "score_pairs")]),
    ("  cross-validation", [("selection", "cross_validate"),
                            ("cross_validation", "cross_validate")]),
    ("    rigid fits", [("rigid", "_fit")]),
    ("    prismatic fits", [("prismatic", "_fit")]),
    ("    rotational fits", [("rotational", "_fit")]),
    ("    helical fits and screen", [("helical", "_fit"), ("helical", "unsupported_by")]),
    ("    spherical fits and screen", [("spherical", "_fit"),
                                       ("spherical", "unsupported_by")]),
    ("    LLE/GP fits", [("lle_gp", "max:fit")]),
    ("  one-SE rule, nested test", [("selection", "_simplest_within_one_se"),
                                    ("one_se_rule", "simplest_within_one_se")]),
    ("  final fits", [("selection", "fit_final"), ("cross_validation", "fit_final")]),
    ("loop search", [("structure", "select_structure")]),
    ("links oriented", [("learn", "orient_links")]),
    ("BLAS thread limits", [("base", "single_blas_thread"),
                            ("threads", "single_blas_thread")]),
]


def _stats(path: Path) -> dict[tuple[str, int, str], tuple]:
    return pstats.Stats(str(path)).stats


def _stage(stats: dict, names: list[tuple[str, str]]) -> float:
    """Cumulative seconds of the package's functions named ``names`` ((file stem,
    name), summed; ``max:name``: the largest of that file's functions of that name, the
    outermost, where a file has several)."""
    total = 0.0
    for s, n in names:
        largest = n.startswith("max:")
        n = n.removeprefix("max:")
        cums = [cum for (fn, _, name), (_, _, _, cum, _) in stats.items()
                if "vision_artic" in fn and Path(fn).stem == s and name == n]
        total += max(cums, default=0.0) if largest else sum(cums)
    return total


def _own_times(stats: dict) -> dict[str, tuple[float, int]]:
    """Own (not cumulative) seconds and calls per function, keyed by package-relative
    name (leading underscores dropped: the layouts renamed private helpers)."""
    out: dict[str, tuple[float, int]] = {}
    for (fn, _, name), (_, nc, tt, _, _) in stats.items():
        if "vision_artic" in fn:
            key = "vision_artic:" + name.lstrip("_")
        else:
            parts = Path(fn).parts
            lib = next((p for p in ("numpy", "scipy", "sklearn", "networkx") if p in parts),
                       Path(fn).name)
            key = f"{lib}:{name}"
        t, c = out.get(key, (0.0, 0))
        out[key] = (t + tt, c + nc)
    return out


def profile(code: Path, npz: Path, out: Path) -> dict:
    """Profile learning ``npz``'s tracks with the code in ``code``; its stats."""
    env = dict(os.environ, PYTHONPATH=str(code))
    proc = subprocess.run([sys.executable, "-c", RUNNER, str(code), str(npz), str(out)],
                          capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        raise RuntimeError(f"learning with the code in {code} failed:\n{proc.stderr}")
    return _stats(out)


def main() -> int:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--sizes", default="8x1000", help="PARTSxFRAMES (default 8x1000)")
    p.add_argument("--baseline-ref", default=BASELINE_REF,
                   help=f"commit of the baseline code (default {BASELINE_REF})")
    p.add_argument("--top", type=int, default=15, help="functions listed (default 15)")
    args = p.parse_args()
    page = Section("learn_profile", args)
    n_parts, n_frames = (int(v) for v in args.sizes.split("x"))
    base = export_tree(args.baseline_ref)
    with tempfile.TemporaryDirectory() as tmp:
        t = synthetic_tracks(n_parts, n_frames, args.seed)
        npz = Path(tmp) / "tracks.npz"
        np.savez(npz, frame=t.frame, time=t.time, marker=t.marker, p=t.position,
                 q=t.quat_xyzw)
        old = profile(base, npz, Path(tmp) / "old.prof")
        new = profile(REPO, npz, Path(tmp) / "new.prof")
    print(f"{n_parts} parts x {n_frames} frames, one process, no error bars; "
          f"cumulative CPU seconds under cProfile")
    rows = []
    for label, names in STAGES:
        a, b = _stage(old, names), _stage(new, names)
        rows.append([label, f"{a:.2f}", f"{b:.2f}", f"{b - a:+.2f}"])
    print(table(rows, ["stage", f"baseline {args.baseline_ref}", "new", "difference"]))
    print("\nFunctions whose own time differs most (seconds, calls)")
    a, b = _own_times(old), _own_times(new)
    keys = sorted(set(a) | set(b), key=lambda k: -abs(b.get(k, (0, 0))[0] - a.get(k, (0, 0))[0]))
    rows = []
    for k in keys[:args.top]:
        (ta, ca), (tb, cb) = a.get(k, (0.0, 0)), b.get(k, (0.0, 0))
        rows.append([k[:60], f"{ta:.2f}", ca, f"{tb:.2f}", cb, f"{tb - ta:+.2f}"])
    print(table(rows, ["function", "baseline [s]", "calls", "new [s]", "calls", "difference"]))
    page.write()
    return 0


if __name__ == "__main__":
    sys.exit(main())
