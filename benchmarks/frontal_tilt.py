"""Orientation of far, near-frontal markers: how much of the error is in the image and
how much is the estimator's, per marker and per frame, on the validation ``slider``
(8 cm markers at 2.5 m, 6.7 degrees from head-on: id 79 on the still frame, 80 on the
sliding panel).

Each row is a way of getting a marker's four corners in every frame, turned into a pose
by IPPE (the solution closer to the truth, so that the branch choice is not counted),
against the truth (``slider.truth.csv``); the tracker's own output (its branch choice,
raw and smoothed) closes the table:

- ``our corners``: :func:`detect_markers` with the default refinement on the video;
- ``image edges``: no detector: a blurred step ``a + b F((d - e0 - e1 t) / s)`` fitted
  straight to the pixels near each true side (``d`` a pixel centre's distance from the
  side, outwards; ``t`` along it, -0.5..0.5: the side's offset and its turn), the
  corners where the fitted sides meet;
- ``redrawn 2x``: each marker drawn at its true pose as the validation renderer draws
  (point-sampled on a canvas of twice the resolution of the ideal pinhole image; then
  the lens distortion, area-averaged, blurred 0.8 px, noise 2.5), read by our detector;
  the same frames through OpenCV's ``mp4v`` writer (``, mp4v``); and drawn antialiased
  (interpolated on a canvas of 8 times the resolution: an edge falls anywhere between
  samples).

The tilt columns are the rotation error's components about the marker's own x and y
axes (degrees, mean over frames); ``r`` is the correlation over frames of a row's tilt
errors with our corners' on the video. The axis block splits the prismatic axis that the
learner would fit (the mean child path in the parent marker's frame) into the part from
the still parent's orientation and the part from the child's path.

    python benchmarks/frontal_tilt.py [--frames 240] [--validation DIR]
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
from common import table
from corner_bias import read_truth, video_frames
from measurements import Section, add_write_flag
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation
from scipy.special import ndtr

from vision_artic.core.track_config import DetectorConfig, TrackConfig
from vision_artic.geometry import marker_corners, transform_points
from vision_artic.io.calibration import read_calibration
from vision_artic.io.video import open_frames
from vision_artic.tracking.detect import detect_markers
from vision_artic.tracking.detector import make_detector
from vision_artic.tracking.poses import estimate_pose
from vision_artic.tracking.track import track_video

NAME, PARENT, CHILD = "slider", 79, 80


def side_lines(gray: np.ndarray, quad: np.ndarray) -> np.ndarray | None:
    """The image's own corners (4, 2) near the true quad ``quad`` (4, 2): each side a
    blurred step with an offset and a turn fitted to the pixels within 1.8 px of the true
    side, the corners where neighbouring fitted sides meet; None off the image."""
    centre = quad.mean(axis=0)
    lines = []
    for k in range(4):
        a, b = quad[k], quad[(k + 1) % 4]
        length = np.linalg.norm(b - a)
        u = (b - a) / length
        n = np.array([u[1], -u[0]])
        if np.dot(n, 0.5 * (a + b) - centre) < 0:
            n = -n
        lo = np.floor(np.minimum(a, b) - 2).astype(int)
        hi = np.ceil(np.maximum(a, b) + 2).astype(int)
        if lo.min() < 0 or hi[0] >= gray.shape[1] or hi[1] >= gray.shape[0]:
            return None
        ys, xs = np.mgrid[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1]
        p = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(float)
        t = (p - a) @ u / length - 0.5
        d = (p - a) @ n
        m = (np.abs(t) < 0.35) & (np.abs(d) < 1.8)
        v = gray[p[m, 1].astype(int), p[m, 0].astype(int)].astype(float)
        dm, tm = d[m], t[m]
        sol = least_squares(
            lambda q, dm=dm, tm=tm, v=v: q[0] + q[1] * ndtr((dm - q[2] - q[4] * tm) / q[3]) - v,
            [v.min(), np.ptp(v), 0.0, 0.8, 0.0],
            bounds=([-50, 20, -1.2, 0.2, -1.0], [300, 300, 1.2, 3.0, 1.0]))
        e0, e1 = sol.x[2], sol.x[4]
        if not sol.success or abs(e0) > 1.0 or abs(e1) > 0.9:
            return None
        pa, pb = a + n * (e0 - e1 / 2), b + n * (e0 + e1 / 2)
        lines.append(np.cross(np.r_[pa, 1.0], np.r_[pb, 1.0]))
    out = []
    for k in range(4):
        x = np.cross(lines[k - 1], lines[k])
        out.append(x[:2] / x[2])
    return np.array(out)


def _texture(dictionary: str, mid: int, mp: int) -> tuple[np.ndarray, np.ndarray]:
    """Marker ``mid`` with a two-cell white quiet zone at ``mp`` px a cell, and the
    texture coordinates of its black square's corners (4, 2)."""
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    tex = cv2.copyMakeBorder(cv2.aruco.generateImageMarker(d, mid, 8 * mp, borderBits=1),
                             2 * mp, 2 * mp, 2 * mp, 2 * mp, cv2.BORDER_CONSTANT, value=255)
    lo, hi = 2 * mp - 0.5, 10 * mp - 0.5
    return tex, np.float32([[lo, lo], [hi, lo], [hi, hi], [lo, hi]])


