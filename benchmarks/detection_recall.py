"""Marker poses found by plain OpenCV and by `vision-artic track`, side by side, per input.

Plain OpenCV: the default ``cv2.aruco.ArucoDetector`` and ``cv2.solvePnP`` with
``SOLVEPNP_IPPE_SQUARE``; a pose counts when it is finite and in front of the camera
(every printed copy of an id counts, as OpenCV reports each). Ours: the command line
``vision-artic track --detector-profile fast|thorough`` run on the same input. Per input
the table gives the number of poses of each, ours/OpenCV, the OpenCV poses that ours
misses (same frame and id, centre within half a marker side), how many of OpenCV's poses
are more oblique than the tracker's 75 degree grazing cut (excepted from the target), the
accuracy and the tracker's wall time.

Inputs: the real images and video of ``tests/data`` (``aruco_video``, ``opencv_aruco``,
``apriltag``, ``duckietown``, ``ubiquity``), the shipped ``videos/<scene>/video.mp4`` and
boards rendered here with ``cv2.aruco`` (``generateImage`` warped by a homography, 3x3
supersampled, defocus, noise): a GridBoard, a ChArUco board, a "chessboard" of 18
markers touching at their corners (unique ids, and ids printed three times), markers near
the image border, small markers (10-18 px a side) and motion blur (6-12 px).

Accuracy (``acc`` columns, OpenCV | fast | thorough): renders and shipped videos, median
position error (mm) / orientation error (deg) against ground truth, and ``flips``
(orientation error above 10 deg); ``aruco_video``, median deviation of marker-to-marker
distances from the sheet's layout (mm, the layout being the per-pair median over all
three methods: the README gives none) and the share of relative orientations more than
20 deg from the pair's mean; the AprilTag photos, median corner distance to the AprilTag
3 reference detections (px); duckietown, median error of the relative rotation of every
pair of images against the difference of the angles in their file names (deg). Images
without a calibration use K = [w, 0, (w-1)/2; 0, w, (h-1)/2] (marked ``K*``); poses there
count, their scale is arbitrary. ``fN``: N flips.

    python benchmarks/detection_recall.py [--only NAME,...] [--frames N] [--keep DIR]
        [--command "python other_cli.py"]
"""

from __future__ import annotations

import argparse
import csv
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from baselines import Pose, plain_opencv, side_px, view_angle_deg
from common import table
from detection_inputs import (
    Input,
    read_calib,
    read_frames,
    real_inputs,
    rendered_inputs,
    shipped_inputs,
)
from measurements import Section, add_write_flag
from scipy.spatial.transform import Rotation

PROFILES = ("fast", "thorough")
MAX_VIEW_DEG = 75.0


# ----------------------------------------------------------------------- the two trackers

def opencv_poses(inp: Input) -> list[Pose]:
    """Plain OpenCV's poses (benchmarks/baselines.py) on the input's frames."""
    K, D = read_calib(inp.calib)
    return plain_opencv(read_frames(inp.source), inp.dictionary, inp.size_of, K, D)


def ours(inp: Input, profile: str, tmp: Path, command: list[str]) -> tuple[list[Pose], float]:
    """Poses of `vision-artic track --detector-profile PROFILE`, and its wall time (s)."""
    out = tmp / f"{inp.name}_{profile}.csv"
    cmd = [*command, "track", inp.source, "--calib", inp.calib,
           "--dict", inp.dictionary, "--detector-profile", profile, "--no-progress",
           "-o", str(out)]
    if isinstance(inp.sizes, dict):
        cmd += ["--marker-sizes", ",".join(f"{k}={v}" for k, v in sorted(inp.sizes.items()))]
    else:
        cmd += ["--marker-size", str(inp.sizes)]
    t0 = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        raise RuntimeError(f"{inp.name}: track failed ({res.returncode}): {res.stderr.strip()}")
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, inp.dictionary))
    n_ids = int(d.bytesList.shape[0])
    poses = []
    with open(out, newline="") as f:
        for r in csv.DictReader(f):
            T = np.eye(4)
            T[:3, :3] = Rotation.from_quat([float(r[k]) for k in ("qx", "qy", "qz", "qw")]
                                           ).as_matrix()
            T[:3, 3] = [float(r[k]) for k in ("tx", "ty", "tz")]
            c = np.array([[float(r[f"c{j}x"]), float(r[f"c{j}y"])] for j in range(4)])
            # a tracker that numbers printed copies apart reports copy k of id m as
            # m + k * (the dictionary's size)
            marker = int(r["marker"]) % n_ids
            poses.append(Pose(int(r["frame"]), marker, c.mean(0), side_px(c), T, c))
    return poses, wall


