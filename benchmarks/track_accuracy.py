"""Tracker accuracy against ground truth: ours beside plain OpenCV and AprilTag 3.

Scenes (``vision_artic.sim.scenes_tracking``, 6 cm AprilTag 36h11 markers unless named
otherwise, the project's 720p camera ``vision_artic.render.default_camera``): six markers
spread over the view at 0.5, 1, 2 and 3 m, and at 2 m with 8, 10 and 12 cm markers; one
marker nearly head-on at 1.8 m (``frontal``); a body carrying two
markers nearly head-on at 1.8 m with a drawer below (``cabinet``); a marker sliding across
the view 60 degrees off frontal (``window``). Each clip is rendered with sensor noise,
encoded to H.264 and decoded again, as a user's video is; every method sees the same
decoded frames.

- ``opencv``: default ``ArucoDetector`` + ``SOLVEPNP_IPPE_SQUARE``'s lower-error solution.
- ``at3-d2``, ``at3-d1``: AprilTag 3 (``pupil_apriltags``, quad_decimate 2 and 1) on the
  image undistorted by ``cv2.remap``, with its own pose estimate.
- ``ours``: ``MarkerTracker`` with its defaults (the tracks ``vision-artic track``
  writes; corner refinement ``"auto"``: the outline's edge-line fit, and the marker's
  whole pattern aligned to the image for small markers near head-on).
- ``ours cv``: the same with ``TrackConfig(smoothing="cv")`` (``smooth_track``: a
  two-sided local quadratic fit, its window chosen per track by cross-validation).
- ``parts``, ``parts smooth``: every marker at the pose its part's fused pose implies
  (``build_parts`` on the ``ours`` tracks with ``process``'s video grouping: what the
  learner uses; ``smooth``: ``fuse_part_poses(..., smooth=True)``); a one-marker part is
  its marker. ``parts`` is shown only where a body carries several markers (elsewhere it
  is ``ours``). ``true parts`` / ``true parts smooth``: the same fusion with the scene's
  true grouping and marker offsets (what fusion gives once the grouping is right).
- ``edge``, ``edge cv``, ``edge parts smooth`` and ``pattern``, ``pattern cv``,
  ``pattern parts smooth``: ``ours``, ``ours cv`` and ``parts smooth`` with
  ``DetectorConfig(refinement="edge")`` (the outline's fit alone, the default before
  ``"auto"``) and ``refinement="pattern"`` (the quad's shape from the marker's whole
  pattern for every marker, :mod:`vision_artic.tracking.align`).
- ``oracle 0.1`` / ``0.05`` / ``0.02``: the true corners plus Gaussian noise of that many px,
  IPPE and our ambiguity resolution: what four corners of that quality can give.

Per method: detection rate (of the markers in view, facing the camera within
:data:`IN_VIEW_DEG`: 1 deg inside the tracker's 75 deg grazing cut, which it applies to its
own estimate, a few tenths of a degree off the truth there),
median and 90th percentile position (mm) and orientation (deg) error, flips (> 10 deg),
lag (frames the positions trail the truth by, :func:`lag_frames`: 0 without lag).
Every clip is encoded at x264 crf 26 (the shipped videos' setting, 2.2-2.8 Mbit/s at
720p here, less than a camera records); a second table encodes ``--codec-scenes`` at
``--codec-crfs`` as well, with each clip's bit rate: near head-on, where a degree is a few
hundredths of a pixel on the corners, the codec's corner bias sets the accuracy.

    python benchmarks/track_accuracy.py [--frames 60] [--scenes frontal,cabinet]
        [--codec-scenes frontal,cabinet] [--codec-crfs 14,20]
"""

from __future__ import annotations

import argparse
import multiprocessing
import tempfile
from pathlib import Path

import cv2
import numpy as np
from common import table
from measurements import Section, add_write_flag

