"""`vision-artic track INPUT --calib CALIB.yaml --dict NAME --marker-size M -o TRACKS.csv`."""

from __future__ import annotations

import argparse
import logging
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from vision_artic.core.track_config import TrackConfig
    from vision_artic.core.tracks import Tracks

log = logging.getLogger(__name__)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "track", help="marker video to per-frame 6-DOF marker poses (tracks CSV)",
        description="Detect fiducial markers in a video, a folder of images (name order) "
                    "or a glob of images, and write each marker's pose in the camera frame "
                    "per frame (camera <- marker), with its image corners, reprojection "
                    "error and planar-ambiguity ratio.")
    p.add_argument("input", metavar="INPUT", help="video file, folder of images, or glob")
    add_track_options(p)
    p.add_argument("-o", "--output", metavar="TRACKS.csv", required=True,
                   help="tracks file to write (atomically; also on Ctrl-C or a truncated "
                        "video, with the frames so far)")
    p.add_argument("--rrd", metavar="REC.rrd", help="also write a rerun recording")


def add_track_options(p: argparse.ArgumentParser) -> None:
    """The camera, dictionary, marker and detection options (shared with ``process``).

    Defaults and choices are :class:`~vision_artic.core.track_config.TrackConfig`'s.
    """
    from vision_artic.core.track_config import (
        PROFILE_CHOICES,
        REFINEMENTS,
        SMOOTHING,
        DetectorConfig,
        TrackConfig,
    )

    track, det = TrackConfig(), DetectorConfig()
    p.add_argument("--calib", metavar="CALIB.yaml", required=True,
                   help="camera calibration: OpenCV YAML or XML (as `vision-artic calibrate` "
                        "writes) or ROS camera_info YAML; pinhole or fisheye")
    # each option's dest is its TrackConfig field, so that a ParameterError names it
    p.add_argument("--dict", dest="dictionary", default=track.dictionary, metavar="NAME",
                   help=f"OpenCV marker dictionary (default {track.dictionary})")
    p.add_argument("--marker-size", dest="marker_size_m", type=float,
                   default=track.marker_size_m, metavar="METRES",
                   help="side of the black square, metres, e.g. 0.141 for 14.1 cm "
                        "(required unless --marker-sizes gives every marker's)")
    p.add_argument("--marker-sizes", metavar="ID=M,...",
                   help="per-marker sides overriding --marker-size, e.g. 3=0.05,7=0.1")
    p.add_argument("--ids", dest="allowed_ids", metavar="ID,...",
                   help="report only these marker ids (e.g. 1,2,3 or 0-7)")
    g = p.add_argument_group("detection and pose")
    g.add_argument("--refinement", default=det.refinement, choices=REFINEMENTS,
                   help=f"corner refinement (default {det.refinement}: edge, then pattern for "
                   "small markers near head-on, whose orientation the outline leaves weak; "
                   "edge: unbiased edge-line fit of the outline; pattern: then the quad's "
                   "shape from the whole pattern for every marker of 3 px a cell and more: "
                   "better near head-on, about 2.5 ms a marker)")
    g.add_argument("--min-confidence", type=float, default=det.min_confidence, metavar="C",
                   help="drop detections of lower OpenCV confidence, 0..1 "
                        f"(default {det.min_confidence:g})")
    g.add_argument("--max-bit-error", type=float, default=det.max_bit_error, metavar="RATE",
                   help="OpenCV errorCorrectionRate, 0..1 (default 0.6); lower rejects "
                        "more false detections")
    g.add_argument("--detector-profile", dest="profile", choices=PROFILE_CHOICES,
                   default=det.profile,
                   help="fast (real time), thorough (finds smaller markers, slower) or auto "
                        "(thorough for image folders and globs, fast for videos; default "
                        f"{det.profile})")
    g.add_argument("--max-view-angle", dest="max_view_angle_deg", type=float,
                   default=track.max_view_angle_deg, metavar="DEG",
                   help="drop views more oblique than this, degrees from frontal (default "
                        f"{track.max_view_angle_deg:g}: grazing views have ill-determined "
                        "depth)")
    g.add_argument("--smoothing", choices=SMOOTHING, default=track.smoothing,
                   help=f"none (raw poses), cv (two-sided local quadratic smoother, window "
                        "cross-validated per track or per minute of a long one, no lag) or "
                        "auto (cv for a video, none "
                        "for still images; in process the markers are "
                        "grouped on the raw tracks, then the parts and the written tracks "
                        f"smoothed); default {track.smoothing}")
    g.add_argument("--fps", type=float, default=track.fps,
                   help="frame rate for image sequences (default 30)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: only on a terminal)")


