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
from pathlib import Path

import numpy as np
from common import IMPORT_FROM_ARGV1, REPO, TRACK_ANY_LAYOUT, export_tree, table
from measurements import Section, add_write_flag
from track_speed import BASELINE_REF

from vision_artic.geometry import pose_errors
from vision_artic.io.tracks import read_tracks

VIDEOS = ("cabinet", "garage_door", "microwave", "table_on_floor", "yard_stick", "four_bar")

#: ``python -c RUNNER CODE ROOT VIDEOS``: one JSON line per video, the tracks that
#: ``track_video`` of the package at CODE finds (frame, marker, cam_T_marker).
RUNNER = IMPORT_FROM_ARGV1 + TRACK_ANY_LAYOUT + r"""
import json
from pathlib import Path
from vision_artic.io.calibration import read_calibration

for name in sys.argv[3].split(","):
    folder = Path(sys.argv[2]) / "videos" / name
    gt = json.loads((folder / "ground_truth.json").read_text())
    sizes = {int(k): float(v) for k, v in gt["marker_sizes"].items()}
    tracks = track_file(folder / "video.mp4", read_calibration(folder / "calib.yaml"),
                        TrackConfig(dictionary=gt["dictionary"], marker_sizes=sizes))
    print(json.dumps({"video": name, "frame": tracks.frame.tolist(),
                      "marker": tracks.marker.tolist(),
                      "T": tracks.matrices().tolist()}), flush=True)
"""


def run(code: str, videos: list[str], root: str = str(REPO)) -> dict[str, dict]:
    """Each video's errors with the package at ``code`` (a folder holding vision_artic/)
    against ``ROOT/videos/<video>/tracks_gt.csv`` (read and scored by the working tree):
    ``{video: {(frame, marker): (position mm, orientation deg)}}``."""
    done = subprocess.run([sys.executable, "-c", RUNNER, code, root, ",".join(videos)],
                          capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"the runner for {code} failed:\n{done.stderr[-2000:]}")
    out = {}
    for line in done.stdout.splitlines():
        if not line.startswith("{"):
            continue
        r = json.loads(line)
        truth = read_tracks(Path(root) / "videos" / r["video"] / "tracks_gt.csv")
        row = {(f, m): k for k, (f, m) in enumerate(zip(truth.frame.tolist(),
                                                         truth.marker.tolist(), strict=True))}
        keys = [k for k in zip(r["frame"], r["marker"], strict=True) if k in row]
        have = [k in row for k in zip(r["frame"], r["marker"], strict=True)]
        dp, dr = pose_errors(np.asarray(r["T"]).reshape(-1, 4, 4)[have],
                             truth.matrices()[[row[k] for k in keys]])
        out[r["video"]] = {k: (1e3 * p, float(np.degrees(a)))
                           for k, p, a in zip(keys, dp, dr, strict=True)}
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
    add_write_flag(ap)
    args = ap.parse_args()
    page = Section("shipped_accuracy", args)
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
    page.write()


if __name__ == "__main__":
    main()