from vision_artic.core.encoding import DEFAULT_CRF
from vision_artic.core.grouping_config import video_grouping_config
from vision_artic.core.track_config import DetectorConfig, TrackConfig
from vision_artic.geometry import marker_corners, pose_errors, transform_points, view_angles
from vision_artic.io.mp4 import VideoWriter, read_video_frames
from vision_artic.parts.fusion import fuse_part_poses
from vision_artic.parts.grouping import RigidPartGrouping, group_markers
from vision_artic.render import Rasterizer, default_camera, render_markers_image
from vision_artic.sim.scenes_tracking import SCENES
from vision_artic.tracking.detect import detect_markers
from vision_artic.tracking.detector import make_detector
from vision_artic.tracking.poses import estimate_pose, resolve_ambiguity
from vision_artic.tracking.track import MarkerTracker

#: OpenCV's marker frame in AprilTag 3's tag frame (pose_R maps tag to camera): x and z
#: reversed (measured on frontal renders).
AT_T_MARKER = np.diag([-1.0, 1.0, -1.0])
FLIP_DEG = 10.0
#: Views counted for detection: within this angle of the line of sight (deg).
IN_VIEW_DEG = 74.0
#: Bit rate (Mbit/s) of each rendered clip, by (scene, crf).
BITRATES: dict[tuple[str, int], float] = {}

Poses = dict[tuple[int, int], np.ndarray]  # (frame, marker) -> cam_T_marker


def render_clip(cam, scene, n_frames: int, workdir: Path, crf: int = DEFAULT_CRF
                ) -> tuple[list, Poses, set]:
    """Decoded H.264 frames (x264 at ``crf``), the true poses, and the (frame, marker)
    keys in view."""
    rast = Rasterizer(cam, 2)
    truth: Poses = {}
    in_view = set()
    path = workdir / f"{scene.name}_crf{crf}.mp4"
    writer = VideoWriter(path, cam.width, cam.height, cam.fps, crf=crf)
    for i in range(n_frames):
        markers = scene.markers(i, n_frames)
        writer.write(render_markers_image(cam, markers, supersample=2, noise=1.5, seed=i,
                                          lighting=0.3, rasterizer=rast))
        for m, size, T in markers:
            truth[(i, m)] = T
            uv = cam.project(transform_points(T, marker_corners(size)))
            inside = np.all((uv >= 0) & (uv < [cam.width, cam.height]))
            if inside and view_angles(T[None])[0] < np.deg2rad(IN_VIEW_DEG):
                in_view.add((i, m))
    writer.close()
    BITRATES[(scene.name, crf)] = path.stat().st_size * 8 / (n_frames / cam.fps) / 1e6
    return read_video_frames(path), truth, in_view


def run_opencv(frames: list, cam, size: float) -> Poses:
    det = make_detector(config=DetectorConfig(refinement="none"),
                        parameters=cv2.aruco.DetectorParameters())
    out: Poses = {}
    for i, img in enumerate(frames):
        d = detect_markers(img, det)
        for m, c in zip(d.ids, d.corners, strict=True):
            out[(i, int(m))] = estimate_pose(c, size, cam.intrinsics).cam_T_marker[0]
    return out


def _frames_from(frames, start: int):
    """``(index, BGR image)`` of ``frames[start:]``: a list, or a video file's path."""
    if isinstance(frames, (str, Path)):
        cap = cv2.VideoCapture(str(frames))
        i = 0
        while True:
            ok, img = cap.read()
            if not ok:
                break
            if i >= start:
                yield i, img
            i += 1
        cap.release()
        return
    yield from ((i, frames[i]) for i in range(start, len(frames)))


def _n_frames(frames) -> int:
    if isinstance(frames, (str, Path)):
        return sum(1 for _ in _frames_from(frames, 0))
    return len(frames)


