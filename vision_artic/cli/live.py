"""``vision-artic live SOURCE --calib C --dict D --marker-size M [-o OUTDIR] [--realtime]
[--update-every S] [--connect URL | --serve-web] [--static-camera]
[--stop-when-confident] [--target-axis-deg DEG] [--target-position-mm MM]``.

Track a camera, a stream or a video file as its frames arrive, re-learn the model every
S seconds in the background, stream everything to a rerun viewer; on Ctrl-C or at the
end of the input write ``OUTDIR/tracks.csv``, ``model.json``, ``video.mp4`` and
``recording.rrd``.
"""

from __future__ import annotations

import argparse
import math
import sys

from vision_artic.errors import VisionArticError

#: Output folder when -o is not given.
DEFAULT_OUTDIR = "out/live"


def add_parser(sub: argparse._SubParsersAction) -> None:
    from vision_artic.cli.learn import (
        LearnHelpFormatter,
        add_learn_options,
        add_static_camera_option,
    )
    from vision_artic.cli.track import add_track_options

    p = sub.add_parser(
        "live", help="track a camera or stream live, re-learn as you watch",
        formatter_class=LearnHelpFormatter,
        description="Track the markers of a camera, a stream or a video file as the frames "
                    "arrive (frames the run is too slow for are dropped and counted), "
                    "re-learn the kinematic model every --update-every seconds in the "
                    "background, announce changes of structure or joint type, and stream "
                    "it all to a rerun viewer. Ctrl-C or the end of the input writes "
                    "OUTDIR/tracks.csv, model.json, video.mp4 (the tracked frames) and "
                    "recording.rrd, as process does; a lost camera or stream exits 2 "
                    "after writing them.")
    p.add_argument("input", metavar="SOURCE",
                   help="camera index (0), stream URL OpenCV opens (rtsp://, http://) or "
                        "video file")
    p.add_argument("-o", "--outdir", metavar="OUTDIR", default=DEFAULT_OUTDIR,
                   help=f"output folder (default {DEFAULT_OUTDIR})")
    add_track_options(p)
    add_static_camera_option(p)
    p.add_argument("--realtime", action="store_true",
                   help="pace a video file at its frame rate, like a camera (frames the run "
                        "is too slow for are dropped)")
    p.add_argument("--update-every", type=float, default=2.0, metavar="S",
                   help="seconds between re-learns on the poses so far (default 2)")
    p.add_argument("--stall-timeout", type=float, default=5.0, metavar="S",
                   help="a source that delivers no frame for S seconds is lost: the outputs "
                        "are written and the run exits 2 (default 5)")
    g = p.add_argument_group("when you have filmed enough")
    g.add_argument("--target-axis-deg", type=float, default=None, metavar="DEG",
                   help="95%% error bar a link's axis (and a rigid link's orientation) must "
                        "reach to be confident (default 1.5, what a robot grasping a door's "
                        "handle needs)")
    g.add_argument("--target-position-mm", type=float, default=None, metavar="MM",
                   help="95%% error bar of a hinge line, ball centre or position (default 10)")
    g.add_argument("--stop-when-confident", action="store_true",
                   help="end by itself (writing the outputs) once every link of a live model "
                        "is within the targets")
    v = p.add_mutually_exclusive_group()
    v.add_argument("--connect", metavar="URL",
                   help="stream to a running viewer's gRPC URL, e.g. "
                        "rerun+http://127.0.0.1:9876/proxy")
    v.add_argument("--serve-web", action="store_true",
                   help="serve rerun's web viewer on localhost (its address is printed)")
    v.add_argument("--no-viewer", action="store_true",
                   help="no live viewer, only the files (default: spawn a viewer when a "
                        "display exists)")
    add_learn_options(p)


def run(args: argparse.Namespace) -> int:
    from vision_artic.cli.learn import learn_config_from_args
    from vision_artic.cli.track import config_from_args
    from vision_artic.core.process_config import LiveConfig
    from vision_artic.io.calibration import read_calibration
    from vision_artic.learning.uncertainty_text import print_uncertainty
    from vision_artic.live import run_live
    from vision_artic.report import model_text

    viewer = ("connect" if args.connect else "serve-web" if args.serve_web
              else "none" if args.no_viewer else "auto")
    if not args.update_every > 0:
        raise VisionArticError(f"--update-every must be a positive number of seconds, "
                               f"got {args.update_every:g}")
    if not (math.isfinite(args.stall_timeout) and args.stall_timeout > 0):
        raise VisionArticError(f"--stall-timeout must be a positive number of seconds, "
                               f"got {args.stall_timeout:g}")
    from vision_artic.core.process_config import ProcessConfig, Targets

    targets = Targets()
    for name, opt in (("axis_deg", "--target-axis-deg"), ("position_mm", "--target-position-mm")):
        v = getattr(args, f"target_{name}")
        if v is not None:
            if not (math.isfinite(v) and v > 0):
                raise VisionArticError(f"{opt} must be a positive number, got {v:g}")
            setattr(targets, name, v)
    process = ProcessConfig(track=config_from_args(args), learn=learn_config_from_args(args),
                            static_camera=args.static_camera, progress=args.progress)
    config = LiveConfig(process, update_every_s=args.update_every, realtime=args.realtime,
                        viewer=viewer, connect_url=args.connect,
                        stall_timeout_s=args.stall_timeout, targets=targets,
                        stop_when_confident=args.stop_when_confident)
    intrinsics = read_calibration(args.calib)
    res = run_live(args.input, intrinsics, args.outdir, config)
    print(model_text(res.model))
    print_uncertainty(res.model)
    for v in res.guidance:
        print(f"live: {v.line()}", file=sys.stderr)
    st = res.stats
    print(f"live: {st.frames_tracked} frames tracked, {st.frames_dropped} dropped, "
          f"{len(res.growth)} live models ({res.stopped}); wrote {res.outdir / 'tracks.csv'}, "
          f"{res.outdir / 'model.json'}, {res.outdir / 'video.mp4'}, {res.rrd_path}",
          file=sys.stderr)
    return 0
