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
import glob
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from measurements import Section, add_write_flag
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
PROFILES = ("fast", "thorough")
MAX_VIEW_DEG = 75.0


@dataclass
class Input:
    """One row of the table: frames, camera, markers and what accuracy means for it."""

    name: str
    source: str  # video file, folder or glob, as given to `track`
    calib: str
    dictionary: str
    sizes: dict[int, float] | float  # metres, per id or one for all
    assumed_k: bool = False
    truth: dict | None = None  # (frame, id) -> list of cam_T_marker (4, 4)
    accuracy: str = "none"  # "truth", "sheet", "apriltag", "duckietown", "none"
    note: str = ""
    extra: dict = field(default_factory=dict)

    def size_of(self, marker_id: int) -> float | None:
        if isinstance(self.sizes, dict):
            return self.sizes.get(int(marker_id))
        return float(self.sizes)


# ---------------------------------------------------------------------------- frames, camera

def frame_files(source: str) -> list[str] | None:
    """The image files of a folder or glob in the tracker's (name) order; None for a video."""
    p = Path(source)
    if p.is_dir():
        return sorted(str(q) for q in p.iterdir() if q.suffix.lower() in (".png", ".jpg"))
    if glob.has_magic(source):
        return sorted(glob.glob(source))
    if p.suffix.lower() in (".png", ".jpg", ".jpeg"):
        return [source]
    return None


def read_frames(source: str):
    """Yield the BGR frames of a video, folder or glob (the tracker's order)."""
    files = frame_files(source)
    if files is not None:
        for f in files:
            yield cv2.imread(f, cv2.IMREAD_COLOR)
        return
    cap = cv2.VideoCapture(source)
    try:
        while True:
            ok, img = cap.read()
            if not ok:
                return
            yield img
    finally:
        cap.release()


def write_calib(path: Path, K: np.ndarray, D: np.ndarray, width: int, height: int) -> str:
    """An OpenCV YAML calibration file (pixels)."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", int(width))
    fs.write("image_height", int(height))
    fs.write("camera_matrix", np.asarray(K, np.float64))
    fs.write("distortion_coefficients", np.asarray(D, np.float64).reshape(1, -1))
    fs.release()
    return str(path)


def read_calib(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Camera matrix and distortion of an OpenCV YAML file."""
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_READ)
    K = fs.getNode("camera_matrix").mat()
    D = fs.getNode("distortion_coefficients").mat()
    fs.release()
    return K, (np.zeros(5) if D is None else D.reshape(-1))


def assumed_calib(tmp: Path, name: str, image: np.ndarray) -> str:
    """A plausible calibration for an image without one: focal = width, centred, no
    distortion."""
    h, w = image.shape[:2]
    K = np.array([[w, 0, (w - 1) / 2], [0, w, (h - 1) / 2], [0, 0, 1.0]])
    return write_calib(tmp / f"{name}_assumed.yaml", K, np.zeros(5), w, h)


def marker_object(side: float) -> np.ndarray:
    """Corners (4, 3) of a marker in its frame, OpenCV's order, metres."""
    h = side / 2
    return np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], np.float64)


def view_angle_deg(T: np.ndarray) -> float:
    """Angle between a marker's normal and its line of sight, degrees."""
    to_cam = -T[:3, 3] / max(np.linalg.norm(T[:3, 3]), 1e-12)
    return float(np.degrees(np.arccos(np.clip(T[:3, 2] @ to_cam, -1.0, 1.0))))


# ----------------------------------------------------------------------- the two trackers

@dataclass
class Pose:
    frame: int
    marker: int
    centre: np.ndarray  # (2,) pixels
    side_px: float
    T: np.ndarray  # cam_T_marker (4, 4), metres
    corners: np.ndarray  # (4, 2) pixels


def plain_opencv(inp: Input) -> list[Pose]:
    """Poses of the default ArucoDetector + IPPE_SQUARE that are finite and in front."""
    K, D = read_calib(inp.calib)
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, inp.dictionary))
    det = cv2.aruco.ArucoDetector(d, cv2.aruco.DetectorParameters())
    out = []
    for i, img in enumerate(read_frames(inp.source)):
        corners, ids, _ = det.detectMarkers(img)
        if ids is None:
            continue
        for c, m in zip(corners, np.asarray(ids).reshape(-1), strict=True):
            size = inp.size_of(int(m))
            if size is None:
                continue
            c = np.asarray(c, np.float64).reshape(4, 2)
            ok, rvecs, tvecs, _ = cv2.solvePnPGeneric(
                marker_object(size), c.reshape(4, 1, 2), K, D, flags=cv2.SOLVEPNP_IPPE_SQUARE)
            if not ok or len(rvecs) == 0:
                continue
            T = np.eye(4)
            T[:3, :3] = cv2.Rodrigues(np.asarray(rvecs[0], np.float64))[0]
            T[:3, 3] = np.asarray(tvecs[0], np.float64).reshape(3)
            if np.all(np.isfinite(T)) and T[2, 3] > 0:
                out.append(Pose(i, int(m), c.mean(0), _side(c), T, c))
    return out