def redraw(cam, quads_ideal: dict, dictionary: str, scale: int,
           rng: np.random.Generator, antialiased: bool = False) -> np.ndarray:
    """A grey frame (h, w) uint8 with each marker drawn at its ideal quad
    (``{id: (4, 2)}``, ideal pinhole pixels): point-sampled on a canvas ``scale`` times
    the resolution (``antialiased``: interpolated from a texture of about that
    resolution instead, so that an edge falls between samples), distorted there by the
    camera's lens, area-averaged, blurred 0.8 px, noise 2.5 grey levels (each marker in
    a crop of its own)."""
    img = np.full((cam.height, cam.width), 150.0, np.float32)
    s = scale
    for mid, q in quads_ideal.items():
        cell = np.linalg.norm(q - np.roll(q, 1, axis=0), axis=1).mean() / 8 * scale
        tex, tc = _texture(dictionary, mid, max(2, round(cell)) if antialiased else 100)
        seen_q = cam.distort_points(q)
        x0, y0 = (int(v) for v in np.floor(seen_q.min(axis=0)) - 30)
        w, h = (int(v) for v in np.ceil(np.ptp(seen_q, axis=0)) + 60)
        ix0, iy0 = (int(v) for v in np.floor(q.min(axis=0)) - 45)
        iw, ih = (int(v) for v in np.ceil(np.ptp(q, axis=0)) + 90)
        Hm = cv2.getPerspectiveTransform(
            tc, ((q - [ix0, iy0]) * s + (s - 1) / 2).astype(np.float32))
        canvas = cv2.warpPerspective(tex, Hm, (iw * s, ih * s), borderValue=150,
                                     flags=cv2.INTER_LINEAR if antialiased else cv2.INTER_NEAREST)
        js, iis = np.meshgrid(np.arange(w * s), np.arange(h * s))
        seen = np.stack([x0 + (js - (s - 1) / 2) / s, y0 + (iis - (s - 1) / 2) / s], axis=-1)
        u = (cam.undistort_points(seen.reshape(-1, 2)).reshape(seen.shape) - [ix0, iy0]) * s \
            + (s - 1) / 2
        big = cv2.remap(canvas, u[..., 0].astype(np.float32), u[..., 1].astype(np.float32),
                        cv2.INTER_LINEAR, borderValue=150)
        img[y0:y0 + h, x0:x0 + w] = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA)
    img = cv2.GaussianBlur(img, (0, 0), 0.8) + rng.normal(0, 2.5, img.shape)
    return np.clip(img, 0, 255).round().astype(np.uint8)


