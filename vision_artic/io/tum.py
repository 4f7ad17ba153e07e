"""TUM trajectory files: ``timestamp tx ty tz qx qy qz qw``, one rigid body per file.

The format of the TUM RGB-D benchmark, written by evo and most SLAM and motion-capture
tools: one pose per line, fields separated by spaces (commas and tabs also accepted),
``timestamp`` in seconds, the pose ``fixed_T_body`` in metres with a scalar-last
quaternion; lines starting with ``#`` and blank lines are comments. Several files are
several bodies of one recording, matched by timestamp (:func:`match_bodies`).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from vision_artic.core.tracks import BodySeries, Tracks, match_bodies
from vision_artic.errors import VisionArticError
from vision_artic.io.tracks import MAX_TRACKS_ROWS, clean_poses

#: Field names of a TUM line, for messages.
TUM_COLUMNS = ["timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw"]
_SEPARATORS = re.compile(r"[\s,]+")


def looks_like_tum(path: str | os.PathLike) -> bool:
    """True when the first non-comment line of ``path`` is 8 numbers (a TUM pose line)."""
    try:
        with open(path, encoding="utf-8") as fh:
            for line in fh:
                if line.strip() and not line.lstrip().startswith("#"):
                    fields = _SEPARATORS.split(line.strip())
                    return len(fields) == 8 and all(_is_number(f) for f in fields)
    except (OSError, UnicodeDecodeError):
        return False
    return False


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _lines(path: Path, src: str) -> Iterator[tuple[int, str]]:
    """(line number, line) of the file, streamed; VisionArticError if unreadable."""
    try:
        with open(path, encoding="utf-8") as fh:
            yield from enumerate(fh, start=1)
    except (OSError, UnicodeDecodeError) as exc:
        raise VisionArticError(f"{src}: cannot read TUM trajectory file ({exc})") from None


def read_tum_body(path: str | os.PathLike, *, strict: bool = False) -> BodySeries:
    """One TUM file as a body named after the file's stem.

    Lines with NaN pose values or a zero quaternion are skipped and other quaternions
    normalised, with one warning per kind (:func:`clean_poses`; ``strict`` refuses them).
    Raises :class:`VisionArticError` naming the file and line for: a missing or
    unreadable file, a line without 8 fields, text where a number belongs, a NaN or
    repeated timestamp, a file with no usable pose.
    """
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise VisionArticError(f"{src}: TUM trajectory file not found")
    rows, labels = [], []
    for no, line in _lines(path, src):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = _SEPARATORS.split(line)
        if len(fields) != 8:
            raise VisionArticError(
                f"{src}: line {no} has {len(fields)} fields; a TUM trajectory line is "
                "'timestamp tx ty tz qx qy qz qw'")
        try:
            rows.append([float(f) for f in fields])
        except ValueError:
            bad = next(i for i, f in enumerate(fields) if not _is_number(f))
            raise VisionArticError(f"{src}: line {no}, {TUM_COLUMNS[bad]}: not a number: "
                                   f"{fields[bad]!r}") from None
        labels.append(f"line {no}")
        if len(rows) > MAX_TRACKS_ROWS:
            raise VisionArticError(
                f"{src}: more than {MAX_TRACKS_ROWS} poses, more than a trajectory file may "
                "hold (the reader's memory is bounded); split it, or keep every n-th pose")
    if not rows:
        raise VisionArticError(f"{src}: no poses (a TUM file has lines "
                               "'timestamp tx ty tz qx qy qz qw')")
    values = np.asarray(rows)
    t = values[:, 0]
    bad = np.flatnonzero(~np.isfinite(t))
    if len(bad):
        raise VisionArticError(f"{src}: {labels[bad[0]]}, timestamp: not a finite number")
    order = np.argsort(t, kind="stable")
    repeated = np.flatnonzero(np.diff(t[order]) == 0)
    if len(repeated):
        a, b = sorted(order[repeated[0]:repeated[0] + 2])
        raise VisionArticError(f"{src}: {labels[a]} and {labels[b]}: the same timestamp "
                               f"{t[a]!r}")
    keep, quat = clean_poses(values[:, 1:4], values[:, 4:8], labels, source=src, strict=strict,
                             columns=TUM_COLUMNS[1:])
    if not keep.any():
        raise VisionArticError(f"{src}: no usable poses: all {len(t)} lines are missing "
                               "observations (NaN values, zero quaternions)")
    keep = order[keep[order]]
    return BodySeries(name=path.stem, time=t[keep], position=values[keep, 1:4],
                      quat_xyzw=quat[keep])


def read_tum(paths: list[str | os.PathLike], *, strict: bool = False,
             tolerance_s: float | None = None, position_only: bool = False) -> Tracks:
    """Several TUM files as one Tracks: file ``i`` is marker ``i``, named by its stem.

    Bodies are matched by timestamp (:func:`match_bodies`: frames are the union of the
    timestamps, observations within ``tolerance_s`` seconds share a frame; default half
    the fastest file's median sampling interval). ``time`` is in seconds from the
    earliest timestamp.
    """
    bodies = [read_tum_body(p, strict=strict) for p in paths]
    source = ", ".join(str(p) for p in paths)
    return match_bodies(bodies, tolerance_s=tolerance_s, source=source,
                        position_only=position_only)
