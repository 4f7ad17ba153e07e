"""Accuracy of `track` on the shipped videos against their ground truth, beside a baseline.

For every ``videos/<scene>/`` (rendered, 720p H.264 at crf 26; the truth is the
simulator's ``tracks_gt.csv``): observations found, median and 90th percentile position
(mm) and orientation (deg) error and flips (> 10 deg) of ``track_video`` with its
defaults, for the working tree and for a baseline commit (``--baseline-ref``, default
the one ``track_speed.py`` compares with), each in its own process
(``common.export_tree``). The issue that made near-head-on markers more exact asked that
nothing here gets worse by more than 5%.

    python benchmarks/shipped_accuracy.py [--baseline-ref REF] [--only cabinet,...]
        [--root DIR]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np
from common import IMPORT_FROM_ARGV1, REPO, export_tree, table
from track_speed import BASELINE_REF

VIDEOS = ("cabinet", "garage_door", "microwave", "table_on_floor", "yard_stick", "four_bar")

RUNNER = IMPORT_FROM_ARGV1 + r"""
import json
import numpy as np
from pathlib import Path
from scipy.spatial.transform import Rotation
from vision_artic.geometry import pose_errors
from vision_artic.io.calibration import read_calibration
try:
    from vision_artic.tracking.track import TrackConfig, track_video
except ImportError:  # the layout before tracking/
    from vision_artic.track import TrackConfig, track_video

for name in sys.argv[3].split(","):
    folder = Path(sys.argv[2]) / "videos" / name
    gt = json.loads((folder / "ground_truth.json").read_text())
    cam = read_calibration(folder / "calib.yaml")
    sizes = {int(k): float(v) for k, v in gt["marker_sizes"].items()}
    tracks = track_video(folder / "video.mp4", cam,
                         TrackConfig(dictionary=gt["dictionary"], marker_sizes=sizes),
                         progress=False)
    d = np.genfromtxt(folder / "tracks_gt.csv", delimiter=",", names=True)
    truth = {}
    for r in d:
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat([r["qx"], r["qy"], r["qz"], r["qw"]]).as_matrix()
        T[:3, 3] = [r["tx"], r["ty"], r["tz"]]
        truth[(int(r["frame"]), int(r["marker"]))] = T
    keys = [(int(f), int(m)) for f, m in zip(tracks.frame, tracks.marker)]
    have = np.array([k in truth for k in keys])
    dp, dr = pose_errors(tracks.matrices()[have],
                         np.array([truth[k] for k in keys if k in truth]))
    dp, dr = dp * 1e3, np.degrees(dr)
    print(json.dumps({"video": name, "keys": [k for k in keys if k in truth],
                      "pos": dp.tolist(), "rot": dr.tolist()}), flush=True)
"""


def run(code: str, videos: list[str], root: str = str(REPO)) -> dict[str, dict]:
    """Each video's errors with the package at ``code`` (a folder holding vision_artic/):
    ``{video: {(frame, marker): (position mm, orientation deg)}}``."""
    done = subprocess.run([sys.executable, "-c", RUNNER, code, root, ",".join(videos)],
                          capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"the runner for {code} failed:\n{done.stderr[-2000:]}")
    out = {}
    for line in done.stdout.splitlines():
        if line.startswith("{"):
            r = json.loads(line)
            out[r["video"]] = {tuple(k): (p, a) for k, p, a in zip(r["keys"], r["pos"], r["rot"],
                                                                   strict=True)}
    return out


def stats(errors: dict, keys) -> list[str]:
    """Median and p90 position (mm) and orientation (deg) and flips over ``keys``."""
    e = np.array([errors[k] for k in keys]).reshape(-1, 2)
    if len(e) == 0:
        return ["-"] * 5
    return [f"{np.median(e[:, 0]):.3f}", f"{np.percentile(e[:, 0], 90):.2f}",
            f"{np.median(e[:, 1]):.3f}", f"{np.percentile(e[:, 1], 90):.3f}",
            str(int((e[:, 1] > 10).sum()))]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-ref", default=BASELINE_REF)
    ap.add_argument("--only", default=",".join(VIDEOS), help="comma-separated videos")
    ap.add_argument("--root", default=str(REPO),
                    help="the folder holding videos/ (default the repository's; e.g. a "
                         "re-render: python pipelines/render_all.py --root DIR --only ...)")
    args = ap.parse_args()
    videos = args.only.split(",")
    new = run(str(REPO), videos, args.root)
    base = run(str(export_tree(args.baseline_ref)), videos, args.root)
    rows = []
    for v in videos:
        b, n = base.get(v, {}), new.get(v, {})
        common = sorted(set(b) & set(n))
        rows.append([v, "all", len(b), len(n)] + stats(b, b) + stats(n, n))
        rows.append([v, "common", len(common), len(common)]
                    + stats(b, common) + stats(n, common))
    print(table(rows, ["video", "obs", "n base", "n ours", "pos base", "p90", "rot base",
                       "p90", "flips", "pos ours", "p90", "rot ours", "p90", "flips"]))
    print(f"(baseline {args.baseline_ref}; position mm, orientation deg, against "
          "tracks_gt.csv; all: every observation each found, common: those both found)")


if __name__ == "__main__":
    main()
