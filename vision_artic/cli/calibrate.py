"""`vision-artic calibrate INPUT -o CALIB.yaml --squares 5x7 --square-size M --marker-size M
--dict NAME [--fisheye]`: camera intrinsics from ChArUco board views."""

from __future__ import annotations

import argparse
import sys

from vision_artic.errors import VisionArticError


def add_parser(sub: argparse._SubParsersAction) -> None:
    from vision_artic.core.track_config import CalibrationConfig
    from vision_artic.tracking.calibrate import MAX_VIDEO_FRAMES

    d = CalibrationConfig()
    p = sub.add_parser(
        "calibrate", help="camera intrinsics from a video or images of a ChArUco board",
        description="Calibrate a camera (K and distortion) from a video, a folder or a glob "
                    "of images of a ChArUco board; well-spread views are picked, the RMS "
                    "reprojection error and a coverage report (image regions the board "
                    "reached, its tilts, per-view errors) are printed, warnings say what to "
                    "film more of, and a bad calibration is rejected.")
    p.add_argument("input", metavar="INPUT", help="video file, folder of images, or glob")
    p.add_argument("-o", "--output", metavar="CALIB.yaml", required=True,
                   help="calibration file to write (OpenCV YAML, atomically)")
    squares = "x".join(str(n) for n in d.squares)
    p.add_argument("--squares", default=squares, metavar="XxY",
                   help=f"board squares across x down (default {squares})")
    # each option's dest is its CalibrationConfig field, so that a ParameterError names it
    p.add_argument("--square-size", dest="square_size_m", type=float, required=True,
                   metavar="METRES",
                   help="side of a chessboard square, metres")
    p.add_argument("--marker-size", dest="marker_size_m", type=float, required=True,
                   metavar="METRES",
                   help="side of a board marker, metres")
    p.add_argument("--dict", dest="dictionary", default=d.dictionary, metavar="NAME",
                   help=f"the board's marker dictionary (default {d.dictionary})")
    p.add_argument("--legacy", action=argparse.BooleanOptionalAction, default=d.legacy,
                   help="board layout of OpenCV < 4.6 (default: try both)")
    p.add_argument("--max-views", type=int, default=d.max_views,
                   help=f"at most this many well-spread views (default {d.max_views})")
    p.add_argument("--min-views", type=int, default=d.min_views,
                   help=f"fewer usable views is an error (default {d.min_views})")
    p.add_argument("--fisheye", action="store_true", default=d.fisheye,
                   help="calibrate OpenCV's equidistant fisheye model (4 coefficients; "
                        "action cameras, very wide lenses) instead of the pinhole model")
    p.add_argument("--max-rms", dest="max_rms_px", type=float, default=d.max_rms_px,
                   metavar="PX",
                   help="reject a calibration with a larger RMS error (default "
                        f"{d.max_rms_px:g} px)")
    p.add_argument("--max-frames", type=int, default=MAX_VIDEO_FRAMES, metavar="N",
                   help="examine at most N evenly spaced frames of a video for the board "
                        f"(default {MAX_VIDEO_FRAMES}; image folders and globs: every image)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: only on a terminal)")


def parse_squares(text: str) -> tuple[int, int]:
    """``"5x7"`` -> ``(5, 7)``."""
    try:
        a, b = text.lower().split("x")
        return int(a), int(b)
    except ValueError:
        raise VisionArticError(f"--squares: cannot read {text!r}; write e.g. 5x7") from None


def run(args: argparse.Namespace) -> int:
    from vision_artic.core.track_config import CalibrationConfig
    from vision_artic.io.calibration import write_calibration
    from vision_artic.io.video import open_frames
    from vision_artic.tracking.calibrate import calibrate_charuco

    config = CalibrationConfig(squares=parse_squares(args.squares),
                               square_size_m=args.square_size_m,
                               marker_size_m=args.marker_size_m, dictionary=args.dictionary,
                               legacy=args.legacy, max_views=args.max_views,
                               min_views=args.min_views, max_rms_px=args.max_rms_px,
                               fisheye=args.fisheye)
    if args.max_frames < 1:
        raise VisionArticError(f"--max-frames must be at least 1, got {args.max_frames}")
    config.validate()
    res = calibrate_charuco(open_frames(args.input), config, max_frames=args.max_frames,
                            progress=args.progress)
    write_calibration(args.output, res.intrinsics)
    k = res.intrinsics
    print(f"calibrated a {k.model} camera from {res.n_views} views ({res.n_candidates} with "
          f"the board): RMS {res.rms:.3f} px, fx {k.fx:.2f} fy {k.fy:.2f} cx {k.cx:.2f} "
          f"cy {k.cy:.2f}; wrote {args.output}")
    for line in res.report.lines():
        print(line)
    for w in res.report.warnings:
        print(f"warning: {w}", file=sys.stderr)
    return 0
