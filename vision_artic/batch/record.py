"""What makes a batch resumable: ``OUTDIR/<name>/batch.json``, written last (atomically)
when a video is done, holds its summary row, the video and the settings it was processed
with. A video is complete, and skipped by the next run, when its folder holds
``tracks.csv``, ``model.json``, ``recording.rrd`` and a ``batch.json`` of the same video
and settings (every file is written atomically, so one that exists is whole)."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

from vision_artic.batch.summary import SummaryRow
from vision_artic.io.atomic import write_text_atomic
from vision_artic.pipeline import ProcessConfig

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
    row.status = "done (cached)"
    return row
