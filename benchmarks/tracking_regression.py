"""The tracker's regression gate: every input with a truth, today's tree beside a baseline.

Tracks, with ``track_video``'s defaults, the working tree and ``BASELINE`` (a commit,
exported with ``git archive`` into the temporary directory and run in its own process,
as ``shipped_accuracy.py`` does) on:

- ``shipped``: the six shipped videos (``videos/``; truth ``tracks_gt.csv``);
- ``validation``: the independent renderer's four videos (``--validation``, by default
  ``../shared/data/validation_renders``, else those of ``tests/data/validation_renders``;
  skipped when absent), truth ``NAME.truth.csv`` (its visible rows);
- ``seeded``: ``--seeds`` clips of :mod:`vision_artic.render.conditions` (distance,
  view angle, marker side, lens distortion, defocus and motion blur, noise, x264 at
  crf 18-33 or ``mp4v``, motion; 30 frames at 960x540), and the garage-like clips
  (:func:`~vision_artic.render.conditions.garage_like`, three noise seeds), rendered once
  into ``--workdir`` and reused;
- ``real``: the real hand-held sheet video (six markers on one sheet: the spread of
  each pair's relative pose about its median, and relative orientations more than
  10 degrees off on the mirrored branch as flips), the Duckietown turntable (15 photos
  taken as a sequence, yaw of each relative to the 0-degree one against its angle), the
  real photos with reference corners (OpenCV's singlemarkers, AprilTag's three,
  Ubiquity's two: tags found, median corner error).

Per input: detection (of the markers in view: whole in the image and within 74 degrees of
the line of sight), median and p90 position (mm) and orientation (deg) error, flips
(orientation off by more than 10 degrees), speed (frames per second of the whole
``track_video`` call, one process on a shared machine: a rough figure). AprilTag 3
(``pupil_apriltags`` on the undistorted frames, quad_decimate 1 and 2,
``track_accuracy.run_apriltag``) is scored beside on the inputs with pose truth
(``--no-apriltag`` to skip). A second table, part poses: on the inputs with several
markers, every marker at the pose its part's fused pose implies (``process``'s video
grouping and ``fuse_part_poses`` on the working tree's tracks; raw, smoothed, and where
``process``'s joint-constrained refinement placed the parts). The
aggregate: observations pooled for detection and flips,
and the geometric mean over the inputs of each one's median position and orientation
error relative to the baseline's, with a 90% bootstrap interval over the inputs (the
noise of that figure: which inputs happen to be in the set).

The gate (exit code 1 when it fails): no input has more flips than with the baseline,
and the aggregate is not worse: the bootstrap interval of neither ratio lies wholly
above 1.

    python benchmarks/tracking_regression.py BASELINE [--quick] [--seeds 30]
        [--workdir DIR] [--validation DIR] [--no-apriltag]

``--quick``: two shipped videos, the cupboard and slider validation videos (the slider
ships in tests/data), 8 seeds, one garage-like clip, no AprilTag 3: about a minute.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from common import IMPORT_FROM_ARGV1, REPO, TRACK_ANY_LAYOUT, export_tree, table
from measurements import Section, add_write_flag
from scipy.spatial.transform import Rotation

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.geometry import pose_errors
from vision_artic.io.calibration import read_calibration, write_calibration
from vision_artic.io.tracks import read_tracks
from vision_artic.tracking.poses import estimate_pose

FLIP_DEG = 10.0
SHIPPED = ("cabinet", "garage_door", "microwave", "table_on_floor", "yard_stick", "four_bar")
VALIDATION = ("cupboard", "lid", "drawers", "slider")
DATA = REPO / "tests" / "data"

#: ``python -c RUNNER CODE JOBS``: for each job of the JSON file JOBS, one JSON line with
#: the tracks ``track_video`` of the package at CODE finds and the seconds it took.
RUNNER = IMPORT_FROM_ARGV1 + TRACK_ANY_LAYOUT + r"""
import json, logging, time
logging.disable(logging.WARNING)
from vision_artic.io.calibration import read_calibration