def config_from_args(args: argparse.Namespace) -> TrackConfig:
    """TrackConfig from the options of :func:`add_track_options`, validated."""
    from vision_artic.core.track_config import DetectorConfig, TrackConfig
    from vision_artic.io.marker_text import parse_ids, parse_marker_sizes

    detector = DetectorConfig(refinement=args.refinement, min_confidence=args.min_confidence,
                              max_bit_error=args.max_bit_error, profile=args.profile)
    config = TrackConfig(dictionary=args.dictionary, marker_size_m=args.marker_size_m,
                         marker_sizes=parse_marker_sizes(args.marker_sizes, "--marker-sizes"),
                         allowed_ids=set(parse_ids(args.allowed_ids, "--ids")) if args.allowed_ids
                         else None, detector=detector,
                         max_view_angle_deg=args.max_view_angle_deg, smoothing=args.smoothing,
                         fps=args.fps)
    config.validate()
    from vision_artic.checks import marker_size_problem

    for sizes, option in ((config.marker_size_m, "--marker-size"),
                          (config.marker_sizes, "--marker-sizes")):
        problem = marker_size_problem(sizes, option)
        if problem:
            logging.getLogger("vision_artic.checks").warning("%s", problem)
    return config


class _DistanceCheck:
    """What :func:`~vision_artic.checks.distance_message` needs of rows that are not kept:
    each marker's distances (float32, 4 bytes a row) and whether it was ever behind."""

    def __init__(self) -> None:
        self.distances: dict[int, list[np.ndarray]] = {}
        self.behind: set[int] = set()

    def add(self, tracks: Tracks) -> None:
        for m in np.unique(tracks.marker):
            p = tracks.position[tracks.marker == m]
            self.distances.setdefault(int(m), []).append(
                np.linalg.norm(p, axis=1).astype(np.float32))
            if np.any(p[:, 2] < 0):
                self.behind.add(int(m))

    def problem(self) -> str | None:
        from vision_artic.checks import distance_message

        medians = {m: float(np.median(np.concatenate(self.distances[m]).astype(np.float64)))
                   for m in sorted(self.distances)}
        return distance_message(medians, sorted(self.behind))


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from vision_artic.io.calibration import read_calibration
    from vision_artic.io.tracks import TracksWriter
    from vision_artic.io.tracks_spill import TracksSpill
    from vision_artic.io.video import open_frames
    from vision_artic.tracking.track import EXTRA_COLUMNS, track_video

    config = config_from_args(args)
    intrinsics = read_calibration(args.calib)
    out = Path(args.output)
    frames = open_frames(args.input, fps=config.fps)
    # the rows are written as they are finished (a long video's tracks are never all
    # in memory)
    writer = TracksWriter(out, EXTRA_COLUMNS)
    check = _DistanceCheck()
    done = False
    # kept for the recording on disk, not in memory (read back a block at a time)
    spill = TracksSpill() if args.rrd else None

    def on_rows(tracks: Tracks) -> None:
        writer.write(tracks)
        check.add(tracks)
        if spill is not None:
            spill.append(tracks)

    def keep_so_far(_: Tracks) -> None:
        nonlocal done
        writer.commit()
        done = True
        log.warning("%s: stopped early; %d observations so far written to %s", args.input,
                    writer.rows, out)

    try:
        track_video(frames, intrinsics, config, progress=args.progress,
                    on_stop=keep_so_far, on_rows=on_rows, keep=False)
        writer.commit()
        done = True
        problem = check.problem()
        if problem:
            logging.getLogger("vision_artic.checks").warning("%s: %s", out, problem)
        if spill is not None:
            from vision_artic.recording.writer import write_track_recording

            write_track_recording(args.rrd, args.input, intrinsics, spill)
    finally:
        if not done:
            writer.abort()
        if spill is not None:
            spill.close()
    return 0
