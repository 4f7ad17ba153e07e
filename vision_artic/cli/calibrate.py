"""`vision-artic calibrate` (not yet available)."""

from __future__ import annotations

import argparse

from vision_artic.errors import VisionArticError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="(not yet available)")
    p.add_argument("args", nargs="*", help=argparse.SUPPRESS)


def run(args: argparse.Namespace) -> int:
    raise VisionArticError("'calibrate' is not yet available in this version")
