"""Camera calibration from views of a ChArUco board.

:func:`calibrate_charuco` detects the board (``cv2.aruco.CharucoDetector``) in the frames
of a video (at most ``max_frames`` of them, evenly spaced), folder or glob that the caller
opened, picks well-spread views (greedy farthest-point selection on where the board sits in the
image, how large it is, how it is turned in the image and how it is tilted), runs
``cv2.calibrateCameraExtended`` (or, for a fisheye lens, ``cv2.fisheye.calibrate``),
fits again without the views that fit much worse than the rest, and rejects a bad result
(too few views, RMS too high) with a :class:`VisionArticError`.

How well the views cover the image is :mod:`vision_artic.tracking.coverage`'s.
"""

from __future__ import annotations

import dataclasses
import logging
import os
from dataclasses import dataclass, field

import cv2
import numpy as np

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.dictionaries import get_dictionary
from vision_artic.core.track_config import CalibrationConfig
from vision_artic.errors import VisionArticError
from vision_artic.io.video import FrameSource
from vision_artic.progress import frame_bar
from vision_artic.tracking.coverage import (
    BAD_VIEW_FACTOR,
    BAD_VIEW_MIN_PX,
    CoverageReport,
    coverage_report,
    project_board,
)

log = logging.getLogger(__name__)

#: Flags of ``cv2.fisheye.calibrate``: extrinsics re-estimated every iteration, no skew.
FISHEYE_FLAGS = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
#: A view fitting much worse than the rest (:data:`BAD_VIEW_FACTOR`) is left out of the
#: calibration, which is then fitted again without it, at most this many times.
MAX_REJECTION_ROUNDS = 3
#: Views are left out only while at least this many remain.
MIN_VIEWS_KEPT = 8
#: Frames of a video examined for the board, at most (evenly spaced).
MAX_VIDEO_FRAMES = 400
#: Stopping rule of ``cv2.fisheye.calibrate`` (its default, 100 iterations or a change
#: of 2.2e-16, may stop on the iteration count before converging).
FISHEYE_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-10)


@dataclass
class CalibrationResult:
    """A calibration and how well it fits.

    Attributes
    ----------
    intrinsics : CameraIntrinsics
        K (pixels), distortion (pinhole: k1, k2, p1, p2, k3; fisheye: k1..k4), image
        size (pixels) and ``rms``.
    rms : float
        RMS reprojection error over the used views, pixels.
    n_views : int
        Views used.
    n_candidates : int
        Frames in which the board was found with enough corners.
    frames : list of int
        Frame indices of the used views.
    report : CoverageReport
        What the used views cover, their tilts and per-view errors, and the warnings.
    left_out : list of int
        Frame indices of the chosen views left out because they fitted much worse than
        the rest (:data:`BAD_VIEW_FACTOR`).
    """

    intrinsics: CameraIntrinsics
    rms: float
    n_views: int
    n_candidates: int
    frames: list[int]
    report: CoverageReport
    left_out: list[int] = field(default_factory=list)


def make_board(config: CalibrationConfig, legacy: bool = False) -> cv2.aruco.CharucoBoard:
    """The ChArUco board of ``config`` (validated), in the layout of OpenCV < 4.6 when
    ``legacy``."""
    config.validate()
    board = cv2.aruco.CharucoBoard(tuple(int(n) for n in config.squares),
                                   float(config.square_size_m), float(config.marker_size_m),
                                   get_dictionary(config.dictionary))
    board.setLegacyPattern(bool(legacy))
    return board


#: Focal length assumed before calibrating, per pixel of the image's longer side (a
#: phone's main camera is 0.8-0.9), for the tilt cue of the view selection only.
GUESS_FOCAL_PER_SIDE = 0.85


def _view_feature(obj_pts: np.ndarray, img_pts: np.ndarray, width: int,
                  height: int) -> np.ndarray:
    """Where the board is and how it looks: centre, size, in-image angle, and its tilt.

    The tilt (the board normal's x and y in the camera frame) comes from a planar PnP
    (IPPE) with a guessed, undistorted camera: a cue to spread the views over, not a
    measurement.
    """
    p = img_pts.reshape(-1, 2)
    c = p.mean(axis=0) / [width, height]
    cov = np.cov((p / max(width, height)).T)
    ev, evec = np.linalg.eigh(cov)
    ang = np.arctan2(evec[1, 1], evec[0, 1])
    f = GUESS_FOCAL_PER_SIDE * max(width, height)
    K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]])
    ok, rvec, _ = cv2.solvePnP(obj_pts.reshape(-1, 3).astype(np.float64),
                               p.astype(np.float64), K, None, flags=cv2.SOLVEPNP_IPPE)
    n = cv2.Rodrigues(rvec)[0][:, 2] if ok else np.array([0.0, 0.0, 1.0])
    n = n if n[2] >= 0 else -n
    return np.r_[c, np.sqrt(np.abs(ev)) * 4, np.cos(2 * ang), np.sin(2 * ang), 1.5 * n[:2]]


