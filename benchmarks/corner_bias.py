"""Corner bias of small markers: detected corners against projected true ones, per
refinement, on every source with a truth, and where the image's own edges lie.

The error of each corner is split into its component along the quad's diagonal (radial,
outwards positive: a scale error, which reads as distance) and the quad's mean shift.

- ``validation``: the independent renderer's videos (``--validation``; truth
  ``NAME.truth.csv`` projected with ``camera.yaml``), every marker within 60 degrees of
  head-on, the first ``--frames`` frames; refinements ``none``, ``edge``, ``edge`` with
  the blur-aware correction (``edge+blur``), ``pattern``, ``auto``;
- ``image``: where the validation images' edges are: a blurred step
  ``a + b F((d - e) / s)`` fitted straight to the pixels within 1.8 px of each true side
  (``d``: a pixel centre's distance from it, outwards), ``e`` averaged over the sides:
  no corner detector involved;
- ``reproduced``: the cupboard's static body marker (id 71, head-on, its sides along
  the pixel rows and columns) drawn at its true corners by the validation renderer's
  recipe (the marker point-sampled on a canvas of twice the resolution, area-averaged,
  blurred 0.8 px, noise 2.5), and the same drawn antialiased (8 times the resolution);
- ``seeded``: :func:`vision_artic.render.conditions.random_conditions` clips before
  encoding (``--seeds``, 10 frames each);
- ``apriltag``: the cupboard's body marker read by AprilTag 3 (``pupil_apriltags``,
  decimate 1, on the undistorted frame, its own pose) beside our default tracker (IPPE,
  the solution nearer the truth), on the video and on the marker re-drawn at its true
  pose (:func:`frontal_tilt.redraw`, point-sampled at 2x and antialiased): the corners'
  radial error and shift, the depth error of the pose, the depth error with the rotation
  held at the truth (what the corners alone give), and the error of the angle from
  head-on;
- ``photos``: the real photos against their reference corners (OpenCV's are integers,
  AprilTag's and Ubiquity's those detectors' own: a reference, not a truth).

    python benchmarks/corner_bias.py [--frames 20] [--seeds 8] [--apriltag-frames 120]
        [--validation DIR]
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
from common import table
from measurements import Section, add_write_flag
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation
from scipy.special import ndtr

import vision_artic.tracking.detect as detect_module
from vision_artic.core.track_config import DetectorConfig
from vision_artic.geometry import marker_corners, transform_points
from vision_artic.io.calibration import read_calibration
from vision_artic.tracking.align import refine_corners_dense
from vision_artic.tracking.detect import detect_markers
from vision_artic.tracking.detector import make_detector
from vision_artic.tracking.edges import refine_corners_edge

MODES = ("none", "edge", "edge+blur", "pattern", "auto")


def _detector(dictionary: str, mode: str, kind: str, cam):
    return make_detector(dictionary, DetectorConfig(refinement=mode.split("+")[0]), kind=kind,
                         intrinsics=cam)


def _detect(img, det, mode: str, hints=None):
    """``detect_markers`` with the blur-aware edge correction switched on for
    ``edge+blur`` (the module's reference is swapped for the call)."""
    if not mode.endswith("+blur"):
        return detect_markers(img, det, hints)
    plain = detect_module.refine_corners_edge
    detect_module.refine_corners_edge = lambda *a, **k: plain(*a, **k, blur_model=True)
    try:
        return detect_markers(img, det, hints)
    finally:
        detect_module.refine_corners_edge = plain


def split_error(found: np.ndarray, truth: np.ndarray) -> tuple[float, np.ndarray]:
    """Mean radial error (px, outwards) and mean shift (2,) of a quad (4, 2) against the
    true one."""
    r = truth - truth.mean(axis=0)
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    e = found - truth
    return float((e * r).sum(axis=1).mean()), e.mean(axis=0)


def read_truth(folder: Path, name: str) -> tuple[dict, float, str]:
    """``{(frame, marker): cam_T_marker}`` of the visible rows, the marker side (m) and
    the dictionary of validation video ``name``."""
    info = json.loads((folder / f"{name}.truth.json").read_text())
    out = {}
    with open(folder / f"{name}.truth.csv") as f:
        for r in csv.DictReader(f):
            if r["visible"] != "1":
                continue
            T = np.eye(4)
            T[:3, :3] = Rotation.from_quat([float(r[k]) for k in ("qx", "qy", "qz", "qw")]
                                           ).as_matrix()
            T[:3, 3] = [float(r[k]) for k in ("tx", "ty", "tz")]
            out[int(r["frame"]), int(r["marker"])] = T
    return out, float(info["marker_size"]), info["dictionary"]


def video_frames(path: Path, n: int):
    """The first ``n`` frames (BGR) of the video at ``path``, fewer if it is shorter."""
    cap = cv2.VideoCapture(str(path))
    for _ in range(n):
        ok, img = cap.read()
        if not ok:
            return
        yield img


def validation_rows(folder: Path, name: str, n_frames: int) -> tuple[list, dict]:
    """Per marker and refinement: mean radial error and shift; and the true quads."""
    truth, side, dictionary = read_truth(folder, name)
    cam = read_calibration(folder / "camera.yaml")
    obj = marker_corners(side)
    dets = {m: _detector(dictionary, m, "video", cam) for m in MODES}
    hints = dict.fromkeys(MODES)
    errs: dict = {}
    quads: dict = {}
    for f, img in enumerate(video_frames(folder / f"{name}.mp4", n_frames)):
        for m in MODES:
            d = _detect(img, dets[m], m, hints[m])
            hints[m] = d.corners if len(d) else None
            for (ff, mid), T in truth.items():
                if ff != f or T[2, 2] > -0.5:  # within 60 degrees of head-on
                    continue
                gt = cam.project_points(transform_points(T, obj))
                quads[f, mid] = gt
                k = np.flatnonzero(d.ids == mid)
                if len(k):
                    errs.setdefault((mid, m), []).append(split_error(d.corners[k[0]], gt))
    rows = []
    for mid in sorted({k[0] for k in errs}):
        row = [f"{name} {mid}"]
        for m in MODES:
            e = errs.get((mid, m), [])
            row.append(f"{np.mean([r for r, _ in e]):+.3f}" if e else "-")
        rows.append(row)
    return rows, quads


def image_edge_offset(gray: np.ndarray, quad: np.ndarray) -> float:
    """Where the image's edges lie against the true quad (4, 2): the mean over its sides
    of ``e`` of a blurred step fitted straight to the pixels near each side (px,
    outwards)."""
    centre = quad.mean(axis=0)
    out = []
    for k in range(4):
        a, b = quad[k], quad[(k + 1) % 4]
        u = (b - a) / np.linalg.norm(b - a)
        n = np.array([u[1], -u[0]])
        if np.dot(n, 0.5 * (a + b) - centre) < 0:
            n = -n
        lo = np.floor(np.minimum(a, b) - 2).astype(int)
        hi = np.ceil(np.maximum(a, b) + 2).astype(int)
        ys, xs = np.mgrid[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1]
        p = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(float)
        t = (p - a) @ u / np.linalg.norm(b - a)
        d = (p - a) @ n
        m = (t > 0.15) & (t < 0.85) & (np.abs(d) < 1.8)
        if m.sum() < 20 or np.any(p[m] < 0) or np.any(p[m, 0] >= gray.shape[1]) \
                or np.any(p[m, 1] >= gray.shape[0]):
            continue
        v = gray[p[m, 1].astype(int), p[m, 0].astype(int)].astype(float)
        dm = d[m]
        sol = least_squares(lambda q, dm=dm, v=v: q[0] + q[1] * ndtr((dm - q[2]) / abs(q[3]))
                            - v, [v.min(), v.max() - v.min(), 0.0, 0.8])
        if sol.x[1] > 60 and abs(sol.x[2]) < 1.0:
            out.append(sol.x[2])
    return float(np.mean(out)) if out else float("nan")


def image_rows(folder: Path, name: str, quads: dict, n_frames: int) -> list:
    per: dict = {}
    for f, img in enumerate(video_frames(folder / f"{name}.mp4", n_frames)):
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        for (ff, mid), q in quads.items():
            if ff == f:
                per.setdefault(mid, []).append(image_edge_offset(gray, q))
    return [[f"{name} {mid}", f"{np.nanmean(v):+.3f}"] for mid, v in sorted(per.items())]


def reproduced_rows(folder: Path) -> list:
    """The cupboard's body marker drawn at its true quad, point-sampled at 2x and
    antialiased, and how the refinements read it."""
    truth, side, dictionary = read_truth(folder, "cupboard")
    cam = read_calibration(folder / "camera.yaml")
    gt = cam.ideal().project_points(transform_points(truth[0, 71], marker_corners(side)))
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    mp = 100
    tex = cv2.copyMakeBorder(cv2.aruco.generateImageMarker(d, 71, 8 * mp, borderBits=1),
                             2 * mp, 2 * mp, 2 * mp, 2 * mp, cv2.BORDER_CONSTANT, value=255)
    lo, hi = 2 * mp - 0.5, 10 * mp - 0.5
    tc = np.float32([[lo, lo], [hi, lo], [hi, hi], [lo, hi]])
    rng = np.random.default_rng(1)
    rows = []
    for label, scale in (("point-sampled at 2x", 2), ("antialiased (8x)", 8)):
        H = cv2.getPerspectiveTransform(tc, (gt * scale + (scale - 1) / 2).astype(np.float32))
        x0, y0 = (int(v) for v in gt.min(axis=0) - 40)
        size = (int(np.ptp(gt[:, 0])) + 80, int(np.ptp(gt[:, 1])) + 80)
        shift = np.array([[1, 0, -x0 * scale], [0, 1, -y0 * scale], [0, 0, 1]], float)
        big = cv2.warpPerspective(tex, shift @ H, (size[0] * scale, size[1] * scale),
                                  flags=cv2.INTER_NEAREST, borderValue=150)
        res = {m: [] for m in ("edge", "edge+blur", "pattern")}
        for _ in range(6):
            img = cv2.resize(big, size, interpolation=cv2.INTER_AREA).astype(np.float32)
            img = cv2.GaussianBlur(img, (0, 0), 0.8) + rng.normal(0, 2.5, img.shape)
            img = np.clip(img, 0, 255).round().astype(np.uint8)
            q = gt - [x0, y0]
            start = q + rng.normal(0, 0.3, q.shape)
            e = refine_corners_edge(img, start[None], 8)
            res["edge"].append(split_error(e[0], q)[0])
            res["edge+blur"].append(split_error(
                refine_corners_edge(img, start[None], 8, blur_model=True)[0], q)[0])
            p = refine_corners_dense(img, e, np.array([71]), dictionary)[0]
            res["pattern"].append(split_error(p[0], q)[0])
        rows.append([label] + [f"{np.mean(v):+.3f}" for v in res.values()])
    return rows


def seeded_rows(seeds: int) -> list:
    from vision_artic.render.conditions import in_view, random_conditions, render_frames

    allr = {m: [] for m in MODES}
    rows = []
    for seed in range(seeds):
        c = random_conditions(seed, n_frames=10)
        cam = c.camera()
        frames = render_frames(c)
        sizes = {m.marker_id: m.side_m for m in c.markers}
        vis: dict = {}
        for i, mid, T in in_view(c):
            vis.setdefault(i, []).append(
                (mid, cam.project(transform_points(T, marker_corners(sizes[mid])))))
        row = [f"seed{seed:02d} (blur {c.blur_px:.2f}, {c.codec} unencoded)"]
        for m in MODES:
            det = _detector("DICT_APRILTAG_36h11", m, "video", cam.intrinsics)
            rs = []
            for i, img in enumerate(frames):
                d = _detect(img, det, m)
                for mid, gt in vis.get(i, []):
                    k = np.flatnonzero(d.ids == mid)
                    if len(k):
                        r = split_error(d.corners[k[0]], gt)[0]
                        if abs(r) < 2:
                            rs.append(r)
            allr[m] += rs
            row.append(f"{np.mean(rs):+.3f}" if rs else "-")
        rows.append(row)
    rows.append(["[all seeded, median]"] + [f"{np.median(allr[m]):+.3f}" for m in MODES])
    return rows


def _apriltag(gray: np.ndarray, det, cam, side: float, mid: int, quad: np.ndarray):
    """AprilTag 3's quad (4, 2) of ``mid`` (in the order of the true ``quad``) and its
    cam_T_marker (4, 4) on the undistorted grey frame; None when not found."""
    from track_accuracy import AT_T_MARKER

    K = cam.camera_matrix
    tags = [t for t in det.detect(gray, estimate_tag_pose=True, tag_size=side,
                                  camera_params=(K[0, 0], K[1, 1], K[0, 2], K[1, 2]))
            if t.tag_id == mid]
    if not tags:
        return None
    c = np.asarray(tags[0].corners, float)
    c = min((np.roll(c[::s], j, axis=0) for j in range(4) for s in (1, -1)),
            key=lambda q: np.abs(q - quad).max())
    T = np.eye(4)
    T[:3, :3] = tags[0].pose_R @ AT_T_MARKER
    T[:3, 3] = tags[0].pose_t.ravel()
    return c, T


def _pose_terms(quad: np.ndarray, gt: np.ndarray, T: np.ndarray, T_true: np.ndarray,
                cam, side: float) -> list[float]:
    """Radial error (px), shift x, y (px), depth error (mm), depth error with the rotation
    held true (mm), error of the angle from head-on (deg) of one reading."""
    obj = marker_corners(side)
    R = T_true[:3, :3]

    def residual(t):
        return (cam.project_points(obj @ R.T + t) - quad).ravel()

    t = least_squares(residual, T_true[:3, 3]).x
    radial, shift = split_error(quad, gt)
    tilt = np.degrees(np.arccos(-T[2, 2]) - np.arccos(-T_true[2, 2]))
    return [radial, *shift, 1000 * (T[2, 3] - T_true[2, 3]), 1000 * (t[2] - T_true[2, 3]),
            tilt]


def apriltag_rows(folder: Path, n_frames: int) -> list:
    """The cupboard's body marker read by AprilTag 3 and by us, on the video and
    re-drawn (means over frames)."""
    from frontal_tilt import redraw
    from pupil_apriltags import Detector

    from vision_artic.tracking.poses import estimate_pose

    mid = 71
    truth, side, dictionary = read_truth(folder, "cupboard")
    cam = read_calibration(folder / "camera.yaml")
    ideal = cam.ideal()
    obj = marker_corners(side)
    mx, my = cv2.initUndistortRectifyMap(cam.camera_matrix, cam.dist_coeffs, None,
                                         cam.camera_matrix, (cam.width, cam.height),
                                         cv2.CV_32FC1)
    at3 = Detector(families="tag36h11", quad_decimate=1)
    ours = _detector(dictionary, "auto", "video", cam)
    rng = np.random.default_rng(2)
    video = list(video_frames(folder / "cupboard.mp4", n_frames))
    rows = []
    for label in ("video", "redrawn 2x", "redrawn 8x antialiased"):
        terms: dict = {"AprilTag 3": [], "ours": []}
        for f in range(len(video)):
            T_true = truth[f, mid]
            if label == "video":
                img = video[f]
            else:
                q = ideal.project_points(transform_points(T_true, obj))
                img = redraw(cam, {mid: q}, dictionary, 2 if label == "redrawn 2x" else 8, rng,
                             antialiased=label != "redrawn 2x")
            gray = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
            gt_seen = cam.project_points(transform_points(T_true, obj))
            gt_ideal = ideal.project_points(transform_points(T_true, obj))
            found = _apriltag(cv2.remap(gray, mx, my, cv2.INTER_LINEAR), at3, cam, side, mid,
                              gt_ideal)
            if found is not None:
                terms["AprilTag 3"].append(_pose_terms(found[0], gt_ideal, found[1], T_true,
                                                       ideal, side))
            d = detect_markers(img, ours)
            k = np.flatnonzero(d.ids == mid)
            if len(k):
                cand = estimate_pose(d.corners[k[0]], side, cam).cam_T_marker
                T = min(cand, key=lambda T: np.abs(T[:3, :3] - T_true[:3, :3]).sum())
                terms["ours"].append(_pose_terms(d.corners[k[0]], gt_seen, T, T_true, cam,
                                                 side))
        for who, v in terms.items():
            m = np.mean(v, axis=0)
            rows.append([f"{label}, {who}", len(v), f"{m[0]:+.3f}", f"{m[1]:+.3f}, {m[2]:+.3f}",
                         f"{m[3]:+.2f}", f"{m[4]:+.2f}", f"{m[5]:+.2f}"])
    return rows


def photo_rows() -> list:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import tracking_regression as tr

    rows = []
    for inp in tr.real_inputs(Path(tempfile.mkdtemp())):
        if inp.kind != "photo":
            continue
        img = cv2.imread(str(next(Path(inp.job["source"]).iterdir())))
        cam = read_calibration(inp.job["calib"])
        row = [inp.name]
        for m in MODES:
            d = _detect(img, _detector(inp.job["dictionary"], m, "images", cam), m)
            rs = []
            for q in inp.corners:
                if len(d) == 0:
                    break
                k = int(np.argmin(np.linalg.norm(d.corners.mean(axis=1) - q.mean(axis=0),
                                                 axis=1)))
                if np.linalg.norm(d.corners[k].mean(axis=0) - q.mean(axis=0)) > 3:
                    continue
                f = min((np.roll(d.corners[k][::s], j, axis=0) for j in range(4)
                         for s in (1, -1)), key=lambda c, q=q: np.abs(c - q).max())
                rs.append(split_error(f, q)[0])
            row.append(f"{np.mean(rs):+.3f}" if rs else "-")
        rows.append(row)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--apriltag-frames", type=int, default=120,
                    help="frames of the AprilTag 3 block (its pose varies from frame to frame)")
    ap.add_argument("--validation", default=None)
    add_write_flag(ap)
    args = ap.parse_args()
    page = Section("corner_bias", args)
    import tracking_regression as tr

    folders = tr.validation_dirs(args.validation)
    head = ["input"] + [f"{m} radial px" for m in MODES]
    if folders:
        folder = folders[0]
        rows, img_rows = [], []
        for name in tr.VALIDATION:
            if (folder / f"{name}.mp4").exists():
                r, quads = validation_rows(folder, name, args.frames)
                rows += r
                img_rows += image_rows(folder, name, quads, args.frames)
        print("Validation renders, corners against the projected truth (radial, outwards +):")
        print(table(rows, head))
        print("\nWhere the validation images' edges are against the truth (a blurred step "
              "fitted to the pixels, px outwards):")
        print(table(img_rows, ["input", "edge offset px"]))
        print("(per side; the same shift of all four sides moves each corner sqrt(2) times "
              "as far along its diagonal, the radial figures above)")
        print("\nThe cupboard's body marker re-drawn at its true corners:")
        print(table(reproduced_rows(folder), ["drawn", "edge", "edge+blur", "pattern"]))
        print("\nThe cupboard's body marker (71), AprilTag 3 (decimate 1, own pose) and us "
              "(default, IPPE): corners against the truth (px), depth error of the pose and "
              "with the rotation held true (mm), error of the angle from head-on (deg):")
        print(table(apriltag_rows(folder, args.apriltag_frames),
                    ["source, reader", "frames", "radial", "shift x, y", "depth",
                     "depth, true rotation", "view angle"]))
    print("\nSeeded renders (before encoding):")
    print(table(seeded_rows(args.seeds), head))
    print("\nReal photos against their reference corners:")
    print(table(photo_rows(), head))
    page.write()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
