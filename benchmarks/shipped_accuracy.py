"""Accuracy of `track` on the shipped videos against their ground truth, beside a baseline.

For every ``videos/<scene>/`` (rendered, 720p H.264 at crf 26; the truth is the
simulator's ``tracks_gt.csv``): observations found, median and 90th percentile position
(mm) and orientation (deg) error and flips (> 10 deg) of ``track_video`` with its
defaults, for the working tree and for a baseline commit (``--baseline-ref``, default
the one ``track_speed.py`` compares with), each in its own process
(``common.export_tree``). The issue that made near-head-on markers more exact asked that
nothing here gets worse by more than 5%.

    python benchmarks/shipped_accuracy.py [--baseline-ref REF] [--only cabinet,...]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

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
from vision_artic.tracking.config import TrackConfig
from vision_artic.tracking.track import track_video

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
    print(json.dumps({"video": name, "n": int(have.sum()),
                      "pos": float(np.median(dp)), "pos90": float(np.percentile(dp, 90)),
                      "rot": float(np.median(dr)), "rot90": float(np.percentile(dr, 90)),
                      "flips": int((dr > 10).sum())}), flush=True)
"""


def run(code: str, videos: list[str]) -> dict[str, dict]:
    """Each video's scores with the package at ``code`` (a folder holding vision_artic/)."""
    out = subprocess.run([sys.executable, "-c", RUNNER, code, str(REPO), ",".join(videos)],
                         check=True, capture_output=True, text=True).stdout
    rows = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    return {r["video"]: r for r in rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline-ref", default=BASELINE_REF)
    ap.add_argument("--only", default=",".join(VIDEOS), help="comma-separated videos")
    args = ap.parse_args()
    videos = args.only.split(",")
    new = run(str(REPO), videos)
    base = run(str(export_tree(args.baseline_ref)), videos)
    rows = []
    for v in videos:
        b, n = base[v], new[v]
        rows.append([v, b["n"], n["n"], f"{b['pos']:.3f}", f"{n['pos']:.3f}",
                     f"{b['pos90']:.2f}", f"{n['pos90']:.2f}", f"{b['rot']:.3f}",
                     f"{n['rot']:.3f}", f"{b['rot90']:.3f}", f"{n['rot90']:.3f}",
                     f"{b['flips']}/{n['flips']}"])
    print(table(rows, ["video", "n base", "n ours", "pos base", "pos ours", "p90 base",
                       "p90 ours", "rot base", "rot ours", "p90 base", "p90 ours",
                       "flips base/ours"]))
    print(f"(baseline {args.baseline_ref}; position mm, orientation deg, against "
          "tracks_gt.csv; n: observations matched to the truth)")


if __name__ == "__main__":
    main()
