"""A batch's per-video record file ``OUTDIR/<name>/batch.json`` (see
:mod:`vision_artic.batch.record`): written atomically, read back leniently."""

from __future__ import annotations

import json
import os
from pathlib import Path

from vision_artic.io.atomic import write_text_atomic

#: The record's file name in a video's output folder.
RECORD = "batch.json"


def write_record_file(folder: str | os.PathLike, record: dict) -> None:
    """Write ``folder/batch.json`` (atomically)."""
    write_text_atomic(Path(folder) / RECORD, json.dumps(record, indent=1))


def read_record_file(folder: str | os.PathLike) -> dict | None:
    """The record in ``folder``, or None when it is missing or unreadable (an earlier run
    killed before writing it)."""
    try:
        rec = json.loads((Path(folder) / RECORD).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) else None


def records_under(outdir: str | os.PathLike) -> list[tuple[str, dict]]:
    """(folder name, record) of every readable record one level below ``outdir``, in
    name order."""
    outdir = Path(outdir)
    if not outdir.is_dir():
        return []
    out = []
    for path in sorted(outdir.glob(f"*/{RECORD}")):
        rec = read_record_file(path.parent)
        if rec is not None:
            out.append((path.parent.name, rec))
    return out


def has_files(folder: str | os.PathLike, names: tuple[str, ...]) -> bool:
    """Whether ``folder`` holds every file of ``names``."""
    return all((Path(folder) / n).is_file() for n in names)