for job in json.loads(open(sys.argv[2]).read()):
    sizes = {int(k): float(v) for k, v in job.get("sizes", {}).items()}
    extra = dict(json.loads(sys.argv[3]) if len(sys.argv) > 3 else {})
    if "refinement" in extra:
        extra["detector"] = DetectorConfig(refinement=extra.pop("refinement"))
    config = TrackConfig(dictionary=job["dictionary"], marker_sizes=sizes,
                         marker_size_m=job.get("size"), **extra)
    t0 = time.perf_counter()
    tracks = track_file(job["source"], read_calibration(job["calib"]), config)
    seconds = time.perf_counter() - t0
    corners = [[float(tracks.extra[f"c{k}{a}"][i]) for k in range(4) for a in "xy"]
               for i in range(len(tracks))]
    print(json.dumps({"name": job["name"], "frame": tracks.frame.tolist(),
                      "time": tracks.time.tolist(),
                      "marker": tracks.marker.tolist(), "T": tracks.matrices().tolist(),
                      "corners": corners, "seconds": seconds,
                      "reproj_err": tracks.extra["reproj_err"].tolist()}), flush=True)
"""


@dataclass
class Input:
    """One input: how to track it (``job``) and its truth.

    ``kind``: "poses" (``truth``: (frame, marker) -> cam_T_marker (4, 4), metres, of the
    markers in view), "sheet", "yaw" (``angles``: frame -> degrees) or "photo"
    (``corners``: reference quads (k, 4, 2), pixels, OpenCV's pixel centres)."""

    name: str
    group: str
    kind: str
    job: dict
    truth: dict = field(default_factory=dict)
    angles: dict = field(default_factory=dict)
    corners: np.ndarray | None = None
    sizes: dict = field(default_factory=dict)
    calib: CameraIntrinsics | None = None
    n_frames: int = 0


def _poses_from_tracks(tracks, visible: np.ndarray | None = None) -> dict:
    T = tracks.matrices()
    keep = np.ones(len(tracks), bool) if visible is None else visible
    return {(int(f), int(m)): T[k] for k, (f, m) in enumerate(zip(tracks.frame, tracks.marker,
                                                                  strict=True)) if keep[k]}


def shipped_inputs(names) -> list[Input]:
    out = []
    for name in names:
        folder = REPO / "videos" / name
        gt = json.loads((folder / "ground_truth.json").read_text())
        truth = read_tracks(folder / "tracks_gt.csv")
        vis = np.asarray(truth.extra.get("visible", np.ones(len(truth))), float) > 0
        sizes = {int(k): float(v) for k, v in gt["marker_sizes"].items()}
        out.append(Input(name, "shipped", "poses",
                         {"name": name, "source": str(folder / "video.mp4"),
                          "calib": str(folder / "calib.yaml"), "dictionary": gt["dictionary"],
                          "sizes": sizes}, _poses_from_tracks(truth, vis), sizes=sizes,
                         calib=read_calibration(folder / "calib.yaml"),
                         n_frames=int(gt["n_frames"])))
    return out


def validation_dirs(given: str | None) -> list[Path]:
    """Folders that may hold validation renders, in the order they are looked in."""
    if given:
        return [Path(given)]
    shared = [REPO.parent / "shared" / "data" / "validation_renders",
              REPO.parents[1] / "shared" / "data" / "validation_renders"]
    return [d for d in shared + [DATA / "validation_renders"] if (d / "camera.yaml").exists()]


def validation_inputs(folders: list[Path], names) -> list[Input]:
    """Each of ``names`` from the first of ``folders`` that holds it."""
    out = []
    for name in names:
        folder = next((d for d in folders if (d / f"{name}.mp4").exists()), None)
        if folder is None:
            continue
        info = json.loads((folder / f"{name}.truth.json").read_text())
        truth = read_tracks(folder / f"{name}.truth.csv")
        vis = np.asarray(truth.extra["visible"], float) > 0
        ids = sorted(set(truth.marker.tolist()))
        sizes = {m: float(info["marker_size"]) for m in ids}
        out.append(Input(name, "validation", "poses",
                         {"name": name, "source": str(folder / f"{name}.mp4"),
                          "calib": str(folder / "camera.yaml"),
                          "dictionary": info["dictionary"], "sizes": sizes},
                         _poses_from_tracks(truth, vis), sizes=sizes,
                         calib=read_calibration(folder / "camera.yaml"),
                         n_frames=int(truth.frame.max()) + 1))
    return out


def seeded_inputs(seeds: int, garage_seeds: int, workdir: Path) -> list[Input]:
    """The seeded clips (rendered into ``workdir`` unless there already)."""
    from vision_artic.io.mp4 import write_video
    from vision_artic.render.conditions import (
        DICTIONARY,
        garage_like,
        in_view,
        random_conditions,
        render_frames,
    )

    workdir.mkdir(parents=True, exist_ok=True)
    conds = [random_conditions(s) for s in range(seeds)]
    conds += [garage_like(s) for s in range(garage_seeds)]
    out = []
    for c in conds:
        video = workdir / f"{c.name}.mp4"
        spec = workdir / f"{c.name}.json"
        if not (video.exists() and spec.exists() and spec.read_text() == c.to_json()):
            print(f"rendering {c.name} ({c.codec})", file=sys.stderr, flush=True)
            codec, crf = c.encoding()
            write_video(video, render_frames(c), c.fps, codec=codec, crf=crf)
            spec.write_text(c.to_json())
        calib = workdir / f"{c.name}.calib.yaml"
        intr = c.camera().intrinsics
        write_calibration(calib, intr)
        sizes = {m.marker_id: m.side_m for m in c.markers}
        out.append(Input(c.name, "seeded", "poses",
                         {"name": c.name, "source": str(video), "calib": str(calib),
                          "dictionary": DICTIONARY, "sizes": sizes},
                         {(i, m): T for i, m, T in in_view(c)}, sizes=sizes, calib=intr,
                         n_frames=c.n_frames))
    return out


def _fake_calib(path: Path, width: int, height: int, K=None, D=None) -> Path:
    K = np.array([[width, 0, width / 2 - 0.5], [0, width, height / 2 - 0.5], [0, 0, 1.0]]) \
        if K is None else np.asarray(K, float).reshape(3, 3)
    write_calibration(path, CameraIntrinsics(K, np.zeros(5) if D is None else np.asarray(D),
                                             width, height))
    return path


def _single_image_folder(image: Path, tmp: Path, name: str) -> str:
    d = tmp / name
    d.mkdir(parents=True, exist_ok=True)
    link = d / image.name
    if not link.exists():
        link.symlink_to(image.resolve())
    return str(d)


def real_inputs(tmp: Path) -> list[Input]:
    import cv2

    out = []
    sheet = DATA / "aruco_video"
    if (sheet / "sheet.avi").exists():
        out.append(Input("sheet_video", "real", "sheet",
                         {"name": "sheet_video", "source": str(sheet / "sheet.avi"),
                          "calib": str(sheet / "intrinsics.yml"),
                          "dictionary": "DICT_ARUCO_ORIGINAL", "size": 0.05},
                         calib=read_calibration(sheet / "intrinsics.yml"), n_frames=145))
    duck = DATA / "duckietown"
    if duck.is_dir():
        seq = tmp / "duckietown"
        seq.mkdir(parents=True, exist_ok=True)
        angles = {}
        files = sorted(duck.glob("test_image_rotation_*.png"),
                       key=lambda f: int(re.findall(r"rotation_(-?\d+)", f.name)[0]))
        for i, f in enumerate(files):
            link = seq / f"{i:03d}.png"
            if not link.exists():
                link.symlink_to(f.resolve())
            angles[i] = float(re.findall(r"rotation_(-?\d+)", f.name)[0])
        K = [329.8729619143081, 0.0, 528.0, 0.0, 332.94611303946357, 396.0, 0, 0, 1]
        out.append(Input("duckietown", "real", "yaw",
                         {"name": "duckietown", "source": str(seq),
                          "calib": str(_fake_calib(tmp / "duck.yaml", 1056, 792, K)),
                          "dictionary": "DICT_APRILTAG_36h11", "size": 0.065},
                         angles=angles, n_frames=len(files)))
    photos = []
    single = DATA / "opencv_aruco" / "singlemarkersoriginal.jpg"
    if single.exists():
        ref = np.array([[(359, 310), (404, 310), (410, 350), (362, 350)],
                        [(427, 255), (469, 256), (477, 289), (434, 288)],
                        [(233, 273), (190, 273), (196, 241), (237, 241)],
                        [(298, 185), (334, 186), (335, 212), (297, 211)],
                        [(425, 163), (430, 186), (394, 186), (390, 162)],
                        [(195, 155), (230, 155), (227, 178), (190, 178)]], float)
        photos.append(("opencv_single", single, "DICT_6X6_250", ref, None, None))
    for img in sorted((DATA / "apriltag").glob("*.jpg")):
        quads = []
        for line in img.with_suffix(".txt").read_text().splitlines():
            nums = [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?", line)]
            if len(nums) == 9:
                quads.append(np.array(nums[1:]).reshape(4, 2))
        # AprilTag puts pixel (0, 0)'s centre at (0.5, 0.5), OpenCV at (0, 0)
        photos.append((f"apriltag_{img.stem[:8]}", img, "DICT_APRILTAG_36h11",
                       np.array(quads) - 0.5, None, None))
    ubi = DATA / "ubiquity"
    K = [1006.126, 0, 655.864, 0, 1004.015, 490.614, 0, 0, 1]
    D = [0.13497, -0.23359, 6.697e-4, 4.8467e-3, 0]
    if (ubi / "tag_01_d7_14cm.png").exists():
        photos.append(("ubiquity_1", ubi / "tag_01_d7_14cm.png", "DICT_5X5_1000", np.array(
            [[(569.90, 201.56), (777.43, 206.85), (767.96, 415.38), (565.75, 409.24)]]), K, D))
        photos.append(("ubiquity_2", ubi / "tag_245-246_d7_14cm.png", "DICT_5X5_1000",
                       np.array([[(307.68, 157.38), (545.10, 167.04), (540.12, 403.28),
                                  (305.65, 395.01)],
                                 [(671.52, 173.46), (900.30, 178.45), (895.07, 407.40),
                                  (666.40, 403.13)]]), K, D))
    for name, img, dictionary, ref, K, D in photos:
        h, w = cv2.imread(str(img)).shape[:2]
        out.append(Input(name, "real", "photo",
                         {"name": name, "source": _single_image_folder(img, tmp, name),
                          "calib": str(_fake_calib(tmp / f"{name}.yaml", w, h, K, D)),
                          "dictionary": dictionary, "size": 0.1},
                         corners=ref, n_frames=1))
    return out


def run_tree(code: Path, inputs: list[Input], tmp: Path, settings: dict | None = None
             ) -> dict[str, dict]:
    """Track every input with the package at ``code`` (``settings``: ``TrackConfig``
    fields other than its defaults, ``refinement`` for the detector's):
    ``{name: runner's record}``."""
    jobs = tmp / f"jobs_{abs(hash(str(code)))}.json"
    jobs.write_text(json.dumps([i.job for i in inputs]))
    done = subprocess.run([sys.executable, "-c", RUNNER, str(code), str(jobs),
                           json.dumps(settings or {})], capture_output=True, text=True)
    out = {}
    for line in done.stdout.splitlines():
        if line.startswith("{"):
            r = json.loads(line)
            out[r["name"]] = r
    if done.returncode:
        print(f"the runner for {code} failed after {len(out)} inputs:\n"
              f"{done.stderr[-1500:]}", file=sys.stderr)
    return out


def _errors(est: dict, truth: dict) -> tuple[np.ndarray, np.ndarray, int]:
    """Position (mm) and orientation (deg) errors of the estimates with a truth, and how
    many of the truth's keys were found."""
    keys = [k for k in est if k in truth]
    if not keys:
        return np.zeros(0), np.zeros(0), 0
    dp, dr = pose_errors(np.array([est[k] for k in keys]), np.array([truth[k] for k in keys]))
    return 1e3 * dp, np.degrees(dr), len(keys)


def _record_poses(r: dict) -> dict:
    T = np.asarray(r["T"]).reshape(-1, 4, 4)
    return {(int(f), int(m)): T[k] for k, (f, m) in enumerate(zip(r["frame"], r["marker"],
                                                                  strict=True))}


@dataclass
class Score:
    """One input's figures for one method (NaN / -1 where they do not apply)."""

    det: float = np.nan
    pos: float = np.nan
    pos90: float = np.nan
    rot: float = np.nan
    rot90: float = np.nan
    flips: int = 0
    fps: float = np.nan
    n_truth: int = 0
    n_found: int = 0
    note: str = ""


def score_poses(inp: Input, est: dict, seconds: float | None) -> Score:
    dp, dr, n = _errors(est, inp.truth)
    s = Score(det=100.0 * n / max(len(inp.truth), 1), n_truth=len(inp.truth), n_found=n,
              flips=int(np.sum(dr > FLIP_DEG)),
              fps=inp.n_frames / seconds if seconds else np.nan)
    if n:
        s.pos, s.pos90 = float(np.median(dp)), float(np.percentile(dp, 90))
        s.rot, s.rot90 = float(np.median(dr)), float(np.percentile(dr, 90))
    return s


def _mirrored(T: np.ndarray, corners: np.ndarray, size: float,
              cam: CameraIntrinsics) -> np.ndarray:
    """The other IPPE solution of each chosen ``cam_T_marker`` (n, 4, 4), from its image
    corners (n, 8) pixels: the candidate farther in rotation from the chosen one."""
    out = np.empty_like(T)
    for k in range(len(T)):
        cand = estimate_pose(corners[k].reshape(4, 2), size, cam).cam_T_marker
        d = [Rotation.from_matrix(c[:3, :3] @ T[k, :3, :3].T).magnitude() for c in cand]
        out[k] = cand[int(np.argmax(d))]
    return out


def score_sheet(inp: Input, r: dict) -> Score:
    """Spread of each marker pair's relative pose about its median (mm, deg).

    A flip is a pair's relative orientation more than :data:`FLIP_DEG` off that is on the
    mirrored branch: the other IPPE solution of one of its two markers (from the record's
    corners) brings it closer to the median. The sheet is held in the hand and bends, and
    a blurred frame's pose can be that far off on the right branch: those excursions are
    counted in the note, not as flips. Without corners in the record, every excursion
    counts."""
    poses = _record_poses(r)
    corners = np.asarray(r.get("corners", []), float).reshape(-1, 8)
    alt = {}
    if len(corners) == len(poses) and inp.calib is not None:
        keys = list(poses)
        mirrored = _mirrored(np.array([poses[k] for k in keys]), corners,
                             inp.job["size"], inp.calib)
        alt = dict(zip(keys, mirrored, strict=True))
    by: dict[int, dict[int, np.ndarray]] = {}
    for (f, m), T in poses.items():
        by.setdefault(f, {})[m] = T
    markers = sorted({m for d in by.values() for m in d})
    dp, dr, flips, off = [], [], 0, 0
    for i, a in enumerate(markers):
        for b in markers[i + 1:]:
            frames = [f for f, d in by.items() if a in d and b in d]
            rel = np.array([np.linalg.inv(by[f][a]) @ by[f][b] for f in frames])
            if len(rel) < 5:
                continue
            p, R = rel[:, :3, 3], Rotation.from_matrix(rel[:, :3, :3])
            med = Rotation.from_matrix(R.mean().as_matrix())
            ang = np.degrees((R * med.inv()).magnitude())
            dp.append(np.linalg.norm(p - np.median(p, axis=0), axis=1))
            dr.append(ang)
            for f, g in zip(frames, ang, strict=True):
                if g <= FLIP_DEG:
                    continue
                off += 1
                if not alt:
                    flips += 1
                    continue
                swaps = (np.linalg.inv(alt[(f, a)]) @ by[f][b],
                         np.linalg.inv(by[f][a]) @ alt[(f, b)])
                closer = [np.degrees((Rotation.from_matrix(s[:3, :3]) * med.inv()).magnitude())
                          < g for s in swaps]
                flips += int(any(closer))
    dp, dr = 1e3 * np.concatenate(dp), np.concatenate(dr)
    return Score(det=float(len(r["frame"])), pos=float(np.median(dp)),
                 pos90=float(np.percentile(dp, 90)), rot=float(np.median(dr)),
                 rot90=float(np.percentile(dr, 90)), flips=flips,
                 fps=inp.n_frames / r["seconds"],
                 note=f"poses; relative spread; {off} pairs > {FLIP_DEG:g} deg")


def score_yaw(inp: Input, r: dict) -> Score:
    """|yaw to the 0-degree image - the angle difference| (deg)."""
    poses = {f: T for (f, _), T in _record_poses(r).items()}
    zero = [f for f, a in inp.angles.items() if a == 0]
    if not zero or zero[0] not in poses:
        return Score(det=100.0 * len(poses) / len(inp.angles), note="0-degree image missed")
    R0 = poses[zero[0]][:3, :3]
    errs = np.array([abs(np.degrees(Rotation.from_matrix(T[:3, :3] @ R0.T).magnitude())
                         - abs(inp.angles[f])) for f, T in poses.items() if f != zero[0]])
    return Score(det=100.0 * len(poses) / len(inp.angles), rot=float(np.median(errs)),
                 rot90=float(np.percentile(errs, 90)), flips=int(np.sum(errs > FLIP_DEG)),
                 fps=inp.n_frames / r["seconds"], note="yaw error")


def score_photo(inp: Input, r: dict) -> Score:
    """Reference tags found (centre within 3 px) and their corner error (px, the best
    cyclic match of either winding)."""
    found = np.asarray(r["corners"], float).reshape(-1, 4, 2)
    errs = []
    for q in inp.corners:
        if len(found) == 0:
            break
        k = int(np.argmin(np.linalg.norm(found.mean(axis=1) - q.mean(axis=0), axis=1)))
        if np.linalg.norm(found[k].mean(axis=0) - q.mean(axis=0)) > 3:
            continue
        errs.append(min(np.abs(np.roll(found[k][::s], j, axis=0) - q).max()
                        for j in range(4) for s in (1, -1)))
    s = Score(det=100.0 * len(errs) / len(inp.corners), note="corner px")
    if errs:
        s.pos, s.pos90 = float(np.median(errs)), float(np.percentile(errs, 90))
    return s


def score(inp: Input, r: dict | None) -> Score:
    if r is None:
        return Score(note="failed")
    if inp.kind == "poses":
        return score_poses(inp, _record_poses(r), r["seconds"])
    return {"sheet": score_sheet, "yaw": score_yaw, "photo": score_photo}[inp.kind](inp, r)


def apriltag_scores(inp: Input, decimate: float) -> Score:
    """AprilTag 3 on the input's frames (``track_accuracy.run_apriltag``); positions
    scaled from one tag size to each marker's."""
    from track_accuracy import run_apriltag

    from vision_artic.render.camera import Camera

    cam = Camera(inp.calib, 30.0)
    size = 1.0
    t0 = time.perf_counter()
    est, _ = run_apriltag(inp.job["source"], cam, decimate, size)
    seconds = time.perf_counter() - t0
    for (_, m), T in est.items():
        T[:3, 3] *= inp.sizes.get(m, np.nan)
    est = {k: T for k, T in est.items() if np.isfinite(T[:3, 3]).all()}
    return score_poses(inp, est, seconds)


def _record_tracks(r: dict):
    """The working tree's tracks of a run record, with their corners."""
    from vision_artic.core.tracks import CORNER_COLUMNS, Tracks

    T = np.asarray(r["T"]).reshape(-1, 4, 4)
    corners = np.asarray(r["corners"], float).reshape(-1, 8)
    extra = {c: corners[:, j] for j, c in enumerate(CORNER_COLUMNS)}
    extra["reproj_err"] = np.asarray(r["reproj_err"], float)
    tracks = Tracks(frame=np.asarray(r["frame"], np.int64), time=np.asarray(r["time"]),
                    marker=np.asarray(r["marker"], np.int64), position=T[:, :3, 3],
                    quat_xyzw=Rotation.from_matrix(T[:, :3, :3]).as_quat(), extra=extra)
    return tracks


def part_scores(inp: Input, r: dict, smooth: bool) -> Score:
    """Every marker at the pose its part's fused pose implies (``process``'s video
    grouping and fusion on the working tree's tracks, ``track_accuracy.run_parts``)."""
    from track_accuracy import run_parts

    from vision_artic.render.camera import Camera

    est = run_parts(_record_tracks(r), Camera(inp.calib, 30.0), inp.sizes, smooth=smooth)
    return score_poses(inp, est, None)


def refined_part_scores(inp: Input, r: dict) -> Score:
    """Every marker at the pose its part's refined pose implies: ``process``'s parts
    (smoothed), its model and its joint-constrained refinement; a part keeps its fused
    pose in the frames no kept link refined (and everywhere when nothing can be learned)."""
    from vision_artic.core.grouping_config import video_grouping_config
    from vision_artic.core.learn_config import LearnConfig
    from vision_artic.errors import VisionArticError
    from vision_artic.learning.learn import learn
    from vision_artic.parts import build_parts
    from vision_artic.refine import refine_model

    tracks = _record_tracks(r)
    sizes = inp.sizes if isinstance(inp.sizes, dict) else {m: inp.sizes for m in tracks.markers}
    grouping, parts = build_parts(tracks, inp.calib, sizes, video_grouping_config(),
                                  smooth=True)
    poses = {pid: dict(zip(parts.frames[pid].tolist(), parts.poses[pid], strict=True))
             for pid in parts.ids}
    try:
        parts.check_learnable()
        model = learn(parts, LearnConfig(progress=False))
        refined = refine_model(model, tracks, parts, grouping.part_T_marker_, sizes,
                               inp.calib)
    except VisionArticError:
        refined = None
    if refined is not None:  # what was kept, for the reader of the run's log
        print(inp.name, [(lk.name, lk.type) for lk in model.links], "refined kept:",
              refined.accepted, file=sys.stderr)
    placed: set[str] = set()
    for name in refined.accepted if refined else []:
        res, (parent, child) = refined.links[name], name.split("-")
        for pid, T in ((child, res.cam_T_child), (parent, res.cam_T_parent)):
            if pid in poses and pid not in placed:
                poses[pid].update(zip(res.frames.tolist(), T, strict=True))
                placed.add(pid)
    seen = set(_poses_from_tracks(tracks))
    est = {(f, m): T @ grouping.part_T_marker_[m]
           for pid, group in zip(parts.ids, grouping.groups_, strict=True)
           for f, T in poses[pid].items() for m in group if (f, m) in seen}
    return score_poses(inp, est, None)


def _fmt(v: float, digits: int) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def row(name: str, method: str, s: Score) -> list[str]:
    return [name, method, _fmt(s.det, 1), _fmt(s.pos, 2), _fmt(s.pos90, 2), _fmt(s.rot, 3),
            _fmt(s.rot90, 2), str(s.flips), _fmt(s.fps, 0)]


def aggregate(rows: list[tuple[Input, Score]]) -> Score:
    """Pooled detection and flips, median of the inputs' medians, summed speed."""
    pose = [(i, s) for i, s in rows if i.kind == "poses"]
    found = sum(s.n_found for _, s in pose)
    total = sum(s.n_truth for _, s in pose)
    med = lambda xs: float(np.nanmedian(xs)) if len(xs) else np.nan  # noqa: E731
    frames = sum(i.n_frames for i, s in pose if np.isfinite(s.fps))
    secs = sum(i.n_frames / s.fps for i, s in pose if np.isfinite(s.fps))
    return Score(det=100.0 * found / max(total, 1), pos=med([s.pos for _, s in pose]),
                 pos90=med([s.pos90 for _, s in pose]), rot=med([s.rot for _, s in pose]),
                 rot90=med([s.rot90 for _, s in pose]),
                 flips=sum(s.flips for _, s in rows),
                 fps=frames / secs if secs else np.nan)


def ratio_interval(base: list[float], new: list[float], seed: int = 0
                   ) -> tuple[float, float, float]:
    """Geometric mean of new/base over the inputs and its 90% bootstrap interval."""
    b, n = np.asarray(base, float), np.asarray(new, float)
    ok = np.isfinite(b) & np.isfinite(n) & (b > 0) & (n > 0)
    lr = np.log(n[ok] / b[ok])
    if len(lr) == 0:
        return np.nan, np.nan, np.nan
    rng = np.random.default_rng(seed)
    boot = rng.choice(lr, (2000, len(lr))).mean(axis=1)
    return (float(np.exp(lr.mean())), float(np.exp(np.percentile(boot, 5))),
            float(np.exp(np.percentile(boot, 95))))


def parse_settings(text: str) -> dict:
    """``"a=1,b=cv"`` -> ``{"a": 1, "b": "cv"}`` (numbers as numbers)."""
    out: dict = {}
    for item in filter(None, (t.strip() for t in text.split(","))):
        k, v = item.split("=")
        try:
            out[k] = int(v) if v.lstrip("-").isdigit() else float(v)
        except ValueError:
            out[k] = v
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("baseline", help="the commit to compare with (e.g. 0874a99, main)")
    ap.add_argument("--quick", action="store_true",
                    help="two shipped and two validation videos, 8 seeds, no AprilTag 3")
    ap.add_argument("--seeds", type=int, default=None, help="seeded clips (default 30)")
    ap.add_argument("--workdir", default=str(Path(tempfile.gettempdir())
                                             / "vision_artic_regression_clips"),
                    help="where the seeded clips are rendered once and kept")
    ap.add_argument("--validation", default=None, help="the validation renders' folder")
    ap.add_argument("--no-apriltag", action="store_true", help="skip AprilTag 3")
    ap.add_argument("--only", default=None,
                    help="only the inputs whose name matches this regular expression")
    ap.add_argument("--ours", default="",
                    help="the working tree with other settings than its defaults, e.g. "
                         "'smoothing=cv' or 'refinement=pattern,sigma_px=0.2' (TrackConfig "
                         "fields; refinement: the detector's)")
    add_write_flag(ap)
    args = ap.parse_args()
    page = Section("tracking_regression", args)
    quick = args.quick
    seeds = args.seeds if args.seeds is not None else (8 if quick else 30)
    use_at3 = not (args.no_apriltag or quick)
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        inputs = (shipped_inputs(SHIPPED[:2] if quick else SHIPPED)
                  + validation_inputs(validation_dirs(args.validation),
                                      ("cupboard", "slider") if quick else VALIDATION)
                  + seeded_inputs(seeds, 1 if quick else 3, Path(args.workdir))
                  + real_inputs(tmp))
        if args.only:
            inputs = [i for i in inputs if re.search(args.only, i.name)]
        try:
            base_code = export_tree(args.baseline)
        except subprocess.CalledProcessError:
            print(f"tracking_regression: {args.baseline!r} is not a commit of {REPO}",
                  file=sys.stderr)
            return 2
        print(f"tracking {len(inputs)} inputs with the baseline", file=sys.stderr, flush=True)
        base = run_tree(base_code, inputs, tmp)
        print("tracking with the working tree", file=sys.stderr, flush=True)
        new = run_tree(REPO, inputs, tmp, parse_settings(args.ours))
        at3: dict[tuple[str, int], Score] = {}
        if use_at3:
            print("AprilTag 3", file=sys.stderr, flush=True)
            for inp in inputs:
                if inp.kind == "poses":
                    for d in (1, 2):
                        at3[(inp.name, d)] = apriltag_scores(inp, d)
    rows, scored = [], {"base": [], "ours": []}
    groups = dict.fromkeys(i.group for i in inputs)
    for group in groups:
        for inp in [i for i in inputs if i.group == group]:
            sb, sn = score(inp, base.get(inp.name)), score(inp, new.get(inp.name))
            scored["base"].append((inp, sb))
            scored["ours"].append((inp, sn))
            rows.append(row(inp.name, "base", sb))
            rows.append(row(inp.name + ("" if not sn.note else f" ({sn.note})"), "ours", sn))
            for d in (1, 2):
                if (inp.name, d) in at3:
                    rows.append(row(inp.name, f"at3-d{d}", at3[(inp.name, d)]))
        for key in ("base", "ours"):
            grp = [(i, s) for i, s in scored[key] if i.group == group and i.kind == "poses"]
            if grp:
                rows.append(row(f"[{group}]", key, aggregate(grp)))
    for key in ("base", "ours"):
        rows.append(row("[all with pose truth]", key, aggregate(
            [(i, s) for i, s in scored[key] if i.kind == "poses"])))
    header = ["input", "method", "det%", "pos med", "p90", "rot med", "p90", "flips", "fps"]
    print(table(rows, header))
    print(f"(baseline {args.baseline}; ours: the working tree"
          + (f" with {args.ours}" if args.ours else "")
          + f"; position mm, orientation deg, flips > {FLIP_DEG:g} deg; "
          "det%: of the markers in view; sheet_video: det = poses, pos/rot = spread of the "
          "pairs' relative poses; duckietown: rot = yaw error; photos: pos = corner error "
          "px; group rows: detection and flips pooled, medians of the inputs' medians)")
    # part poses: the working tree's tracks fused per part, as process hands the learner
    part_rows, part_scored = [], {"marker": [], "parts": [], "parts smooth": [],
                                  "parts refined": []}
    for inp in inputs:
        r = new.get(inp.name)
        if inp.kind != "poses" or r is None or len({m for _, m in inp.truth}) < 2:
            continue
        per = {"marker": score(inp, r), "parts": part_scores(inp, r, False),
               "parts smooth": part_scores(inp, r, True),
               "parts refined": refined_part_scores(inp, r)}
        for method, sc in per.items():
            part_rows.append(row(inp.name, method, sc))
            part_scored[method].append((inp, sc))
    for method, sc in part_scored.items():
        if sc:
            part_rows.append(row("[all with several markers]", method, aggregate(sc)))
    if part_rows:
        print()
        print(table(part_rows, header))
        print("(part poses of the working tree: marker = the tracks; parts = every marker at "
              "the pose its part's fused pose implies, with process's video grouping; "
              "parts smooth = the part poses smoothed, fuse_part_poses(smooth=True); parts "
              "refined = the smoothed part poses where process's joint-constrained "
              "refinement placed them, in the frames it used)")
    # the gate
    new_flips = [(i.name, sb.flips, sn.flips) for (i, sb), (_, sn)
                 in zip(scored["base"], scored["ours"], strict=True) if sn.flips > sb.flips]
    ok = not new_flips
    lines = []
    for what in ("pos", "rot"):
        vals = [(getattr(sb, what), getattr(sn, what)) for (i, sb), (_, sn)
                in zip(scored["base"], scored["ours"], strict=True)
                if i.kind in ("poses", "sheet", "yaw")]
        g, lo, hi = ratio_interval([b for b, _ in vals], [n for _, n in vals])
        lines.append(f"median {what} error ours/base: geometric mean {g:.3f} "
                     f"(90% bootstrap over the inputs {lo:.3f}-{hi:.3f})")
        ok &= not (lo > 1.0)
    print()
    print("\n".join(lines))
    for name, b, n in new_flips:
        print(f"new flips: {name}: {b} -> {n}")
    print(f"gate: {'pass' if ok else 'FAIL'}")
    page.write()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
