"""Benchmark of `vision-artic batch`: wall time on 1 and 2 Dask workers against running
`vision-artic process` on the same videos one after another.

The videos: the shipped ones (videos/<scene>/video.mp4) and re-renders of each scene with
other seeds (720p, the shipped settings; rendered once into WORKDIR/renders/). Every
command runs as a user would run it, a fresh process; each model is checked against its
ground truth. `process` uses both cores by itself (OpenCV's threads, the learner's pair
workers); `batch` gives each video one core.

    python benchmarks/batch_scaling.py [--scenes cabinet,microwave] [--renders 1]
        [--repeat N] [--workdir DIR] [--fast]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import table
from measurements import Section, add_write_flag

from vision_artic.batch.inputs import unique_names
from vision_artic.errors import VisionArticError
from vision_artic.io.model_file import read_model
from vision_artic.render.scene import RenderSettings, render_scene
from vision_artic.sim.truth import compare_with_truth

ROOT = Path(__file__).resolve().parents[1]
CALIB = ROOT / "calib" / "camera_720p.yaml"
#: Length of each shipped scene, seconds (as pipelines/render_all.py renders them).
SECONDS = {"table_on_floor": 18.0, "cabinet": 12.0, "microwave": 12.0, "garage_door": 12.0,
           "yard_stick": 12.0}


def _videos(scenes: list[str], renders: int, workdir: Path) -> list[Path]:
    """Folders holding video.mp4 and ground_truth.json: the shipped ones, then the
    re-renders (seeds 1..renders), rendered when missing."""
    out = [ROOT / "videos" / s for s in scenes]
    for seed in range(1, renders + 1):
        for s in scenes:
            d = workdir / "renders" / f"{s}_seed{seed}"
            if not (d / "ground_truth.json").is_file():
                t0 = time.perf_counter()
                render_scene(s, d, RenderSettings(seconds=SECONDS[s], seed=seed),
                             progress=False)
                print(f"rendered {d.name} in {time.perf_counter() - t0:.0f} s", flush=True)
            out.append(d)
    return out


def _sizes(folder: Path) -> str:
    gt = json.loads((folder / "ground_truth.json").read_text())
    return ",".join(f"{k}={v}" for k, v in gt["marker_sizes"].items())


def _truth_ok(folder: Path, outdir: Path) -> bool:
    gt = json.loads((folder / "ground_truth.json").read_text())
    model = outdir / "model.json"
    try:
        return model.is_file() and not compare_with_truth(read_model(model), gt)
    except VisionArticError as exc:  # counted as wrong, said why
        print(f"cannot read back {model}: {exc}", flush=True)
        return False


def _run(argv: list[str]) -> None:
    r = subprocess.run(argv, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(argv[2:5])}... failed: {r.stderr.strip()[-500:]}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", default=",".join(SECONDS), help="scenes (default: all five)")
    p.add_argument("--renders", type=int, default=1,
                   help="re-renders of each scene besides the shipped video (default 1)")
    p.add_argument("--workdir", type=Path, default=None,
                   help="keep re-renders and outputs here (default: a temporary folder)")
    p.add_argument("--repeat", type=int, default=1,
                   help="runs of each mode, in rotating order; the median is shown")
    p.add_argument("--fast", action="store_true",
                   help="two scenes, no re-render, one CV repeat")
    add_write_flag(p)
    args = p.parse_args()
    page = Section("batch_scaling", args)
    scenes = ["microwave", "garage_door"] if args.fast else args.scenes.split(",")
    renders = 0 if args.fast else args.renders
    with tempfile.TemporaryDirectory() as tmp:
        work = args.workdir or Path(tmp)
        folders = _videos(scenes, renders, work)
        extra = ["--repeats", "1"] if args.fast else []
        listing = work / "videos.txt"
        listing.write_text("".join(f"{f / 'video.mp4'} marker-sizes={_sizes(f)}\n"
                                   for f in folders))
        frames = sum(json.loads((f / "ground_truth.json").read_text())["n_frames"]
                     for f in folders)
        print(f"{len(folders)} videos, {frames} frames; load average "
              f"{os.getloadavg()[0]:.1f}, {os.cpu_count()} cores", flush=True)
        exe = [sys.executable, "-m", "vision_artic"]
        names = unique_names([str(f / "video.mp4") for f in folders])  # batch's folders

        def sequential(out: Path) -> list[Path]:
            for f in folders:
                _run([*exe, "process", str(f / "video.mp4"), "--calib", str(CALIB),
                      "--marker-sizes", _sizes(f), "-o", str(out / f.name), "--no-progress",
                      *extra])
            return [out / f.name for f in folders]

        def batch(workers: int, out: Path) -> list[Path]:
            _run([*exe, "batch", str(listing), "-o", str(out), "--calib", str(CALIB),
                  "--marker-size", "0.06", "--workers", str(workers), "--no-progress", *extra])
            return [out / n for n in names]

        modes = {"process, one after another": sequential,
                 "batch --workers 1": lambda out: batch(1, out),
                 "batch --workers 2": lambda out: batch(2, out)}
        walls: dict[str, list[float]] = {m: [] for m in modes}
        ok: dict[str, int] = {}
        order = list(modes)
        for k in range(args.repeat):  # the order rotates so that load drifts spread out
            for m in order[k % len(order):] + order[:k % len(order)]:
                out = work / f"run{k}" / f"mode{order.index(m)}"
                shutil.rmtree(out, ignore_errors=True)  # a batch would skip earlier outputs
                t0 = time.perf_counter()
                outdirs = modes[m](out)
                walls[m].append(time.perf_counter() - t0)
                ok[m] = sum(_truth_ok(f, d) for f, d in zip(folders, outdirs, strict=True))
        base = statistics.median(walls[order[0]])
        rows = []
        for m in order:
            wall = statistics.median(walls[m])
            rows.append([m, f"{wall:.1f}", " ".join(f"{w:.0f}" for w in walls[m]),
                         f"{base / wall:.2f}", f"{wall / len(folders):.1f}",
                         f"{ok[m]}/{len(folders)}"])
        print(table(rows, ["run", "wall s (median)", "each run s", "speed-up",
                           "s per video", "truth ok (last run)"]))
        print(f"load average at the end {os.getloadavg()[0]:.1f}")
    page.write()
    return 0


if __name__ == "__main__":
    sys.exit(main())