def calibrate_charuco(frames: FrameSource, config: CalibrationConfig | None = None,
                      *, max_frames: int = MAX_VIDEO_FRAMES,
                      progress: bool | None = None) -> CalibrationResult:
    """Calibrate a camera from ChArUco board views.

    Parameters
    ----------
    frames : FrameSource
        The opened video, folder of images or glob
        (:func:`vision_artic.io.video.open_frames`).
    config : CalibrationConfig or None
        The board (squares, sides in metres, dictionary, layout), how many views to use
        and the largest RMS error accepted (None: the defaults); validated here.
    max_frames : int
        A video's frames are examined for the board every ``ceil(n_frames / max_frames)``
        frames (images: all of them), so a long video costs no more than this many
        detections.
    progress : bool or None
        A progress bar on stderr; None: only on a terminal.

    Returns
    -------
    CalibrationResult
        K in pixels and distortion of OpenCV's model (``config.fisheye``: the
        equidistant one), for the frames' image size, and its :class:`CoverageReport`.

    Raises
    ------
    VisionArticError
        For an invalid ``config``, frames of different sizes, too few views with the
        board, or an RMS reprojection error above ``config.max_rms_px``.
    """
    config = CalibrationConfig() if config is None else config
    config.validate()
    squares, dictionary = config.squares, config.dictionary
    min_corners, min_views = config.min_corners, config.min_views
    if max_frames < 1:
        raise VisionArticError(f"max_frames must be at least 1, got {max_frames}")
    source = frames.path
    if frames.kind == "video" and frames.n_frames:
        frames = dataclasses.replace(frames, step=-(-int(frames.n_frames) // int(max_frames)))
    legacies = [False, True] if config.legacy is None else [bool(config.legacy)]
    boards = [make_board(config, lg) for lg in legacies]
    detectors = [cv2.aruco.CharucoDetector(b) for b in boards]
    views: list[list[tuple[int, np.ndarray, np.ndarray]]] = [[] for _ in boards]
    size = None
    bar = frame_bar("calibrate", frames.n_frames, progress)
    for i, _, image in frames:
        if bar is not None:
            bar.update(i + 1 - bar.n)  # frames read so far, those skipped included
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
        if size is None:
            size = (gray.shape[1], gray.shape[0])
        elif size != (gray.shape[1], gray.shape[0]):
            view = os.path.basename(frames.files[i]) if frames.files else f"frame {i}"
            raise VisionArticError(f"{source}: {view} is {gray.shape[1]}x{gray.shape[0]}, "
                                   f"the first was {size[0]}x{size[1]}")
        for b, (board, det) in enumerate(zip(boards, detectors, strict=True)):
            ch_corners, ch_ids, _, _ = det.detectBoard(gray)
            if ch_ids is None or len(ch_ids) < min_corners:
                continue
            obj, img = board.matchImagePoints(ch_corners, ch_ids)
            if obj is None or len(obj) < min_corners:
                continue
            views[b].append((i, obj.reshape(-1, 3).astype(np.float32),
                             img.reshape(-1, 2).astype(np.float32)))
    if bar is not None:
        bar.close()
    best = int(np.argmax([sum(len(v[1]) for v in vs) for vs in views]))
    cands = views[best]
    if len(cands) < min_views:
        raise VisionArticError(
            f"{source}: the {squares[0]}x{squares[1]} {dictionary} ChArUco board was found "
            f"in {len(cands)} view(s) with at least {min_corners} corners; need {min_views}. "
            "Check the board's squares, dictionary and sizes, or add views")
    chosen = _spread_views(cands, size, config.max_views)
    left_out: list[tuple[int, float, float]] = []  # (frame, its RMS px, the median's)
    for _ in range(MAX_REJECTION_ROUNDS + 1):
        obj = [cands[k][1] for k in chosen]
        img = [cands[k][2] for k in chosen]
        if config.fisheye:
            rms, K, D, rvecs, tvecs = _calibrate_fisheye(obj, img, size, source)
        else:
            rms, K, D, rvecs, tvecs = cv2.calibrateCameraExtended(obj, img, size, None,
                                                                  None)[:5]
        trial = CameraIntrinsics(K, D.reshape(-1), size[0], size[1],
                                 model="fisheye" if config.fisheye else "pinhole")
        view_rms = np.array([_view_rms(trial, o, p, rv, tv)
                             for o, p, rv, tv in zip(obj, img, rvecs, tvecs, strict=True)])
        med = float(np.median(view_rms))
        bad = view_rms > max(BAD_VIEW_FACTOR * med, BAD_VIEW_MIN_PX)
        if not bad.any() or len(chosen) - int(bad.sum()) < max(min_views, MIN_VIEWS_KEPT):
            break
        left_out += [(cands[k][0], float(e), med) for k, e, b in zip(chosen, view_rms, bad,
                                                                     strict=True) if b]
        chosen = [k for k, b in zip(chosen, bad, strict=True) if not b]
    rms = float(rms)
    log.info("calibration: %d views, RMS %.3f px", len(chosen), rms)
    if not np.isfinite(rms) or rms > config.max_rms_px:
        raise VisionArticError(
            f"{source}: calibration rejected: RMS reprojection error {rms:.3f} px is above "
            f"{config.max_rms_px} px; check the board geometry options or use sharper views")
    if not (K[0, 0] > 0 and K[1, 1] > 0 and np.all(np.isfinite(D))):
        raise VisionArticError(f"{source}: calibration rejected: degenerate camera matrix")
    intr = CameraIntrinsics(K, D.reshape(-1), size[0], size[1], rms,
                            model="fisheye" if config.fisheye else "pinhole")
    used = [cands[k][0] for k in chosen]
    files = [os.path.basename(frames.files[i]) for i in used] if frames.files else None
    report = coverage_report(intr, obj, img, rvecs, tvecs, used, files)
    if left_out:
        def view_name(f: int) -> str:
            return os.path.basename(frames.files[f]) if frames.files else f"frame {f}"
        report.warnings.append(
            "views fitting much worse than the rest left out of the calibration (blurred, "
            "or a bent board?): " + ", ".join(f"{view_name(f)} {e:.2f} px"
                                              for f, e, _ in left_out)
            + f" against a median {left_out[0][2]:.2f} px")
    return CalibrationResult(intr, rms, len(chosen), len(cands), used, report,
                             [f for f, _, _ in left_out])


def _view_rms(intr: CameraIntrinsics, obj: np.ndarray, img: np.ndarray, rvec: np.ndarray,
              tvec: np.ndarray) -> float:
    """RMS distance (pixels) between a view's corners ``img`` (n, 2) and the projection of
    its board points ``obj`` (n, 3) [m] from its pose (rvec, tvec)."""
    err = np.linalg.norm(project_board(intr, obj, rvec, tvec) - img.reshape(-1, 2), axis=1)
    return float(np.sqrt(np.mean(err ** 2)))


def _calibrate_fisheye(obj: list[np.ndarray], img: list[np.ndarray], size: tuple[int, int],
                       source: str | os.PathLike) -> tuple:
    """``cv2.fisheye.calibrate`` on board views: (RMS px, K (3, 3), (k1, k2, k3, k4),
    rvecs, tvecs) with each view's ``cam_T_board`` as a Rodrigues vector and a translation.

    ``obj`` (n_i, 3) board points in metres and ``img`` (n_i, 2) pixels per view; OpenCV's
    fisheye functions want them as (n_i, 1, 3) and (n_i, 1, 2) float64.
    """
    obj = [o.reshape(-1, 1, 3).astype(np.float64) for o in obj]
    img = [p.reshape(-1, 1, 2).astype(np.float64) for p in img]
    try:
        rms, K, D, rvecs, tvecs = cv2.fisheye.calibrate(obj, img, size, None, None,
                                                flags=FISHEYE_FLAGS,
                                                criteria=FISHEYE_CRITERIA)
    except cv2.error as exc:
        msg = str(exc).strip().splitlines()[-1] if str(exc).strip() else "no solution"
        raise VisionArticError(
            f"{source}: fisheye calibration failed ({msg}); add views or check the lens "
            "model") from None
    return float(rms), K, D.reshape(-1), rvecs, tvecs


def _spread_views(cands: list, size: tuple[int, int], max_views: int) -> list[int]:
    """Greedy farthest-point choice of up to ``max_views`` views, most corners first."""
    n = len(cands)
    if n <= max_views:
        return list(range(n))
    feats = np.array([_view_feature(c[1], c[2], *size) for c in cands])
    counts = np.array([len(c[1]) for c in cands])
    chosen = [int(np.argmax(counts))]
    dist = np.linalg.norm(feats - feats[chosen[0]], axis=1)
    while len(chosen) < max_views:
        k = int(np.argmax(dist * (0.5 + 0.5 * counts / counts.max())))
        chosen.append(k)
        dist = np.minimum(dist, np.linalg.norm(feats - feats[k], axis=1))
    return sorted(chosen)