def snapped_quad(quad: np.ndarray) -> np.ndarray:
    """A quad (4, 2) whose sides run along the pixel rows and columns (top, right,
    bottom, left from corner 0), ideal pixels, as point-sampling on a canvas of twice
    the resolution draws it when no side crosses a sample: each side at the nearest
    boundary between samples (the half-pixel grid)."""
    top, bottom = (np.round(2 * quad[[0, 1], 1].mean()) / 2,
                   np.round(2 * quad[[2, 3], 1].mean()) / 2)
    left, right = (np.round(2 * quad[[0, 3], 0].mean()) / 2,
                   np.round(2 * quad[[1, 2], 0].mean()) / 2)
    return np.array([[left, top], [right, top], [right, bottom], [left, bottom]])


def _tilt(T_true: np.ndarray, R_est: np.ndarray) -> np.ndarray:
    """Rotation error (3,) in the marker's own frame, degrees."""
    return np.degrees(Rotation.from_matrix(T_true[:3, :3].T @ R_est).as_rotvec())


def _best(quad: np.ndarray, side: float, cam, T_true: np.ndarray) -> np.ndarray:
    """The IPPE solution (4, 4) of ``quad`` closer to the truth."""
    c = estimate_pose(quad, side, cam)
    return min(c.cam_T_marker, key=lambda T: np.linalg.norm(_tilt(T_true, T[:3, :3])))


def corner_sources(folder: Path, n_frames: int) -> tuple[dict, dict, float]:
    """``{source: {(frame, marker): cam_T_marker}}`` for the corner sources of the
    module docstring, the truth, and the marker side (m)."""
    truth, side, dictionary = read_truth(folder, NAME)
    cam = read_calibration(folder / "camera.yaml")
    obj = marker_corners(side)
    det = make_detector(dictionary, DetectorConfig(), kind="video", intrinsics=cam)
    rng = np.random.default_rng(3)
    out: dict = {k: {} for k in ("our corners", "image edges", "redrawn 2x",
                                 "redrawn 2x, mp4v", "redrawn 8x antialiased")}
    out["quads"] = {}
    hints = None
    tmp = Path(tempfile.mkdtemp()) / "redrawn.mp4"
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), 30,
                             (cam.width, cam.height))
    seen: dict = {}
    for f, img in enumerate(video_frames(folder / f"{NAME}.mp4", n_frames)):
        here = {m: T for (ff, m), T in truth.items() if ff == f}
        d = detect_markers(img, det, hints)
        hints = d.corners if len(d) else None
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        ideal = {m: cam.ideal().project_points(transform_points(T, obj)) for m, T in here.items()}
        two = redraw(cam, ideal, dictionary, 2, rng)
        writer.write(cv2.cvtColor(two, cv2.COLOR_GRAY2BGR))
        seen[f] = here
        found = {"our corners": d, "redrawn 2x": detect_markers(two, det),
                 "redrawn 8x antialiased": detect_markers(
                     redraw(cam, ideal, dictionary, 8, rng, antialiased=True), det)}
        for m, T in here.items():
            gt = cam.project_points(transform_points(T, obj))
            for src, dd in found.items():
                k = np.flatnonzero(dd.ids == m)
                if len(k):
                    out[src][f, m] = _best(dd.corners[k[0]], side, cam, T)
                    if src == "our corners":
                        out["quads"][f, m] = dd.corners[k[0]]
            q = side_lines(gray, gt)
            if q is not None:
                out["image edges"][f, m] = _best(q, side, cam, T)
    writer.release()
    for f, img in enumerate(video_frames(tmp, len(seen))):
        dd = detect_markers(img, det)
        for m, T in seen[f].items():
            k = np.flatnonzero(dd.ids == m)
            if len(k):
                out["redrawn 2x, mp4v"][f, m] = _best(dd.corners[k[0]], side, cam, T)
    return out, truth, side