def _apriltag_worker(frames, cam, decimate: float, size: float, start: int,
                     conn) -> None:
    """Send ``(frame, [(tag id, cam_T_marker)])`` for ``frames[start:]`` (a list of
    images or a video file's path), then None."""
    from pupil_apriltags import Detector

    K, D = cam.intrinsics.camera_matrix, cam.intrinsics.dist_coeffs
    mx, my = cv2.initUndistortRectifyMap(K, D, None, K, (cam.width, cam.height),
                                         cv2.CV_32FC1)
    det = Detector(families="tag36h11", quad_decimate=decimate)
    params = (K[0, 0], K[1, 1], K[0, 2], K[1, 2])
    for i, img in _frames_from(frames, start):
        gray = cv2.remap(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), mx, my,
                         cv2.INTER_LINEAR)
        found = []
        for tag in det.detect(gray, estimate_tag_pose=True, camera_params=params,
                              tag_size=size):
            T = np.eye(4)
            T[:3, :3] = tag.pose_R @ AT_T_MARKER
            T[:3, 3] = tag.pose_t.reshape(3)
            found.append((int(tag.tag_id), T))
        conn.send((i, found))
    conn.send(None)


def run_apriltag(frames, cam, decimate: float, size: float) -> tuple[Poses, int]:
    """AprilTag 3's poses, and the number of frames on which the library crashed, on
    ``frames`` (a list of BGR images, or a video file's path).

    Its pose estimate now and then corrupts the heap and aborts the process (a known
    fault of ``estimate_tag_pose``), so it runs in a child process that is restarted after
    the frame it died on; such a frame counts as not detected. The child is spawned, not
    forked: a child forked while OpenCV's worker threads held a lock deadlocked in its
    first OpenCV call.
    """
    ctx = multiprocessing.get_context("spawn")
    out: Poses = {}
    crashed, start, n_frames = 0, 0, _n_frames(frames)
    while start < n_frames:
        recv, send = ctx.Pipe(duplex=False)
        child = ctx.Process(target=_apriltag_worker, args=(frames, cam, decimate, size, start,
                                                                 send))
        child.start()
        send.close()
        done = False
        try:
            while (msg := recv.recv()) is not None:
                i, found = msg
                start = i + 1
                out.update({(i, m): T for m, T in found})
            done = True
        except EOFError:
            crashed += 1
            start += 1
        child.join()
        if done:
            break
    return out, crashed


def run_ours(frames: list, cam, size: float, smoothing: str = "none",
             refinement: str = "auto"):
    config = TrackConfig(marker_size_m=size, smoothing=smoothing,
                         detector=DetectorConfig(refinement=refinement))
    tracker = MarkerTracker(cam.intrinsics, config, kind="video")
    for i, img in enumerate(frames):
        tracker.add_frame(i, i / cam.fps, img)
    return tracker.finish()


def tracks_to_poses(tracks) -> Poses:
    T = tracks.matrices()
    return {(int(f), int(m)): T[k] for k, (f, m) in enumerate(zip(tracks.frame, tracks.marker,
                                                                  strict=True))}


def true_grouping(scene, truth: Poses, markers: list[int]) -> RigidPartGrouping:
    """The scene's bodies as a grouping with the true marker offsets (an oracle)."""
    g = RigidPartGrouping(video_grouping_config())
    in_body = {m for body in scene.bodies for m in body}
    g.groups_ = [list(b) for b in scene.bodies] + [[m] for m in markers if m not in in_body]
    g.groups_.sort(key=lambda grp: grp[0])
    g.labels_ = {m: k for k, grp in enumerate(g.groups_) for m in grp}
    g.marker_noise_, g.part_T_marker_ = {}, {}
    i0 = min(i for i, _ in truth)
    for grp in g.groups_:
        for m in grp:
            g.part_T_marker_[m] = np.linalg.inv(truth[(i0, grp[0])]) @ truth[(i0, m)]
    return g


def run_parts(tracks, cam, size: float, smooth: bool = False,
              grouping: RigidPartGrouping | None = None) -> Poses:
    """Every marker at the pose its part's fused pose implies (``smooth``: the part poses
    smoothed by ``fuse_part_poses``). ``grouping``: given, else found from the tracks
    with ``process``'s video grouping."""
    if grouping is None:
        grouping = group_markers(tracks, video_grouping_config())
    parts = fuse_part_poses(tracks, grouping, cam.intrinsics, size, smooth=smooth)
    seen = set(tracks_to_poses(tracks))
    out: Poses = {}
    for pid, group in zip(parts.ids, grouping.groups_, strict=True):
        for f, cam_T_part in zip(parts.frames[pid], parts.poses[pid], strict=True):
            for m in group:
                if (int(f), m) in seen:
                    out[(int(f), m)] = cam_T_part @ grouping.part_T_marker_[m]
    return out


