"""What makes a batch resumable: ``OUTDIR/<name>/batch.json``, written last (atomically)
when a video is done, holds its summary row, the video and the settings it was processed
with. A video keeps the folder an earlier run gave it (so adding videos to a batch
renames none), and no new video takes a folder of an earlier one. A video is complete,
and skipped by the next run, when its folder holds ``tracks.csv``, ``model.json``,
``recording.rrd`` and a ``batch.json`` of the same video and settings (every file is
written atomically, so one that exists is whole)."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

from vision_artic.batch.inputs import BatchJob
from vision_artic.batch.summary import SummaryRow
from vision_artic.core.process_config import ProcessConfig
from vision_artic.io.atomic import write_text_atomic

#: The record's file name in a video's output folder.
RECORD = "batch.json"
#: The outputs of ``process`` a complete video has.
OUTPUTS = ("tracks.csv", "model.json", "recording.rrd")


def settings_of(config: ProcessConfig, calib: str) -> dict:
    """The settings a video's outputs depend on, JSON-ready: every field of ``config``
    but the progress bars, and the calibration file."""
    config = dataclasses.replace(config, progress=None,
                                 learn=dataclasses.replace(config.learn, progress=None))
    text = json.dumps(dataclasses.asdict(config), sort_keys=True, default=_jsonable)
    return {"calib": calib, "config": json.loads(text)}


def _jsonable(x: object) -> object:
    if isinstance(x, set | frozenset):
        return sorted(x)
    return repr(x)


def write_record(folder: str | os.PathLike, row: SummaryRow, settings: dict) -> None:
    """Write ``folder/batch.json`` for a finished video."""
    write_text_atomic(Path(folder) / RECORD, json.dumps(
        {"row": row.to_dict(), "settings": settings}, indent=1))


def cached_row(folder: str | os.PathLike, video: str, settings: dict) -> SummaryRow | None:
    """The row of a complete earlier run of ``video`` with ``settings`` into ``folder``
    (status ``done (cached)``), or None when it must be processed."""
    folder = Path(folder)
    if not all((folder / f).is_file() for f in (*OUTPUTS, RECORD)):
        return None
    try:
        rec = json.loads((folder / RECORD).read_text(encoding="utf-8"))
        row = SummaryRow.from_dict(rec["row"])
        same = rec["settings"] == settings and row.video == video
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not same or row.status != "done":
        return None
    row.status, row.name = "done (cached)", folder.name
    return row


def earlier_folders(outdir: str | os.PathLike) -> dict[str, str]:
    """The folder name under ``outdir`` of each video an earlier run recorded there."""
    out: dict[str, str] = {}
    outdir = Path(outdir)
    if not outdir.is_dir():
        return out
    for rec in sorted(outdir.glob(f"*/{RECORD}")):
        try:
            out.setdefault(str(json.loads(rec.read_text(encoding="utf-8"))["row"]["video"]),
                           rec.parent.name)
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return out


def keep_earlier_folders(jobs: list[BatchJob], outdir: str | os.PathLike) -> list[BatchJob]:
    """``jobs`` with the folder names earlier runs into ``outdir`` gave their videos; a new
    video whose name an earlier one holds gets ``-2``, ``-3``... instead."""
    earlier = earlier_folders(outdir)
    taken = set(earlier.values())
    out = []
    for job in jobs:
        name = earlier.get(job.video)
        if name is None:
            name, k = job.name, 1
            while name in taken:
                k += 1
                name = f"{job.name}-{k}"
            taken.add(name)
        out.append(dataclasses.replace(job, name=name))
    return out
