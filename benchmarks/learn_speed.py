"""Time to learn a model of 4, 8 and 16 parts from 1000 frames, today's code beside a
baseline commit's in the same run, and whether both select the same links.

Synthetic tracks: part p0 fixed; part k > 0 moves relative to p0 (cycling through
rigid, prismatic and rotational links), every part seen in every frame, noise 2 mm /
0.6 deg. The tracks are made once here and learned by each code version in a fresh
process (``vision-artic learn``'s situation: worker start-up counted, imports not): the
working tree's code, and the baseline ``--baseline-ref`` (default :data:`BASELINE_REF`,
the learner before it was made faster) exported by ``git archive`` into a directory
under the temporary directory and run with ``PYTHONPATH`` pointing at it (nothing
installed; ``none`` skips it). Each row gives the 1-minute load average when it started
(the machine is shared), wall-clock seconds of both, the speed-up, CPU seconds of both
(worker processes included), the wall-clock seconds of the new code's two
stages (the pairs' model selection, ``score_pairs``, and the search for loops over the
graph of pairs, ``select_structure``, "-" where the code has none), whether the two
selected the same tree links (parent, child, type, dof), with a digest of the new code's,
and how many links the new code added to close loops (its loop search: every part of
these tracks follows the same motion u(t), so the parts are coupled and a loop through
two moving parts can lower the mechanism's DOF). ``--repeats N`` learns each size N
times with each version, alternately: the run of median wall-clock time is shown, and
the CPU seconds as the median with their range over the repeats (the noise).
Targets (2 cores): 4 parts x 1000 frames under 2 s, 16 parts x 1000 frames under 40 s.

    python benchmarks/learn_speed.py [--fast] [--sizes PxF,...] [--jobs N]
        [--likelihood max|mc|both] [--baseline-ref COMMIT|none] [--repeats N] [--links]
        [--no-error-bars]
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import IMPORT_FROM_ARGV1, export_tree, parser, table  # noqa: E402
from measurements import Section  # noqa: E402

from vision_artic.core.tracks import Tracks  # noqa: E402
from vision_artic.geometry import make_transforms, to_pq  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
#: The learner as it was before it was made faster (4 parts x 1000 frames in 4.4 s idle).
BASELINE_REF = "0874a99"

#: Learns the tracks of an .npz in this process and prints one JSON line; runs under
#: either code version (the pre-restructuring layout has ``vision_artic.learn`` and
#: ``LearnConfig(likelihood=...)``).
RUNNER = IMPORT_FROM_ARGV1 + r"""
import json, os, time, warnings, logging
warnings.filterwarnings("ignore")
logging.basicConfig(level=logging.ERROR)
import numpy as np
path, lik, jobs, bars = sys.argv[2:6]
import vision_artic
extra = {} if jobs == "default" else {"n_jobs": int(jobs)}
stages = {}
try:
    from vision_artic.core.tracks import Tracks
    from vision_artic.learning import learn as learn_module
    from vision_artic.learning.learn import LearnConfig, learn_tracks
    try:
        from vision_artic.core.selection_config import SelectionConfig
    except ImportError:  # before the settings moved to core (e.g. fa5ec1e)
        from vision_artic.learning.models.selection import SelectionConfig
    config = LearnConfig(selection=SelectionConfig(likelihood=lik), progress=False, **extra)
    if bars == "off" and hasattr(config, "uncertainty"):  # code with error bars: none
        config.uncertainty.n_boot = 0
    # wall-clock seconds of the stages this code has: the pairs' model selection and,
    # where there is one, the search for loops over the graph of pairs
    for stage in ("score_pairs", "select_structure"):
        if hasattr(learn_module, stage):
            def timed(*a, _f=getattr(learn_module, stage), _s=stage, **k):
                t = time.perf_counter()
                try:
                    return _f(*a, **k)
                finally:
                    stages[_s] = stages.get(_s, 0.0) + time.perf_counter() - t
            setattr(learn_module, stage, timed)
except ImportError:
    from vision_artic.io.tracks import Tracks
    from vision_artic.learn import LearnConfig, learn_tracks
    config = LearnConfig(likelihood=lik, progress=False, **extra)