def height_rows(quads: dict, truth: dict, cam, side: float) -> list:
    """Per marker and band of distance from the principal point (px): the error of our
    quads' height (the mean of the left and right sides, px) against the projected truth,
    what moving the top and bottom sides to the doubled canvas's rows predicts, and the
    rest; and the width's error."""
    obj = marker_corners(side)
    rows = []
    bands = ((0, 60), (60, 150), (150, 200), (200, 250), (250, 400))
    for m in (PARENT, CHILD):
        per: dict = {}
        for (f, mm), q in quads.items():
            if mm != m:
                continue
            P = transform_points(truth[f, m], obj)
            seen, ideal = cam.project_points(P), cam.ideal().project_points(P)
            top, bottom = ideal[[0, 1], 1].mean(), ideal[[2, 3], 1].mean()
            snap = (np.round(2 * bottom) - np.round(2 * top)) / 2 - (bottom - top)

            def height(c):
                return c[[2, 3], 1].mean() - c[[0, 1], 1].mean()

            def width(c):
                return c[[1, 2], 0].mean() - c[[0, 3], 0].mean()

            r = np.linalg.norm(seen.mean(axis=0) - [cam.cx, cam.cy])
            band = next(b for b in bands if b[0] <= r < b[1])
            per.setdefault(band, []).append([height(q) - height(seen), snap,
                                             width(q) - width(seen)])
        for band, v in sorted(per.items()):
            v = np.array(v)
            rows.append([m, f"{band[0]}-{band[1]}", len(v), f"{v[:, 0].mean():+.3f}",
                         f"{v[:, 1].mean():+.3f}", f"{(v[:, 0] - v[:, 1]).mean():+.3f}",
                         f"{v[:, 2].mean():+.3f}"])
    return rows


def tracker_sources(folder: Path, n_frames: int) -> dict:
    """The tracker's own poses (its branch choice), raw and with the default smoothing."""
    _, side, dictionary = read_truth(folder, NAME)
    cam = read_calibration(folder / "camera.yaml")
    out = {}
    for label, smoothing in (("tracker, raw", "none"), ("tracker, smoothed", "auto")):
        config = TrackConfig(dictionary=dictionary, marker_size_m=side, smoothing=smoothing)
        tracks = track_video(open_frames(folder / f"{NAME}.mp4"), cam, config, progress=False)
        T = tracks.matrices()
        out[label] = {(int(f), int(m)): T[i] for i, (f, m) in
                      enumerate(zip(tracks.frame, tracks.marker, strict=True)) if f < n_frames}
    return out


def orientation_rows(sources: dict, truth: dict) -> list:
    rows = []
    ref = sources["our corners"]
    for m in (PARENT, CHILD):
        for src, poses in sources.items():
            keys = sorted(k for k in poses if k[1] == m and k in truth)
            tilt = np.array([_tilt(truth[k], poses[k][:3, :3]) for k in keys])
            both = [k for k in keys if k in ref]
            a = np.array([_tilt(truth[k], poses[k][:3, :3])[:2] for k in both])
            b = np.array([_tilt(truth[k], ref[k][:3, :3])[:2] for k in both])
            r = np.mean([np.corrcoef(a[:, j], b[:, j])[0, 1] for j in range(2)]) \
                if src != "our corners" and len(both) > 2 else float("nan")
            rows.append([f"{m} {src}", len(keys), f"{np.median(np.linalg.norm(tilt, axis=1)):.2f}",
                         f"{tilt[:, 0].mean():+.2f}", f"{tilt[:, 1].mean():+.2f}",
                         f"{tilt[:, :2].std(axis=0).mean():.2f}",
                         "-" if np.isnan(r) else f"{r:.2f}"])
    return rows


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    c = abs(a @ b) / np.linalg.norm(a) / np.linalg.norm(b)
    return float(np.degrees(np.arccos(min(1.0, c))))