def run_oracle(truth: Poses, in_view: set, cam, size: float, sigma_px: float,
               seed: int) -> Poses:
    rng = np.random.default_rng(seed)
    by_marker: dict[int, list] = {}
    for (i, m) in sorted(in_view):
        uv = cam.project(transform_points(truth[(i, m)], marker_corners(size)))
        cand = estimate_pose(uv + rng.normal(0, sigma_px, uv.shape), size, cam.intrinsics)
        by_marker.setdefault(m, []).append((i, cand))
    cfg = TrackConfig()
    out: Poses = {}
    for m, obs in by_marker.items():
        frames = np.array([i for i, _ in obs])
        cand = np.array([c.cam_T_marker for _, c in obs])
        err = np.array([c.reproj_err for _, c in obs])
        choice = resolve_ambiguity(frames, cand, err, cfg.sigma_px, cfg.sigma_rot_rad,
                                   cfg.max_gap_frames)
        for k, i in enumerate(frames):
            out[(int(i), m)] = cand[k, choice[k]]
    return out


def lag_frames(est: Poses, truth: Poses, keys: list) -> float:
    """The estimate's lag behind the truth, frames: the time shift that best explains its
    position errors as the true motion's, ``-sum(e . v) / sum(v . v)`` over ``keys``
    (``e`` the position error, ``v`` the true velocity, central differences, per frame).
    A causal filter lags by about its window's mean age; 0 for estimates without lag; NaN
    where the markers do not move (their positions)."""
    num = den = 0.0
    for i, m in keys:
        if (i - 1, m) in truth and (i + 1, m) in truth:
            v = (truth[(i + 1, m)][:3, 3] - truth[(i - 1, m)][:3, 3]) / 2.0
            e = est[(i, m)][:3, 3] - truth[(i, m)][:3, 3]
            num, den = num - float(e @ v), den + float(v @ v)
    return num / den if den > 0 else float("nan")


def score(est: Poses, truth: Poses, in_view: set) -> list:
    keys = [k for k in est if k in truth]
    if not keys:
        return [0.0] + ["-"] * 6
    dp, dr = pose_errors(np.array([est[k] for k in keys]), np.array([truth[k] for k in keys]))
    dp, dr = dp * 1e3, np.degrees(dr)
    rate = 100.0 * len(set(keys) & in_view) / max(len(in_view), 1)
    return [f"{rate:.1f}", f"{np.median(dp):.2f}", f"{np.percentile(dp, 90):.2f}",
            f"{np.median(dr):.3f}", f"{np.percentile(dr, 90):.2f}", int(np.sum(dr > FLIP_DEG)),
            _lag_text(lag_frames(est, truth, keys))]


def _lag_text(lag: float) -> str:
    return "-" if not np.isfinite(lag) else f"{lag:+.2f}"