def match(ref: list[Pose], other: list[Pose]) -> list[tuple[Pose, Pose | None]]:
    """Each pose of ``ref`` with the pose of ``other`` of its frame and id whose centre is
    within half a marker side (None when there is none)."""
    index: dict[tuple[int, int], list[Pose]] = {}
    for p in other:
        index.setdefault((p.frame, p.marker), []).append(p)
    out = []
    for p in ref:
        cands = index.get((p.frame, p.marker), [])
        best = min(cands, key=lambda q: np.linalg.norm(q.centre - p.centre), default=None)
        if best is not None and np.linalg.norm(best.centre - p.centre) > 0.5 * p.side_px:
            best = None
        out.append((p, best))
    return out


# ------------------------------------------------------------------------------- accuracy

def rot_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def acc_truth(inp: Input, poses: list[Pose]) -> str:
    """Median position (mm) / orientation (deg) error against the ground truth, flips."""
    dp, dr = [], []
    for p in poses:
        gts = inp.truth.get((p.frame, p.marker), [])
        if not gts:
            continue
        T = min(gts, key=lambda G: np.linalg.norm(G[:3, 3] - p.T[:3, 3]))
        dp.append(1e3 * np.linalg.norm(T[:3, 3] - p.T[:3, 3]))
        dr.append(rot_deg(T[:3, :3], p.T[:3, :3]))
    if not dp:
        return "-"
    flips = int(np.sum(np.asarray(dr) > 10.0))
    return f"{np.median(dp):.1f}/{np.median(dr):.2f}" + (f" f{flips}" if flips else "")


def sheet_layout(all_poses: list[list[Pose]]) -> dict:
    """Per marker pair: the median distance (m) and the robust mean relative rotation over
    every method's frames that saw both."""
    dist: dict[tuple[int, int], list[float]] = {}
    rel: dict[tuple[int, int], list[np.ndarray]] = {}
    for poses in all_poses:
        for (a, b), (Ta, Tb) in _pairs(poses):
            dist.setdefault((a, b), []).append(np.linalg.norm(Ta[:3, 3] - Tb[:3, 3]))
            rel.setdefault((a, b), []).append(Ta[:3, :3].T @ Tb[:3, :3])
    layout = {}
    for k, ds in dist.items():
        R = Rotation.from_matrix(np.asarray(rel[k])).mean().as_matrix()
        near = [r for r in rel[k] if rot_deg(R, r) < 10.0]
        if near:
            R = Rotation.from_matrix(np.asarray(near)).mean().as_matrix()
        layout[k] = (float(np.median(ds)), R)
    return layout


def _pairs(poses: list[Pose]):
    by_frame: dict[int, dict[int, np.ndarray]] = {}
    for p in poses:
        by_frame.setdefault(p.frame, {})[p.marker] = p.T
    for seen in by_frame.values():
        ids = sorted(seen)
        for i, a in enumerate(ids):
            for b in ids[i + 1:]:
                yield (a, b), (seen[a], seen[b])


def acc_sheet(layout: dict, poses: list[Pose]) -> str:
    dd, flips, n = [], 0, 0
    for k, (Ta, Tb) in _pairs(poses):
        d, R = layout[k]
        dd.append(1e3 * abs(np.linalg.norm(Ta[:3, 3] - Tb[:3, 3]) - d))
        flips += rot_deg(R, Ta[:3, :3].T @ Tb[:3, :3]) > 20.0
        n += 1
    return f"{np.median(dd):.2f}mm f{100 * flips / max(n, 1):.0f}%" if dd else "-"


def acc_apriltag(inp: Input, poses: list[Pose]) -> str:
    """Median corner distance (px) to the AprilTag 3 reference detections."""
    refs = inp.extra["reference"]  # frame -> (k, 4, 2), OpenCV's pixel convention
    errs = []
    for p in poses:
        ref = refs.get(p.frame)
        if ref is None or not len(ref):
            continue
        r = ref[np.argmin(np.linalg.norm(ref.mean(axis=1) - p.centre, axis=1))]
        if np.linalg.norm(r.mean(axis=0) - p.centre) > 0.5 * p.side_px:
            continue
        dist = np.linalg.norm(p.corners[:, None] - r[None], axis=2)
        errs.extend(dist.min(axis=1))
    return f"{np.median(errs):.2f}px" if errs else "-"