d = np.load(path)
tracks = Tracks(d["frame"], d["time"], d["marker"], d["p"], d["q"], source="synthetic")
t0, c0 = time.perf_counter(), os.times()
model = learn_tracks(tracks, config)
wall, c1 = time.perf_counter() - t0, os.times()
cpu = sum(c1[:4]) - sum(c0[:4])
# the tree's links (what both versions choose) and the links closing loops (the loop
# search of newer code; the benchmark's parts all follow one motion, so its tree links
# are coupled and it may close loops between them)
links = sorted([lk.parent, lk.child, lk.type, lk.dof] for lk in model.links
               if not getattr(lk, "loop", False))
loops = sorted([lk.parent, lk.child, lk.type, lk.dof] for lk in model.links
               if getattr(lk, "loop", False))
print(json.dumps({"wall": wall, "cpu": cpu, "links": links, "loops": loops, "stages": stages,
                  "package": os.path.dirname(vision_artic.__file__)}))
"""


def _median_run(runs: list[dict]) -> dict:
    """The run of median wall-clock time of ``runs`` (one code version, repeated)."""
    return sorted(runs, key=lambda r: r["wall"])[len(runs) // 2]


def _spread(values: list[float]) -> str:
    """Median of ``values`` [s], with their range over the repeats when there are
    several (the noise of a shared machine)."""
    v = sorted(values)
    med = f"{v[len(v) // 2]:.1f}"
    return med if len(v) == 1 else f"{med} ({v[0]:.1f}-{v[-1]:.1f})"


def synthetic_tracks(n_parts: int, n_frames: int, seed: int) -> Tracks:
    """Tracks of ``n_parts`` markers; marker k's motion relative to marker 0 is rigid,
    prismatic or rotational (k mod 3)."""
    rng = np.random.default_rng(seed)
    u = 0.5 - 0.5 * np.cos(np.linspace(0, 4 * np.pi, n_frames))
    cam_T_0 = make_transforms(Rotation.from_euler("xyz", [0.2, -0.1, 0.3]), [[0, 0, 1.5]])[0]
    rows = [np.broadcast_to(cam_T_0, (n_frames, 4, 4))]
    for k in range(1, n_parts):
        off = rng.uniform(-0.4, 0.4, 3)
        kind = k % 3
        if kind == 0:
            T = make_transforms(None, np.tile(off, (n_frames, 1)))
        elif kind == 1:
            ax = rng.normal(size=3)
            T = make_transforms(None, off + 0.3 * u[:, None] * ax / np.linalg.norm(ax))
        else:
            ax = rng.normal(size=3)
            R = Rotation.from_rotvec(1.2 * u[:, None] * ax / np.linalg.norm(ax))
            T = make_transforms(R, off) @ make_transforms(None, [[0.2, 0, 0]])
        rows.append(cam_T_0 @ T)
    frame = np.tile(np.arange(n_frames), n_parts)
    marker = np.repeat(np.arange(n_parts), n_frames)
    p, q = to_pq(np.concatenate(rows))
    p = p + rng.normal(0, 0.002, p.shape)
    q = (Rotation.from_quat(q) * Rotation.from_rotvec(rng.normal(0, 0.01, p.shape))).as_quat()
    return Tracks(frame, frame / 30.0, marker, p, q, source="synthetic")


def run_learner(code: Path, npz: Path, likelihood: str, jobs: int | None,
                error_bars: bool = True) -> dict:
    """Learn the tracks of ``npz`` in a fresh process importing ``vision_artic`` from
    ``code`` (without the links' error bars when ``error_bars`` is False and the code
    has them); the runner's JSON result."""
    env = dict(os.environ, PYTHONPATH=str(code))
    proc = subprocess.run([sys.executable, "-c", RUNNER, str(code), str(npz), likelihood,
                           "default" if jobs is None else str(jobs),
                           "on" if error_bars else "off"],
                          capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        raise RuntimeError(f"learning with the code in {code} failed:\n{proc.stderr}")
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    if Path(res["package"]).resolve() != (code / "vision_artic").resolve():
        raise RuntimeError(f"imported {res['package']} instead of the code in {code}")
    return res


def main() -> int:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--jobs", type=int, default=None,
                   help="processes over pairs (default: LearnConfig's default)")
    p.add_argument("--sizes", default="", help="comma-separated PARTSxFRAMES, e.g. 4x1000")
    p.add_argument("--likelihood", choices=("max", "mc", "both"), default="max")
    p.add_argument("--baseline-ref", default=BASELINE_REF,
                   help=f"commit of the baseline code (default {BASELINE_REF}); none: skip it")
    p.add_argument("--repeats", type=int, default=1,
                   help="learn each size this many times with each code version, "
                        "alternately (median run; CPU range shown)")
    p.add_argument("--links", action="store_true", help="print the selected links")
    p.add_argument("--no-error-bars", action="store_true",
                   help="learn without the links' error bars (UncertaintyConfig.n_boot=0) "
                        "where the code has them: the same work as a baseline without them")
    args = p.parse_args()
    page = Section("learn_speed", args)
    if args.no_error_bars:  # not the default's figures: a section of its own
        page.name = "learn_speed_without_error_bars"
    if args.sizes:
        sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    elif args.fast:
        sizes = [(4, 300), (4, 1000)]
    else:
        sizes = [(4, 1000), (8, 1000), (16, 1000)]
    liks = ("max", "mc") if args.likelihood == "both" else (args.likelihood,)
    base = None if args.baseline_ref == "none" else export_tree(args.baseline_ref)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n_parts, n_frames in sizes:
            t = synthetic_tracks(n_parts, n_frames, args.seed)
            npz = Path(tmp) / f"{n_parts}x{n_frames}.npz"
            np.savez(npz, frame=t.frame, time=t.time, marker=t.marker, p=t.position, q=t.quat_xyzw)
            n_pairs = n_parts * (n_parts - 1) // 2
            for lik in liks:
                load = os.getloadavg()[0]
                olds, news = [], []
                for _ in range(args.repeats):  # alternately, so both see the same load
                    bars = not args.no_error_bars
                    olds.append(run_learner(base, npz, lik, args.jobs, bars) if base else None)
                    news.append(run_learner(REPO, npz, lik, args.jobs, bars))
                old, new = _median_run(olds) if base else None, _median_run(news)
                if args.links:
                    for name, r in (("baseline", old), ("new", new)):
                        if r:
                            print(f"{n_parts}x{n_frames} {lik} {name}: {r['links']}, loops "
                                  f"{r.get('loops', [])}", file=sys.stderr)
                row = [f"{n_parts} x {n_frames}", lik, n_pairs, f"{load:.1f}"]
                if old:
                    row += [f"{old['wall']:.1f}", f"{new['wall']:.1f}",
                            f"{old['wall'] / new['wall']:.1f}x"]
                else:
                    row += ["-", f"{new['wall']:.1f}", "-"]
                st = new.get("stages", {})
                row += [_spread([r["cpu"] for r in olds]) if base else "-",
                        _spread([r["cpu"] for r in news]),
                        *(f"{st[k]:.1f}" if k in st else "-"
                          for k in ("score_pairs", "select_structure")),
                        f"{new['wall'] / n_pairs:.2f}",
                        ("yes" if old['links'] == new['links'] else "NO") if old else "-",
                        hashlib.sha1(repr(new["links"]).encode()).hexdigest()[:8],
                        len(new.get("loops", []))]
                rows.append(row)
                print(f"{n_parts} parts x {n_frames} frames ({lik}) done", file=sys.stderr,
                      flush=True)
    ref = args.baseline_ref if base else "none"
    head = ["parts x frames", "likelihood", "pairs", "load", f"baseline {ref} [s]", "new [s]",
            "speed-up", "baseline cpu [s]", "new cpu [s]", "new pairs [s]",
            "new structure [s]", "new s/pair",
            "same tree links", "links (new)", "loop links (new)"]
    print(table(rows, head))
    page.write()
    return 0


if __name__ == "__main__":
    sys.exit(main())
