"""``vision-artic print``: markers and boards to print at true scale (PDF or PNG)."""

from __future__ import annotations

import argparse

from vision_artic.errors import VisionArticError


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    subparsers.add_parser("print", help="markers and boards to print at true scale (PDF or PNG)")


def run(args: argparse.Namespace) -> int:
    raise VisionArticError("print: not available yet")