def codec_quality(cam, args, workdir: Path) -> list:
    """Rows of ours, ours cv, (true) parts smooth and AprilTag 3's better setting for the
    ``--codec-scenes`` at each ``--codec-crfs``: how much the codec sets the accuracy."""
    names = [n for n in args.codec_scenes.split(",") if n]
    rows = []
    for name in names:
        scene = SCENES[name]
        for crf in [int(c) for c in args.codec_crfs.split(",") if c]:
            frames, truth, in_view = render_clip(cam, scene, args.frames, workdir, crf)
            size = scene.size
            tracks = run_ours(frames, cam, size)
            at3 = {d: run_apriltag(frames, cam, d, size)[0] for d in (2, 1)}
            scored = {f"at3-d{d}": score(est, truth, in_view) for d, est in at3.items()}
            best = min(scored, key=lambda k: float(scored[k][3]) if scored[k][3] != "-"
                       else np.inf)
            methods = {best: scored[best],
                       "ours": score(tracks_to_poses(tracks), truth, in_view),
                       "ours cv": score(tracks_to_poses(run_ours(frames, cam, size, "cv")),
                                        truth, in_view),
                       "parts smooth": score(run_parts(tracks, cam, size, smooth=True),
                                             truth, in_view)}
            if scene.bodies:
                groups = true_grouping(scene, truth, tracks.markers)
                methods["true parts smooth"] = score(
                    run_parts(tracks, cam, size, True, groups), truth, in_view)
            for method, sc in methods.items():
                rows.append([name, crf, f"{BITRATES[(name, crf)]:.1f}", method] + sc)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--scenes", default=",".join(SCENES),
                    help=f"comma-separated, of {', '.join(SCENES)}")
    ap.add_argument("--codec-scenes", default="frontal,cabinet",
                    help="scenes also encoded at each --codec-crfs ('' for none)")
    ap.add_argument("--codec-crfs", default="14,20",
                    help=f"x264 crf values for --codec-scenes (the main table: {DEFAULT_CRF})")
    add_write_flag(ap)
    args = ap.parse_args()
    page = Section("track_accuracy", args)
    cam = default_camera()
    rows, notes = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenes.split(","):
            scene = SCENES[name]
            frames, truth, in_view = render_clip(cam, scene, args.frames, Path(tmp))
            size = scene.size
            tracks = run_ours(frames, cam, size)
            methods = {"opencv": run_opencv(frames, cam, size)}
            for decimate in (2, 1):
                methods[f"at3-d{decimate}"], n_crashed = run_apriltag(frames, cam, decimate,
                                                                      size)
                if n_crashed:
                    notes.append(f"{name}: AprilTag 3 (decimate {decimate}) crashed on "
                                 f"{n_crashed} frame(s), counted as not detected")
            methods["ours"] = tracks_to_poses(tracks)
            smoothed = run_ours(frames, cam, size, "cv")
            methods["ours cv"] = tracks_to_poses(smoothed)
            if scene.bodies:
                methods["parts"] = run_parts(tracks, cam, size)
            methods["parts smooth"] = run_parts(tracks, cam, size, smooth=True)
            for ref in ("edge", "pattern"):
                other = run_ours(frames, cam, size, refinement=ref)
                methods[ref] = tracks_to_poses(other)
                methods[f"{ref} cv"] = tracks_to_poses(run_ours(frames, cam, size, "cv", ref))
                methods[f"{ref} parts smooth"] = run_parts(other, cam, size, smooth=True)
            if scene.bodies:
                oracle_groups = true_grouping(scene, truth, tracks.markers)
                methods["true parts"] = run_parts(tracks, cam, size, grouping=oracle_groups)
                methods["true parts smooth"] = run_parts(tracks, cam, size, True, oracle_groups)
            for sigma in (0.1, 0.05, 0.02):
                methods[f"oracle {sigma:g}"] = run_oracle(truth, in_view, cam, size, sigma, 0)
            for method, est in methods.items():
                rows.append([name, method] + score(est, truth, in_view))
        codec_rows = codec_quality(cam, args, Path(tmp))
    print(table(rows, ["scene", "method", "det%", "pos med", "p90", "rot med", "p90",
                       "flips", "lag"]))
    print("(position mm, orientation deg; flips: orientation off by more than "
          f"{FLIP_DEG:g} deg; lag: frames the positions trail the truth by, "
          f"benchmarks.track_accuracy.lag_frames; every clip x264 crf {DEFAULT_CRF}, "
          + ", ".join(f"{n} {BITRATES[(n, DEFAULT_CRF)]:.1f}"
                      for n in args.scenes.split(",")) + " Mbit/s)")
    if codec_rows:
        print()
        print(table(codec_rows, ["scene", "crf", "Mbit/s", "method", "det%", "pos med", "p90",
                                 "rot med", "p90", "flips", "lag"]))
        print("(the same clips encoded at other x264 qualities: lower crf, more bits, "
              "corners nearer the truth)")
    for note in notes:
        print(note)
    page.write()


if __name__ == "__main__":
    main()
