"""Read a recording in a child process, so that a damaged file cannot end the caller.

rerun's decoder aborts the whole process on some damaged ``.rrd`` files (a corrupt length
asks for an impossible allocation, which Rust answers with an abort that no ``try`` can
catch). :func:`inspect_recording` runs :func:`~vision_artic.recording.reader.
read_recording_summary` (and optionally :func:`~vision_artic.recording.reader.
export_tracks`) in a child of a fork server that has the reader imported, and turns a
child's death into :class:`~vision_artic.errors.VisionArticError` naming the file.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from vision_artic.errors import VisionArticError

_READER = "vision_artic.recording.reader"


class _Collect(logging.Handler):
    """Keeps the child's log records of warning level and above, to log in the parent."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.records: list[tuple[str, int, str]] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append((record.name, record.levelno, record.getMessage()))


def _read(path: str, tracks_out: str | None
          ) -> tuple[dict, int | None, list[tuple[str, int, str]]]:
    """The summary of ``path``, the number of track rows written to ``tracks_out`` and the
    warnings logged meanwhile (logger name, level, message)."""
    from vision_artic.recording.reader import export_tracks, read_recording_summary

    collect = _Collect()
    package = logging.getLogger("vision_artic")
    package.addHandler(collect)
    try:
        summary = read_recording_summary(path)
        rows = len(export_tracks(path, tracks_out)) if tracks_out is not None else None
    finally:
        package.removeHandler(collect)
    return summary, rows, collect.records


def inspect_recording(path: str | os.PathLike, tracks_out: str | os.PathLike | None = None
                      ) -> tuple[dict, int | None]:
    """What the recording at ``path`` holds (``read_recording_summary``'s dict) and, with
    ``tracks_out``, the number of marker-track rows exported there as a tracks CSV; read
    in a child process.

    Raises VisionArticError naming ``path`` for a file the reader refuses, and also for one
    that made the reader's process die."""
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload([_READER])
    out = None if tracks_out is None else os.fspath(tracks_out)
    with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
        try:
            summary, rows, records = pool.submit(_read, os.fspath(path), out).result()
        except BrokenProcessPool:
            raise VisionArticError(
                f"{path}: the recording cannot be read: its reader died on it (the file is "
                "probably truncated or corrupt)") from None
    for name, level, message in records:
        logging.getLogger(name).log(level, "%s", message)
    return summary, rows
