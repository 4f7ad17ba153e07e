"""``vision-artic live``: live camera tracking."""

from __future__ import annotations

import argparse

from vision_artic.errors import VisionArticError


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    subparsers.add_parser("live", help="track a camera or stream live, re-learn as you watch")


def run(args: argparse.Namespace) -> int:
    raise VisionArticError("live: not available yet")
