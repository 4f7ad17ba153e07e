"""`vision-artic batch INPUTS... -o OUTDIR --calib C --dict D --marker-size M [--workers N]
[--scheduler ADDRESS] [--static-camera]`: ``process`` on many videos with Dask.

Writes ``OUTDIR/<name>/{tracks.csv,model.json,recording.rrd,batch.json}`` per video and
``OUTDIR/summary.csv`` / ``summary.md``; exit 2 when any video had bad input.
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
        "batch", help="process many videos on Dask (a LocalCluster or a cluster)",
        formatter_class=LearnHelpFormatter,
        description="Run `process` on every video of INPUTS, one video per Dask worker. "
                    "Each video's tracks.csv, model.json and recording.rrd go to "
                    "OUTDIR/<its stem>/ (parent folders are prefixed to tell equal stems "
                    "apart); OUTDIR/summary.csv (video,status,parts,links,types,dof,frames,"
                    "seconds,error) and OUTDIR/summary.md are rewritten as each video "
                    "finishes. A video whose outputs are complete from an earlier run with "
                    "the same settings is skipped (status 'done (cached)'). A bad video does "
                    "not stop the others; exit status 2 if any input was bad, 1 if a video "
                    "failed otherwise (an internal error, or its worker died every time), "
                    "else 0.")
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="video files; folders (their videos, or one image sequence); quoted "
                        "globs; list files (.txt, .lst, .list: one video per line, optionally "
                        "followed by calib=C marker-size=M marker-sizes=ID=M,... dict=D; "
                        "paths relative to the list file, # comments)")
    p.add_argument("-o", "--outdir", metavar="OUTDIR", required=True, help="output folder")
    add_track_options(p)
    add_static_camera_option(p)
    add_learn_options(p)
    d = p.add_argument_group("dask")
    d.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of the local cluster, one thread each (default: one "
                        "per CPU, at most one per video)")
    d.add_argument("--scheduler", metavar="ADDRESS",
                   help="a running Dask scheduler (e.g. tcp://host:8786) instead of a local "
                        "cluster; its workers must see INPUTS and OUTDIR at the same paths")
    d.add_argument("--memory-limit", default="auto", metavar="BYTES",
                   help="memory per local worker, e.g. 4GB (default auto: the machine's memory "
                        "shared out); a worker above it is restarted and its video re-run")


def _memory_limit(text: str) -> str | int:
    if text == "auto":
        return text
    from dask.utils import parse_bytes

    try:
        n = parse_bytes(text)
    except ValueError:
        n = 0
    if n <= 0:
        raise VisionArticError(f"--memory-limit: cannot read {text!r}; write e.g. 4GB or auto")
    return n


def run(args: argparse.Namespace) -> int:
    from vision_artic.batch import collect_jobs, run_batch
    from vision_artic.batch.summary import summary_markdown
    from vision_artic.cli.learn import learn_config_from_args
    from vision_artic.cli.track import config_from_args
    from vision_artic.core.process_config import ProcessConfig
    from vision_artic.io.calibration import read_calibration

    if args.workers is not None and args.workers < 1:
        raise VisionArticError(f"--workers must be at least 1, got {args.workers}")
    memory_limit = _memory_limit(args.memory_limit)
    config = ProcessConfig(track=config_from_args(args), learn=learn_config_from_args(args),
                           static_camera=args.static_camera)
    config.validate()
    read_calibration(args.calib)  # a bad default calibration stops the batch before it starts
    jobs = collect_jobs(args.inputs)
    rows = run_batch(jobs, args.outdir, config, args.calib, workers=args.workers,
                     scheduler=args.scheduler, memory_limit=memory_limit,
                     progress=args.progress)
    print(summary_markdown(rows, args.outdir), end="")
    print(f"wrote {args.outdir}/summary.csv, {args.outdir}/summary.md", file=sys.stderr)
    bad = [r for r in rows if r.status == "error"]
    failed = [r for r in rows if r.status == "failed"]
    if bad or failed:
        first = (bad or failed)[0]
        what = "had bad input" if bad else "failed"
        print(f"vision-artic batch: error: {len(bad or failed)} of {len(rows)} videos {what} "
              f"(see {args.outdir}/summary.csv); first: {first.error}", file=sys.stderr)
    return 2 if bad else 1 if failed else 0
