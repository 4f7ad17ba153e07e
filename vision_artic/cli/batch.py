"""``vision-artic batch``: process many videos on Dask."""

from __future__ import annotations

import argparse

from vision_artic.errors import VisionArticError


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    subparsers.add_parser("batch", help="process many videos on Dask")


def run(args: argparse.Namespace) -> int:
    raise VisionArticError("batch: not available yet")
