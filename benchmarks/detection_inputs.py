"""The inputs of benchmarks/detection_recall.py: the real images and video of
``tests/data``, the shipped ``videos/<scene>/video.mp4`` with their ground truth, and
sheets of markers rendered with vision_artic.render.sheet (each an :class:`Input`: frames,
calibration, dictionary, marker sizes and what accuracy means for it)."""

from __future__ import annotations

import csv
import glob
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.render.sheet import (
    MarkerSheet,
    layout_sheet,
    render_sheet,
    sheet_from_board,
    sheet_pose,
)

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"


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
RENDER_K = np.array([[RENDER_F, 0, (RENDER_W - 1) / 2], [0, RENDER_F, (RENDER_H - 1) / 2],
                     [0, 0, 1]])


def render_input(tmp: Path, name: str, board: MarkerSheet, dictionary: str, poses: list,
                 blur: list[float] | None = None, seed: int = 0) -> Input:
    """Render ``poses`` (cam_T_board) of ``board`` to a PNG folder with its ground truth."""
    rng = np.random.default_rng(seed)
    folder = tmp / name
    folder.mkdir(parents=True, exist_ok=True)
    calib = write_calib(tmp / "render.yaml", RENDER_K, np.zeros(5), RENDER_W, RENDER_H)
    truth: dict = {}
    sizes: dict[int, float] = {}
    for i, T in enumerate(poses):
        b = 0.0 if blur is None else blur[i]
        img = render_sheet(board, RENDER_K, RENDER_W, RENDER_H, T, rng, lighting=True,
                           blur_px=b, blur_dir=rng.uniform(0, np.pi))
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

    def sweep(board: MarkerSheet, dist: tuple[float, float], tilt: float, seed: int,
              lateral: float = 0.0):
        rng = np.random.default_rng(seed)
        ph = rng.uniform(0, 2 * np.pi, 4)
        return [sheet_pose(board, [lateral * math.sin(2 * np.pi * u + ph[0]),
                                   0.5 * lateral * math.cos(2 * np.pi * u + ph[1]),
                                   dist[0] + (dist[1] - dist[0]) * u],
                           tilt * abs(math.sin(np.pi * u + ph[2])), np.pi * u + ph[3],
                           20 * math.sin(2 * np.pi * u)) for u in t]

    d66 = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_6X6_250)
    grid = sheet_from_board(cv2.aruco.GridBoard((5, 7), 0.04, 0.01, d66), (0.24, 0.34))
    out.append(render_input(tmp, "r_gridboard", grid, "DICT_6X6_250",
                            sweep(grid, (0.45, 0.9), 55, 1, 0.05), seed=1))
    ch = sheet_from_board(cv2.aruco.CharucoBoard((5, 7), 0.04, 0.03, d66), (0.20, 0.28))
    out.append(render_input(tmp, "r_charuco", ch, "DICT_6X6_250",
                            sweep(ch, (0.4, 0.8), 55, 2, 0.05), seed=2))
    side = 0.04
    cells = [(x * side, y * side) for y in range(6) for x in range(6) if (x + y) % 2 == 0]
    chess = layout_sheet("DICT_ARUCO_ORIGINAL", cells, side, list(range(1, 19)))
    out.append(render_input(tmp, "r_chessboard", chess, "DICT_ARUCO_ORIGINAL",
                            sweep(chess, (0.35, 0.8), 55, 3, 0.05), seed=3))
    chess_rep = layout_sheet("DICT_ARUCO_ORIGINAL", cells, side, [1 + k % 6 for k in range(18)])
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
        edge.append(sheet_pose(grid, c, 20 * math.sin(3 * u), 0.5, 5 * k))
    out.append(render_input(tmp, "r_border", grid, "DICT_6X6_250", edge, seed=5))
    # small markers: a 9x5 sheet of 1 cm markers at 0.55-0.75 m (about 12-16 px a side)
    small_pos = [(x * 0.02, y * 0.02) for y in range(5) for x in range(9)]
    for dname in ("DICT_4X4_50", "DICT_APRILTAG_36h11"):
        small = layout_sheet(dname, small_pos, 0.01, list(range(len(small_pos))))
        tag = "4x4" if dname == "DICT_4X4_50" else "36h11"
        dist = (0.55, 0.75) if tag == "4x4" else (0.5, 0.65)
        out.append(render_input(tmp, f"r_small_{tag}", small, dname,
                                sweep(small, dist, 40, 6, 0.05), seed=6))
    blur = list(np.linspace(6, 12, n))
    out.append(render_input(tmp, "r_motion_blur", grid, "DICT_6X6_250",
                            sweep(grid, (0.5, 0.9), 40, 7, 0.05), blur=blur, seed=7))
    return out