def _side(c: np.ndarray) -> float:
    return float(np.mean(np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1)))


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
            poses.append(Pose(int(r["frame"]), marker, c.mean(0), _side(c), T, c))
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


# -------------------------------------------------------------------------- real inputs

def test_info(path: Path, block: str) -> dict:
    """``K``, ``tag_size``, ``width`` and ``height`` of one block of duckietown's
    test_info.yaml (its flat ``key: value`` lines; no YAML library needed)."""
    out: dict = {}
    inside = False
    for line in path.read_text().splitlines():
        if line and not line[0].isspace():
            inside = line.strip() == f"{block}:"
            continue
        key, _, value = line.strip().partition(":")
        if inside and key in ("K", "tag_size", "width", "height"):
            value = value.strip()
            out[key] = ([float(v) for v in value.strip("[]").split(",")]
                        if value.startswith("[") else float(value))
    out["width"], out["height"] = int(out["width"]), int(out["height"])
    return out


def real_inputs(tmp: Path) -> list[Input]:
    """The real images and video of tests/data."""
    out = []
    sheet = DATA / "aruco_video"
    out.append(Input("aruco_video", str(sheet / "sheet.avi"), str(sheet / "intrinsics.yml"),
                     "DICT_ARUCO_ORIGINAL", 0.05, accuracy="sheet"))
    oa = DATA / "opencv_aruco"
    img = cv2.imread(str(oa / "singlemarkersoriginal.jpg"))
    out.append(Input("singlemarkers", str(oa / "singlemarkersoriginal.jpg"),
                     assumed_calib(tmp, "singlemarkers", img), "DICT_6X6_250", 0.05,
                     assumed_k=True))
    out.append(Input("charuco_img0x", str(oa / "img_0*.jpg"),
                     str(oa / "tutorial_camera_charuco.yml"), "DICT_6X6_250", 0.02))
    at = DATA / "apriltag"
    files = sorted(glob.glob(str(at / "*.jpg")))
    calib = assumed_calib(tmp, "apriltag", cv2.imread(files[0]))
    for k, f in enumerate(files):
        # AprilTag's pixel convention puts pixel (0, 0)'s centre at (0.5, 0.5)
        ref = np.array([[float(v) for v in line.replace("(", "").replace(")", "").replace(
            ",", " ").split()[1:9]] for line in open(f[:-3] + "txt") if line.strip()])
        out.append(Input(f"apriltag_{k}", f, calib, "DICT_APRILTAG_36h11", 0.1,
                         assumed_k=True, accuracy="apriltag",
                         extra={"reference": {0: ref.reshape(-1, 4, 2) - 0.5}}))
    dt = DATA / "duckietown"
    info = test_info(dt / "test_info.yaml", "rotation_test")
    K = np.asarray(info["K"], np.float64).reshape(3, 3)
    dcal = write_calib(tmp / "duckietown.yaml", K, np.zeros(5), info["width"], info["height"])
    names = frame_files(str(dt / "test_image_rotation_*.png"))
    angles = {i: float(Path(n).stem.rsplit("_", 1)[1]) for i, n in enumerate(names)}
    out.append(Input("duckietown_rot", str(dt / "test_image_rotation_*.png"), dcal,
                     "DICT_APRILTAG_36h11", float(info["tag_size"]), accuracy="duckietown",
                     extra={"angles": angles}))
    for name in ("choriginal.jpg", "chocclusion_original.jpg"):
        out.append(Input(Path(name).stem, str(oa / name), str(oa / "tutorial_camera_charuco.yml"),
                         "DICT_6X6_250", 0.02))
    Ku = np.array([[1006.126, 0, 655.864], [0, 1004.015, 490.614], [0, 0, 1]])
    Du = np.array([0.13497, -0.23359, 6.697e-4, 4.8467e-3, 0])
    out.append(Input("ubiquity", str(DATA / "ubiquity" / "*.png"),
                     write_calib(tmp / "ubiquity.yaml", Ku, Du, 1280, 960), "DICT_5X5_1000",
                     0.145))
    info0 = test_info(dt / "test_info.yaml", "sample_test")
    K0 = np.asarray(info0["K"], np.float64).reshape(3, 3)
    out.append(Input("duckietown_test", str(dt / "test_image.png"), write_calib(
        tmp / "duckie0.yaml", K0, np.zeros(5), info0["width"], info0["height"]),
        "DICT_APRILTAG_36h11", float(info0["tag_size"])))
    return out