def acc_duckietown(inp: Input, poses: list[Pose]) -> str:
    """Median over all pairs of images of |angle(R_i^T R_j) - |yaw_i - yaw_j||, degrees."""
    angles = inp.extra["angles"]  # frame -> yaw in the file name, degrees
    errs = [abs(rot_deg(a.T[:3, :3], b.T[:3, :3]) - abs(angles[a.frame] - angles[b.frame]))
            for k, a in enumerate(poses) for b in poses[k + 1:] if a.frame != b.frame]
    return f"{np.median(errs):.2f}deg" if errs else "-"


# ------------------------------------------------------------------------------- the table

def evaluate(inp: Input, tmp: Path, command: list[str]) -> list:
    cv_poses = opencv_poses(inp)
    ours_poses = {}
    walls = {}
    for prof in PROFILES:
        ours_poses[prof], walls[prof] = ours(inp, prof, tmp, command)
    grazing = sum(view_angle_deg(p.T) > MAX_VIEW_DEG for p in cv_poses)
    row = [inp.name + (" K*" if inp.assumed_k else ""), len({p.frame for p in cv_poses}),
           len(cv_poses), grazing]
    target = [p for p in cv_poses if view_angle_deg(p.T) <= MAX_VIEW_DEG]
    for prof in PROFILES:
        n = len(ours_poses[prof])
        missed = sum(q is None for _, q in match(target, ours_poses[prof]))
        ratio = 100.0 * n / len(cv_poses) if cv_poses else float("nan")
        recall = 100.0 * (len(target) - missed) / len(target) if target else float("nan")
        row += [n, f"{ratio:.0f}%", missed, f"{recall:.1f}%"]
    methods = [cv_poses, ours_poses["fast"], ours_poses["thorough"]]
    if inp.accuracy == "truth":
        acc = [acc_truth(inp, m) for m in methods]
    elif inp.accuracy == "sheet":
        layout = sheet_layout(methods)
        acc = [acc_sheet(layout, m) for m in methods]
    elif inp.accuracy == "apriltag":
        acc = [acc_apriltag(inp, m) for m in methods]
    elif inp.accuracy == "duckietown":
        acc = [acc_duckietown(inp, m) for m in methods]
    else:
        acc = ["-"] * 3
    row += [" | ".join(acc), f"{walls['fast']:.1f}/{walls['thorough']:.1f}"]
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=None, help="comma-separated input names (prefixes)")
    ap.add_argument("--frames", type=int, default=None,
                    help="only the first N frames of each shipped video (default all)")
    ap.add_argument("--render-frames", type=int, default=24, help="frames per rendered board")
    ap.add_argument("--keep", type=Path, default=None,
                    help="keep renders, calibrations and tracks in this folder")
    ap.add_argument("--command", default=None,
                    help="the command line before 'track' (default: this Python's "
                         "'-m vision_artic'), to compare another version of the tracker")
    add_write_flag(ap)
    args = ap.parse_args()
    page = Section("detection_recall", args)
    command = (args.command.split() if args.command
               else [sys.executable, "-m", "vision_artic"])
    tmp = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="detection_recall_"))
    tmp.mkdir(parents=True, exist_ok=True)
    try:
        inputs = (real_inputs(tmp) + shipped_inputs(args.frames, tmp)
                  + rendered_inputs(tmp, args.render_frames))
        if args.only:
            keys = args.only.split(",")
            inputs = [i for i in inputs if any(i.name.startswith(k) for k in keys)]
        header = ["input", "frames", "cv", "cv>75", "fast", "f/cv", "f miss", "f recall",
                  "thorough", "t/cv", "t miss", "t recall", "acc: cv | fast | thorough",
                  "track s f/t"]
        rows = []
        for inp in inputs:
            rows.append(evaluate(inp, tmp, command))
            print(f"done {inp.name}", file=sys.stderr, flush=True)
        print(f"OpenCV {cv2.__version__}, load average "
              f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}")
        print(table(rows, header, left=(0, len(header) - 2)))
        print("recall: OpenCV poses (views <= 75 deg) that ours also reports; K*: assumed "
              "calibration (focal = width)")
    finally:
        if args.keep is None:
            shutil.rmtree(tmp, ignore_errors=True)
    page.write()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
