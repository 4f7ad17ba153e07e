"""`vision-artic evaluate MODEL.json INPUT... [--json]`: per-link prediction errors."""

from __future__ import annotations

import argparse
import json

from vision_artic.cli.convert import add_source_options, read_sources_from_args
from vision_artic.errors import VisionArticError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate", help="how well a model explains a recording (per-link errors)",
        description="Per link of MODEL.json: the frames of the recording (a tracks CSV, or "
                    "TUM files and ROS bags, read as learn reads them) where parent and "
                    "child are seen, and the mean position (m) and orientation (rad) error "
                    "of each observation at its most likely latent value. A part without "
                    "markers (camera, from --static-camera) is the recording's fixed frame.")
    p.add_argument("model", metavar="MODEL.json", help="model file written by learn")
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="one tracks CSV, or TUM files and ROS bags")
    p.add_argument("--json", action="store_true",
                   help='print {"links": [{"parent", "child", "n", "position_error", '
                        '"orientation_error"}, ...]} (metres, radians)')
    p.add_argument("--position-only", action="store_true", help="ignore orientations")
    add_source_options(p)


def run(args: argparse.Namespace) -> int:
    from vision_artic.io.model_file import read_model
    from vision_artic.learning.evaluate import evaluate_tracks
    from vision_artic.learning.uncertainty_text import print_error_bar_check
    from vision_artic.report import evaluation_table

    model = read_model(args.model)
    tracks = read_sources_from_args(args, args.inputs, position_only=args.position_only)
    from vision_artic.checks import millimetre_problem

    if problem := millimetre_problem(tracks):
        raise VisionArticError(problem)
    rows = evaluate_tracks(model, tracks)
    if args.json:
        print(json.dumps({"links": [r.to_dict() for r in rows]}, indent=1))
    else:
        print(evaluation_table(rows, model))
        print_error_bar_check(rows)
    return 0