def shipped_inputs(frames: int | None, tmp: Path) -> list[Input]:
    """The five shipped videos with their ground truth (the first ``frames`` frames)."""
    out = []
    for scene in ("cabinet", "garage_door", "microwave", "table_on_floor", "yard_stick"):
        d = ROOT / "videos" / scene
        if not (d / "video.mp4").exists():
            continue
        gt = json.loads((d / "ground_truth.json").read_text())
        truth: dict = {}
        with open(d / "tracks_gt.csv", newline="") as f:
            for r in csv.DictReader(f):
                T = np.eye(4)
                T[:3, :3] = Rotation.from_quat([float(r[k]) for k in ("qx", "qy", "qz", "qw")]
                                               ).as_matrix()
                T[:3, 3] = [float(r[k]) for k in ("tx", "ty", "tz")]
                truth.setdefault((int(r["frame"]), int(r["marker"])), []).append(T)
        src = str(d / "video.mp4")
        if frames is not None:
            src = str(_first_frames(src, frames, tmp / f"{scene}_frames"))
        out.append(Input(scene, src, str(d / "calib.yaml"), gt["dictionary"],
                         {int(k): float(v) for k, v in gt["marker_sizes"].items()},
                         truth=truth, accuracy="truth"))
    return out


def _first_frames(video: str, n: int, folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for i, img in enumerate(read_frames(video)):
        if i >= n:
            break
        cv2.imwrite(str(folder / f"{i:05d}.png"), img)
    return folder


# ------------------------------------------------------------------------ rendered boards

RENDER_W, RENDER_H, RENDER_F = 1280, 720, 900.0
SS = 3  # supersampling per axis


@dataclass
class Board:
    """A printed sheet: its texture, the pixels-per-metre and margin of the texture, and
    each marker's pose on the sheet (board frame: x right, y down, z into the sheet)."""

    texture: np.ndarray
    ppm: float
    margin_px: int
    size_m: tuple[float, float]
    markers: list[tuple[int, float, np.ndarray]]  # (printed id, side m, board_T_marker)


def make_board(board: cv2.aruco.Board, size_m: tuple[float, float], ppm: float = 6000.0,
               margin_m: float = 0.02) -> Board:
    """Texture of a cv2.aruco board (its object points' bounding box starting at 0, 0)."""
    m = int(round(margin_m * ppm))
    w, h = int(round(size_m[0] * ppm)), int(round(size_m[1] * ppm))
    tex = board.generateImage((w + 2 * m, h + 2 * m), marginSize=m, borderBits=1)
    markers = []
    for c, mid in zip(board.getObjPoints(), np.asarray(board.getIds()).reshape(-1),
                      strict=True):
        c = np.asarray(c, np.float64).reshape(4, 3)
        T = np.eye(4)
        T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # marker y up and z out of the sheet
        T[:3, 3] = c.mean(axis=0)
        markers.append((int(mid), float(np.linalg.norm(c[1] - c[0])), T))
    return Board(tex, ppm, m, size_m, markers)


def layout_board(dictionary: str, positions: list[tuple[float, float]], side: float,
                 ids: list[int]) -> Board:
    """A sheet of square markers of side ``side`` with top-left corners at ``positions``."""
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    obj = [np.array([[x, y, 0], [x + side, y, 0], [x + side, y + side, 0], [x, y + side, 0]],
                    np.float32) for x, y in positions]
    xs = [x for x, _ in positions]
    ys = [y for _, y in positions]
    board = cv2.aruco.Board(obj, d, np.asarray(ids, np.int32))
    return make_board(board, (max(xs) + side - min(xs), max(ys) + side - min(ys)))


def render_view(board: Board, cam_T_board: np.ndarray, rng: np.random.Generator,
                blur_px: float = 0.0, blur_dir: float = 0.0) -> np.ndarray:
    """The sheet seen by the pinhole camera (f 900 px, 1280x720), supersampled, with a
    textured background, a lighting gradient, 0.5 px defocus, optional linear motion
    blur and noise (std 2 gray levels)."""
    K = np.array([[RENDER_F, 0, (RENDER_W - 1) / 2], [0, RENDER_F, (RENDER_H - 1) / 2],
                  [0, 0, 1]])
    s, m = board.ppm, board.margin_px
    A = np.array([[1 / s, 0, (0.5 - m) / s], [0, 1 / s, (0.5 - m) / s], [0, 0, 1]])
    P = K @ np.c_[cam_T_board[:3, :2], cam_T_board[:3, 3]]
    S = np.array([[SS, 0, (SS - 1) / 2], [0, SS, (SS - 1) / 2], [0, 0, 1]])
    H = S @ P @ A
    bg = rng.uniform(40, 200, (RENDER_H // 40 + 2, RENDER_W // 40 + 2)).astype(np.float32)
    bg = cv2.resize(bg, (RENDER_W * SS, RENDER_H * SS), interpolation=cv2.INTER_CUBIC)
    tex = board.texture.astype(np.float32) * (200.0 / 255.0) + 30.0  # paper and ink
    ss = cv2.warpPerspective(tex, H, (RENDER_W * SS, RENDER_H * SS), dst=bg,
                             flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_TRANSPARENT)
    img = cv2.resize(ss, (RENDER_W, RENDER_H), interpolation=cv2.INTER_AREA)
    gx = np.linspace(0.75, 1.05, RENDER_W, dtype=np.float32)[None, :]
    img = img * (gx + np.linspace(0, 0.1, RENDER_H, dtype=np.float32)[:, None])
    img = cv2.GaussianBlur(img, (0, 0), 0.5)
    if blur_px > 0:
        n = int(math.ceil(blur_px)) | 1
        k = np.zeros((n, n), np.float32)
        c = n // 2
        for t in np.linspace(-blur_px / 2, blur_px / 2, 4 * n):
            x, y = c + t * math.cos(blur_dir), c + t * math.sin(blur_dir)
            k[int(round(y)), int(round(x))] += 1
        img = cv2.filter2D(img, -1, k / k.sum())
    img = img + rng.normal(0, 2.0, img.shape).astype(np.float32)
    img = np.clip(img, 0, 255).astype(np.uint8)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def board_pose(board: Board, centre_cam: np.ndarray, tilt_deg: float, tilt_axis: float,
               roll_deg: float, centre_board: np.ndarray | None = None) -> np.ndarray:
    """cam_T_board placing the sheet's centre (or ``centre_board``) at ``centre_cam``,
    turned by ``roll_deg`` in its plane and tilted by ``tilt_deg`` about an axis in the
    image plane at angle ``tilt_axis`` (rad)."""
    axis = np.array([math.cos(tilt_axis), math.sin(tilt_axis), 0.0])
    R = (Rotation.from_rotvec(np.radians(tilt_deg) * axis)
         * Rotation.from_euler("z", roll_deg, degrees=True)).as_matrix()
    cb = (np.array([board.size_m[0] / 2, board.size_m[1] / 2, 0.0]) if centre_board is None
          else centre_board)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(centre_cam, np.float64) - R @ cb
    return T


def render_input(tmp: Path, name: str, board: Board, dictionary: str, poses: list,
                 blur: list[float] | None = None, seed: int = 0) -> Input:
    """Render ``poses`` (cam_T_board) of ``board`` to a PNG folder with its ground truth."""
    rng = np.random.default_rng(seed)
    folder = tmp / name
    folder.mkdir(parents=True, exist_ok=True)
    K = np.array([[RENDER_F, 0, (RENDER_W - 1) / 2], [0, RENDER_F, (RENDER_H - 1) / 2],
                  [0, 0, 1]])
    calib = write_calib(tmp / "render.yaml", K, np.zeros(5), RENDER_W, RENDER_H)
    truth: dict = {}
    sizes: dict[int, float] = {}
    for i, T in enumerate(poses):
        b = 0.0 if blur is None else blur[i]
        img = render_view(board, T, rng, blur_px=b, blur_dir=rng.uniform(0, np.pi))
        cv2.imwrite(str(folder / f"{i:04d}.png"), img)
        for mid, side, bTm in board.markers:
            truth.setdefault((i, mid), []).append(T @ bTm)
            sizes[mid] = side
    return Input(name, str(folder), calib, dictionary, sizes, truth=truth, accuracy="truth",
                 note="rendered")


def rendered_inputs(tmp: Path, n: int) -> list[Input]:
    """The rendered boards, ``n`` frames each of a smooth hand-held-like motion."""
    out = []
    t = np.linspace(0, 1, n)

    def sweep(board: Board, dist: tuple[float, float], tilt: float, seed: int,
              lateral: float = 0.0):
        rng = np.random.default_rng(seed)
        ph = rng.uniform(0, 2 * np.pi, 4)
        return [board_pose(board, [lateral * math.sin(2 * np.pi * u + ph[0]),
                                   0.5 * lateral * math.cos(2 * np.pi * u + ph[1]),
                                   dist[0] + (dist[1] - dist[0]) * u],
                           tilt * abs(math.sin(np.pi * u + ph[2])), np.pi * u + ph[3],
                           20 * math.sin(2 * np.pi * u)) for u in t]

    d66 = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_6X6_250)
    grid = make_board(cv2.aruco.GridBoard((5, 7), 0.04, 0.01, d66), (0.24, 0.34))
    out.append(render_input(tmp, "r_gridboard", grid, "DICT_6X6_250",
                            sweep(grid, (0.45, 0.9), 55, 1, 0.05), seed=1))
    ch = make_board(cv2.aruco.CharucoBoard((5, 7), 0.04, 0.03, d66), (0.20, 0.28))
    out.append(render_input(tmp, "r_charuco", ch, "DICT_6X6_250",
                            sweep(ch, (0.4, 0.8), 55, 2, 0.05), seed=2))
    side = 0.04
    cells = [(x * side, y * side) for y in range(6) for x in range(6) if (x + y) % 2 == 0]
    chess = layout_board("DICT_ARUCO_ORIGINAL", cells, side, list(range(1, 19)))
    out.append(render_input(tmp, "r_chessboard", chess, "DICT_ARUCO_ORIGINAL",
                            sweep(chess, (0.35, 0.8), 55, 3, 0.05), seed=3))
    chess_rep = layout_board("DICT_ARUCO_ORIGINAL", cells, side, [1 + k % 6 for k in range(18)])
    out.append(render_input(tmp, "r_chess_repeated", chess_rep, "DICT_ARUCO_ORIGINAL",
                            sweep(chess_rep, (0.35, 0.8), 55, 4, 0.05), seed=4))
    # the sheet slides across each image border: markers from cut to a few pixels inside
    edge = []
    for k, u in enumerate(t):
        corner = k % 4
        sx, sy = (1 if corner in (0, 3) else -1), (1 if corner < 2 else -1)
        z = 0.5
        half_w, half_h = RENDER_W / 2 / RENDER_F * z, RENDER_H / 2 / RENDER_F * z
        c = [sx * (half_w - 0.02 + 0.06 * u), sy * (half_h - 0.04 + 0.05 * u), z]
        edge.append(board_pose(grid, c, 20 * math.sin(3 * u), 0.5, 5 * k))
    out.append(render_input(tmp, "r_border", grid, "DICT_6X6_250", edge, seed=5))
    # small markers: a 9x5 sheet of 1 cm markers at 0.55-0.75 m (about 12-16 px a side)
    small_pos = [(x * 0.02, y * 0.02) for y in range(5) for x in range(9)]
    for dname in ("DICT_4X4_50", "DICT_APRILTAG_36h11"):
        small = layout_board(dname, small_pos, 0.01, list(range(len(small_pos))))
        tag = "4x4" if dname == "DICT_4X4_50" else "36h11"
        dist = (0.55, 0.75) if tag == "4x4" else (0.5, 0.65)
        out.append(render_input(tmp, f"r_small_{tag}", small, dname,
                                sweep(small, dist, 40, 6, 0.05), seed=6))
    blur = list(np.linspace(6, 12, n))
    out.append(render_input(tmp, "r_motion_blur", grid, "DICT_6X6_250",
                            sweep(grid, (0.5, 0.9), 40, 7, 0.05), blur=blur, seed=7))
    return out


# ------------------------------------------------------------------------------- the table

def evaluate(inp: Input, tmp: Path, command: list[str]) -> list:
    cv_poses = plain_opencv(inp)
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


def table(rows: list[list], header: list[str]) -> str:
    cells = [[str(h) for h in header]] + [[str(c) for c in r] for r in rows]
    w = [max(len(r[i]) for r in cells) for i in range(len(header))]
    lines = []
    for k, r in enumerate(cells):
        lines.append("  ".join(c.ljust(w[i]) if i in (0, len(header) - 2) else c.rjust(w[i])
                               for i, c in enumerate(r)))
        if k == 0:
            lines.append("  ".join("-" * x for x in w))
    return "\n".join(lines)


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
        print(table(rows, header))
        print("recall: OpenCV poses (views <= 75 deg) that ours also reports; K*: assumed "
              "calibration (focal = width)")
    finally:
        if args.keep is None:
            shutil.rmtree(tmp, ignore_errors=True)
    page.write()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
