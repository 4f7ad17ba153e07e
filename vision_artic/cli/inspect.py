"""`vision-artic inspect REC.rrd [--json] [--tracks OUT.csv]`: what a saved recording holds."""

from __future__ import annotations

import argparse
import json


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "inspect", help="what a saved recording (.rrd) holds: timelines, entities, tracks, "
                        "the model",
        description="Read a rerun recording written by vision-artic without a viewer: "
                    "recording id, timelines and their ranges, entities with their "
                    "archetypes and row counts, the marker tracks and the model summary.")
    p.add_argument("recording", metavar="REC.rrd", help="the recording to read")
    p.add_argument("--json", action="store_true",
                   help="print the summary as JSON on stdout (for machines)")
    p.add_argument("--tracks", metavar="OUT.csv", default=None,
                   help="also export the marker tracks to a tracks CSV (the contract's "
                        "format, exact values)")


def run(args: argparse.Namespace) -> int:
    from vision_artic.recording.isolated import inspect_recording
    from vision_artic.report import recording_text

    summary, rows = inspect_recording(args.recording, args.tracks)
    if args.tracks:
        summary["tracks_exported"] = {"path": str(args.tracks), "rows": rows}
    if args.json:
        print(json.dumps(summary, indent=2, sort_keys=False))
    else:
        print(recording_text(summary))
        if args.tracks:
            print(f"wrote {summary['tracks_exported']['rows']} track rows to {args.tracks}")
    return 0