def axis_split(poses: dict, truth: dict) -> list[str]:
    """Degrees between the truth and the prismatic axis from ``poses`` (the child's path
    direction in the camera seen from the parent's mean rotation); with the path taken
    true (the parent's part); with the parent's rotation taken true (the path's)."""
    frames = sorted(f for (f, m) in poses if m == CHILD and (f, CHILD) in truth
                    and (f, PARENT) in poses)
    if len(frames) < 10:
        return ["-"] * 3

    def path(P):
        return np.linalg.svd(P - P.mean(axis=0))[2][0]

    d_true = path(np.array([truth[f, CHILD][:3, 3] for f in frames]))
    d_est = path(np.array([poses[f, CHILD][:3, 3] for f in frames]))
    R_true = truth[frames[0], PARENT][:3, :3]
    R_est = Rotation.from_matrix(np.array([poses[f, PARENT][:3, :3] for f in frames])
                                 ).mean().as_matrix()
    axis = R_true.T @ d_true
    return [f"{_angle(R_est.T @ d_est, axis):.2f}", f"{_angle(R_est.T @ d_true, axis):.2f}",
            f"{_angle(R_true.T @ d_est, axis):.2f}"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=240)
    ap.add_argument("--validation", default=None)
    add_write_flag(ap)
    args = ap.parse_args()
    page = Section("frontal_tilt", args)
    logging.disable(logging.WARNING)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import tracking_regression as tr

    folders = [d for d in tr.validation_dirs(args.validation) if (d / f"{NAME}.mp4").exists()]
    if not folders:
        print(f"no validation {NAME} video found", file=sys.stderr)
        return 2
    sources, truth, side = corner_sources(folders[0], args.frames)
    quads = sources.pop("quads")
    sources.update(tracker_sources(folders[0], args.frames))
    print(f"Validation {NAME}, orientation error per marker against the truth (degrees; "
          "tilt about the marker's x / y, mean; spread: per-frame std of those two):")
    print(table(orientation_rows(sources, truth),
                ["marker, corners", "frames", "median", "tilt x", "tilt y", "spread", "r"]))
    raw, near = sources["tracker, raw"], sources["our corners"]
    same = [np.degrees(Rotation.from_matrix(raw[k][:3, :3].T @ near[k][:3, :3]).magnitude())
            < 0.01 for k in raw if k in near]
    print(f"(the tracker's raw poses are the IPPE solution nearer the truth in {sum(same)} "
          f"of {len(same)} observations)")
    print(f"\nThe prismatic axis in the frame of marker {PARENT} (degrees from the truth): "
          "from these poses; with the child's path taken true (the parent's part); with "
          "the parent's rotation taken true (the path's part):")
    print(table([[src] + axis_split(p, truth) for src, p in sources.items()],
                ["poses", "axis", "parent's part", "path's part"]))
    cam = read_calibration(folders[0] / "camera.yaml")
    print("\nOur quads' height and width against the projected truth (px), by the marker's "
          "distance from the principal point (px); snapped: what moving the top and "
          "bottom sides to the doubled canvas's rows predicts:")
    print(table(height_rows(quads, truth, cam, side),
                ["marker", "distance", "frames", "height", "snapped", "rest", "width"]))
    T0 = truth[0, PARENT]
    gt = cam.project_points(transform_points(T0, marker_corners(side)))
    img = next(video_frames(folders[0] / f"{NAME}.mp4", 1))
    q = side_lines(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), gt)
    snap = snapped_quad(cam.ideal().project_points(transform_points(T0, marker_corners(side))))
    snap = cam.distort_points(snap)
    print(f"\nMarker {PARENT} in frame 0, corners (px): the truth, the image's own edges, and "
          "each side moved to the nearest boundary between samples of the doubled canvas")
    print(table([[k, f"{gt[k, 0]:.3f}, {gt[k, 1]:.3f}", f"{q[k, 0]:.3f}, {q[k, 1]:.3f}",
                  f"{snap[k, 0]:.3f}, {snap[k, 1]:.3f}"] for k in range(4)],
                ["corner", "truth", "image edges", "snapped"]))
    page.write()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
