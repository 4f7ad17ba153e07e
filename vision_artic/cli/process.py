"""`vision-artic process VIDEO --calib CALIB.yaml --dict NAME --marker-size M -o OUTDIR`.

Track, group markers into parts (super-markers), learn the kinematic model and write the
recording: ``OUTDIR/tracks.csv``, ``OUTDIR/model.json``, ``OUTDIR/recording.rrd``, each as
soon as its stage is done.
"""

from __future__ import annotations

import argparse
import sys

from vision_artic.errors import VisionArticError


def add_parser(sub: argparse._SubParsersAction) -> None:
    from vision_artic.cli.learn import (
        LearnHelpFormatter,
        add_learn_options,
        add_static_camera_option,
    )
    from vision_artic.cli.track import add_track_options

    p = sub.add_parser(
        "process", help="video to tracks, kinematic model and recording in one go",
        formatter_class=LearnHelpFormatter,
        description="Track the markers of a video, group markers that move rigidly "
                    "together into parts, learn the kinematic model and write a rerun "
                    "recording. Writes OUTDIR/tracks.csv, OUTDIR/model.json and "
                    "OUTDIR/recording.rrd, each as soon as its stage is done.")
    p.add_argument("input", metavar="VIDEO", help="video file, folder of images, or glob")
    p.add_argument("-o", "--outdir", metavar="OUTDIR", required=True, help="output folder")
    add_track_options(p)
    add_static_camera_option(p)
    add_learn_options(p)
    p.add_argument("--growth", metavar="F,F,...", default=None,
                   help="also learn on these fractions of the frames (e.g. "
                        "0.1,0.2,...,1) and show the model grow on the recording's timeline")
    p.add_argument("--rrd", metavar="REC.rrd", default=None,
                   help="write the recording here instead of OUTDIR/recording.rrd")
    p.add_argument("--no-recording", action="store_true", help="skip the recording")


def _fractions(text: str | None) -> tuple[float, ...]:
    if not text:
        return ()
    try:
        fr = tuple(float(t) for t in text.split(",") if t.strip())
    except ValueError:
        raise VisionArticError(f"--growth: cannot read {text!r}; write e.g. 0.25,0.5,1"
                               ) from None
    if not fr:
        raise VisionArticError(f"--growth: no fractions in {text!r}; write e.g. 0.25,0.5,1")
    return fr  # their range is checked by ProcessConfig.validate


def run(args: argparse.Namespace) -> int:
    from vision_artic.cli.learn import learn_config_from_args
    from vision_artic.cli.track import config_from_args
    from vision_artic.core.process_config import ProcessConfig
    from vision_artic.io.calibration import read_calibration
    from vision_artic.learning.uncertainty_text import print_uncertainty
    from vision_artic.pipeline import process_video
    from vision_artic.report import model_text

    config = ProcessConfig(track=config_from_args(args), learn=learn_config_from_args(args),
                           growth=_fractions(args.growth), static_camera=args.static_camera,
                           progress=args.progress)
    intrinsics = read_calibration(args.calib)
    res = process_video(args.input, intrinsics, args.outdir, config,
                        write_recording=not args.no_recording, rrd_path=args.rrd)
    print(model_text(res.model))
    print_uncertainty(res.model)
    stages = ", ".join(f"{k} {v:.1f} s" for k, v in res.timings.items())
    rec = "" if args.no_recording else f", {res.rrd_path}"
    print(f"wrote {res.outdir / 'tracks.csv'}, {res.outdir / 'model.json'}{rec} ({stages})",
          file=sys.stderr)
    return 0
