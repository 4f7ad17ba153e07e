"""``vision-artic export``: a model as URDF."""

from __future__ import annotations

import argparse

from vision_artic.errors import VisionArticError


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    subparsers.add_parser("export", help="a model as URDF")


def run(args: argparse.Namespace) -> int:
    raise VisionArticError("export: not available yet")
