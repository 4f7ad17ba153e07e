"""The tracks CSV of the contract: one row per marker per frame in which it was seen.

Columns ``frame,time,marker,tx,ty,tz,qx,qy,qz,qw`` first (the quaternion columns may be
absent for position-only tracks), any further numeric columns after them. Poses are of
the marker in some fixed frame (the camera's for the tracker): ``fixed_T_marker``.

Lines starting with ``#`` are comments. One of them may name the bodies:
``# names: 0=door,1=frame`` (marker id ``=`` name; ``%``, ``,``, ``=`` and line breaks
in a name are percent-encoded). :func:`write_tracks` writes it as the first line when the
tracks have names (tracks converted from TUM files or ROS bags), :func:`read_tracks`
reads it into ``Tracks.names``.

Reading is tolerant of what real recordings hold (see :func:`clean_poses`): a row with
an empty or NaN pose value or a zero quaternion is a missing observation and is skipped,
other quaternions are normalised, each kind reported by one warning; ``strict=True``
refuses them instead.
"""

from __future__ import annotations

import contextlib
import csv
import logging
import os
from collections.abc import Sequence
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError
from vision_artic.io.atomic import atomic_path

logger = logging.getLogger(__name__)

BASE_COLUMNS = ["frame", "time", "marker", "tx", "ty", "tz"]
QUAT_COLUMNS = ["qx", "qy", "qz", "qw"]
#: The pose columns, in the order of :func:`clean_poses`' arrays.
POSE_COLUMNS = ["tx", "ty", "tz", *QUAT_COLUMNS]
#: Largest deviation of a quaternion's norm from 1 that is normalised without a warning
#: (and, with ``strict``, accepted at all).
QUAT_NORM_TOLERANCE = 1e-3
#: Quaternions with a norm below this are "zero": no orientation, a missing observation.
ZERO_QUAT_NORM = 1e-6
#: Largest magnitude of a position value, metres: beyond it a value is a broken export.
MAX_ABS_POSITION_M = 1e6
#: Largest magnitude of a frame index or marker id (integers exact in float64).
MAX_ABS_INDEX = 2 ** 53
#: Most data rows a tracks file may hold (4 markers at 30 fps for about 4.6 hours): the
#: reader stops there with a clear message rather than fill the memory.
MAX_TRACKS_ROWS = 2_000_000
#: The comment line that names the bodies.
NAMES_PREFIX = "# names:"


def clean_poses(position: np.ndarray, quat_xyzw: np.ndarray | None, labels: Sequence[str],
                *, source: str, strict: bool = False,
                columns: Sequence[str] = POSE_COLUMNS) -> tuple[np.ndarray, np.ndarray | None]:
    """Which pose rows are usable, and their quaternions normalised.

    A row with a NaN position or quaternion value, or a quaternion of norm below
    :data:`ZERO_QUAT_NORM`, is a missing observation: not kept. Any other quaternion is
    normalised. Each kind is logged as one warning naming its count and first row
    (quaternions off unit norm by at most :data:`QUAT_NORM_TOLERANCE` are normalised
    silently). With ``strict`` each kind is a :class:`VisionArticError` instead. An
    infinite value is always an error (a broken export, not a lost observation).

    Parameters
    ----------
    position : ndarray of shape (n, 3)
        Positions, metres.
    quat_xyzw : ndarray of shape (n, 4) or None
        Quaternions, scalar-last; None for position-only data.
    labels : sequence of str, length n
        Where each row is, for messages ("row 5", "line 7", "/door message 3").
    source : str
        The file, for messages.
    strict : bool
        Refuse missing observations and non-unit quaternions.
    columns : sequence of 7 str
        Names of the position and quaternion values, for messages.

    Returns
    -------
    keep : ndarray of shape (n,), bool
        Usable rows.
    quat_xyzw : ndarray of shape (n, 4) or None
        The quaternions, normalised on the kept rows.
    """
    values = position if quat_xyzw is None else np.hstack([position, quat_xyzw])
    for c in range(values.shape[1]):
        bad = np.flatnonzero(np.isinf(values[:, c]) if not strict
                             else ~np.isfinite(values[:, c]))
        if len(bad):
            what = "NaN or infinite value" if strict else "infinite value"
            raise VisionArticError(
                f"{source}: {labels[bad[0]]}, column {columns[c]}: {what} "
                f"({len(bad)} such rows); drop those rows or fill them")
    with np.errstate(invalid="ignore"):
        huge = np.flatnonzero((np.abs(position) > MAX_ABS_POSITION_M).any(axis=1))
    if len(huge):
        r = huge[0]
        c = int(np.argmax(np.abs(np.nan_to_num(position[r]))))
        raise VisionArticError(
            f"{source}: {labels[r]}, column {columns[c]}: {position[r, c]:.6g} m is not a "
            f"position (more than {MAX_ABS_POSITION_M:g} m; {len(huge)} such rows)")
    keep = ~np.isnan(values).any(axis=1)
    _report(source, labels, np.flatnonzero(~keep), "skipped {n} row(s) with empty or NaN "
            "pose values")
    if quat_xyzw is None:
        return keep, None
    q0 = np.nan_to_num(quat_xyzw)  # hypot: no overflow for huge components
    norms = np.hypot(np.hypot(q0[:, 0], q0[:, 1]), np.hypot(q0[:, 2], q0[:, 3]))
    zero = keep & (norms < ZERO_QUAT_NORM)
    off = keep & ~zero & (np.abs(norms - 1.0) > QUAT_NORM_TOLERANCE)
    if strict and (zero.any() or off.any()):
        bad = np.flatnonzero(zero | off)
        raise VisionArticError(
            f"{source}: {labels[bad[0]]}: quaternion ({','.join(columns[3:])}) has norm "
            f"{norms[bad[0]]:.4g}, not 1 ({len(bad)} such rows)")
    _report(source, labels, np.flatnonzero(zero), "skipped {n} row(s) with a zero quaternion")
    if off.any():
        lo, hi = f"{norms[off].min():.4g}", f"{norms[off].max():.4g}"
        _report(source, labels, np.flatnonzero(off),
                f"normalised {{n}} quaternion(s) of norm {lo if lo == hi else f'{lo} to {hi}'}")
    keep &= ~zero
    quat = quat_xyzw.copy()
    quat[keep] /= norms[keep, None]
    return keep, quat


def _report(source: str, labels: Sequence[str], rows: np.ndarray, what: str) -> None:
    if len(rows):
        logger.warning("%s: %s (first: %s)", source, what.format(n=len(rows)), labels[rows[0]])


def _encode_name(name: str) -> str:
    for ch, code in (("%", "%25"), (",", "%2C"), ("=", "%3D"), ("\n", "%0A"), ("\r", "%0D")):
        name = name.replace(ch, code)
    return name


def _parse_names(line: str, source: str, line_no: int) -> dict[int, str]:
    names = {}
    for item in line[len(NAMES_PREFIX):].strip().split(","):
        key, eq, name = item.partition("=")
        try:
            marker = int(key)
        except ValueError:
            marker = None
        if not eq or marker is None:
            raise VisionArticError(
                f"{source}: line {line_no}: malformed names comment {item!r}; expected "
                f"'{NAMES_PREFIX} 0=name,1=name'")
        names[marker] = unquote(name)
    return names


def write_tracks(path: str | os.PathLike, tracks: Tracks) -> None:
    """Write ``tracks`` as the contract's CSV, atomically, rows in (frame, marker) order.

    With ``tracks.names``, the first line is the ``# names: 0=door,1=frame`` comment.
    """
    order = np.lexsort((tracks.marker, tracks.frame))
    # sorted already (the tracker's): no copy of a long video's tracks
    t = tracks if np.array_equal(order, np.arange(len(order))) else tracks.select(order)
    del order
    with TracksWriter(path, list(t.extra), position_only=t.position_only,
                      names=t.names) as writer:
        writer.write(t)


class TracksWriter:
    """The contract's CSV written in batches of rows as they come (a long video's tracks
    are never all in memory), atomically: into a temporary file beside ``path``, renamed
    onto it by :meth:`commit` (or on leaving a ``with`` block without an exception; with
    one, or by :meth:`abort`, the temporary file is removed and ``path`` left as it was).
    The same bytes as :func:`write_tracks` of all the batches at once, when the batches
    come in (frame, marker) order.

    Parameters
    ----------
    path : path-like
        The tracks file.
    extra_columns : list of str
        Columns after the pose, in this order.
    position_only : bool
        No quaternion columns.
    names : dict of int to str, optional
        Body names for the ``# names:`` comment.
    """

    def __init__(self, path: str | os.PathLike, extra_columns: list[str], *,
                 position_only: bool = False, names: dict[int, str] | None = None) -> None:
        self.path = Path(path)
        self.extra_columns = list(extra_columns)
        self.position_only = position_only
        self.rows = 0
        self._stack = contextlib.ExitStack()
        tmp = self._stack.enter_context(atomic_path(self.path))
        try:
            self._fh = self._stack.enter_context(open(tmp, "w", newline="", encoding="utf-8"))
            if names:
                items = ",".join(f"{k}={_encode_name(v)}" for k, v in sorted(names.items()))
                self._fh.write(f"{NAMES_PREFIX} {items}\n")
            self._csv = csv.writer(self._fh)
            self._csv.writerow(BASE_COLUMNS + ([] if position_only else QUAT_COLUMNS)
                               + self.extra_columns)
        except BaseException as exc:  # an OSError of a full disk: OutputWriteError
            self._stack.__exit__(type(exc), exc, exc.__traceback__)
            raise

    def write(self, t: Tracks) -> None:
        """Append the rows of ``t`` (its columns those of the writer), in their order.

        Raises
        ------
        OutputWriteError
            The disk refused the write (the temporary file is removed then).
        """
        try:
            self._write(t)
        except OSError as exc:  # a full disk: OutputWriteError
            self._stack.__exit__(type(exc), exc, exc.__traceback__)
            raise

    def _write(self, t: Tracks) -> None:
        for i in range(len(t)):
            row = [str(int(t.frame[i])), f"{t.time[i]:.6f}", str(int(t.marker[i]))]
            row += [f"{v:.9g}" for v in t.position[i]]
            if not self.position_only:
                row += [f"{v:.9g}" for v in t.quat_xyzw[i]]
            for k in self.extra_columns:
                v = t.extra[k][i]
                if isinstance(v, (bool, np.bool_)):
                    row.append(str(int(v)))
                elif isinstance(v, (int, np.integer)):
                    row.append(str(int(v)))
                else:
                    row.append(f"{float(v):.9g}")
            self._csv.writerow(row)
        self.rows += len(t)

    def commit(self) -> None:
        """Finish the file: rename it onto ``path``."""
        self._stack.close()

    def abort(self) -> None:
        """Drop the file: ``path`` stays as it was."""
        self._stack.__exit__(VisionArticError, VisionArticError("aborted"), None)

    def __enter__(self) -> TracksWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self._stack.__exit__(exc_type, exc, tb)


class _RowLabels(Sequence):
    """``"row N"`` (N the file's line number) of each data row, made when asked for."""

    def __init__(self, line_nos: np.ndarray) -> None:
        self.line_nos = line_nos

    def __len__(self) -> int:
        return len(self.line_nos)

    def __getitem__(self, i):  # type: ignore[override]
        return f"row {int(self.line_nos[i])}"


def _read_rows(path: Path, strict: bool) -> tuple[dict[int, str], list[str], np.ndarray,
                                                  np.ndarray]:
    """Stream the file: (names, header, values (n, n_columns) with NaN for an empty pose
    value, line number of each row). At most :data:`MAX_TRACKS_ROWS` rows; memory stays
    within about the values' size, however large the file."""
    src = str(path)
    if not path.is_file():
        raise VisionArticError(f"{src}: tracks file not found")
    names: dict[int, str] = {}
    header: list[str] | None = None
    may_be_empty: set[int] = set()
    chunks: list[np.ndarray] = []
    nos: list[int] = []
    pending: list[list[str]] = []
    n_rows = 0

    def flush() -> None:
        if pending:
            chunks.append(_parse_chunk(pending, nos[len(nos) - len(pending):], header,
                                       may_be_empty, src))
            pending.clear()

    try:
        with open(path, encoding="utf-8") as fh:  # universal newlines, as splitlines
            for no, line in enumerate(fh, start=1):
                line = line.rstrip("\n")
                if line.startswith(NAMES_PREFIX):
                    names = _parse_names(line, src, no)
                    continue
                if not line.strip() or line.lstrip().startswith("#"):
                    continue
                row = next(csv.reader([line])) if '"' in line else line.split(",")
                if header is None:
                    header = _check_header([h.strip() for h in row], src)
                    if not strict:
                        may_be_empty = {i for i, h in enumerate(header) if h in POSE_COLUMNS}
                    continue
                if len(row) != len(header):
                    raise VisionArticError(
                        f"{src}: row {no} has {len(row)} fields, the header has {len(header)}")
                n_rows += 1
                if n_rows > MAX_TRACKS_ROWS:
                    raise VisionArticError(
                        f"{src}: more than {MAX_TRACKS_ROWS} rows, more than a tracks file may "
                        "hold (the reader's memory is bounded); split the recording, or keep "
                        "every n-th frame")
                pending.append(row)
                nos.append(no)
                if len(pending) >= _CHUNK_ROWS:
                    flush()
    except (OSError, UnicodeDecodeError) as exc:
        raise VisionArticError(f"{src}: cannot read tracks file ({exc})") from None
    if header is None:
        raise VisionArticError(f"{src}: empty tracks file (no header)")
    flush()
    values = np.concatenate(chunks) if chunks else np.empty((0, len(header)))
    return names, header, values, np.asarray(nos, dtype=np.int64)


#: Rows parsed at a time.
_CHUNK_ROWS = 65536


def _check_header(header: list[str], src: str) -> list[str]:
    missing = [c for c in BASE_COLUMNS if c not in header]
    if missing:
        raise VisionArticError(
            f"{src}: missing column(s) {', '.join(missing)}; the header must start with "
            f"frame,time,marker,tx,ty,tz[,qx,qy,qz,qw]")
    present_q = [c for c in QUAT_COLUMNS if c in header]
    if present_q and len(present_q) < 4:
        absent = [c for c in QUAT_COLUMNS if c not in header]
        raise VisionArticError(f"{src}: missing column(s) {', '.join(absent)} "
                               "(give all of qx,qy,qz,qw or none)")
    return header


def _parse_chunk(rows: list[list[str]], nos: list[int], header: list[str],
                 may_be_empty: set[int], src: str) -> np.ndarray:
    """(len(rows), len(header)) floats; field by field (for the message) when numpy's
    conversion of the whole chunk fails: NaN for an empty pose value, else the error."""
    try:
        return np.array(rows, dtype=np.float64)
    except ValueError:
        pass
    values = np.full((len(rows), len(header)), np.nan)
    for r, row in enumerate(rows):
        for c, field_text in enumerate(row):
            try:
                values[r, c] = float(field_text)
            except ValueError:
                if c in may_be_empty and not field_text.strip():
                    continue  # an empty pose value: a missing observation
                raise VisionArticError(
                    f"{src}: row {nos[r]}, column {header[c]}: not a number: {field_text!r}"
                ) from None
    return values


def read_tracks(path: str | os.PathLike, position_only: bool = False, *,
                strict: bool = False) -> Tracks:
    """Read and validate a tracks CSV.

    Rows with missing observations (an empty or NaN pose value, a zero quaternion) are
    skipped and other quaternions normalised, each kind reported by one warning (see
    :func:`clean_poses`). Raises :class:`VisionArticError` naming the file and the row
    or column for: a missing or unreadable file, missing columns, a row with the wrong
    number of fields, non-numeric values, infinite pose values, NaN in ``frame``,
    ``time`` or ``marker``, duplicate (frame, marker) rows, a file whose every row was
    skipped. With ``strict`` the skipped and normalised rows are errors too. With
    ``position_only`` the quaternion columns are ignored even when present. Row numbers
    are the file's line numbers.
    """
    path = Path(path)
    src = str(path)
    names, header, values, line_nos = _read_rows(path, strict)
    col = {name: i for i, name in enumerate(header)}
    present_q = [c for c in QUAT_COLUMNS if c in header]
    has_quat = len(present_q) == 4 and not position_only
    labels = _RowLabels(line_nos)
    n = len(values)
    for name in ("frame", "time", "marker"):
        bad = np.flatnonzero(~np.isfinite(values[:, col[name]]))
        if len(bad):
            raise VisionArticError(
                f"{src}: {labels[bad[0]]}, column {name}: NaN or infinite value "
                f"({len(bad)} such rows); drop those rows or fill them")
    for name in ("frame", "marker"):
        v = values[:, col[name]]
        bad = np.flatnonzero((v != np.round(v)) | (np.abs(v) > MAX_ABS_INDEX))
        if len(bad):
            raise VisionArticError(f"{src}: {labels[bad[0]]}, column {name}: not an integer "
                                   f"(or beyond {MAX_ABS_INDEX})")
    frame = values[:, col["frame"]].astype(np.int64)
    marker = values[:, col["marker"]].astype(np.int64)
    if n:
        if frame.min() < 0:
            r = int(np.argmin(frame))
            raise VisionArticError(f"{src}: {labels[r]}, column frame: negative frame index")
        order = np.lexsort((np.arange(n), marker, frame))  # stable: file order within a key
        same = np.flatnonzero((np.diff(frame[order]) == 0) & (np.diff(marker[order]) == 0))
        if len(same):
            a, b = order[same[0]], order[same[0] + 1]
            raise VisionArticError(
                f"{src}: rows {line_nos[a]} and {line_nos[b]}: "
                f"duplicate (frame {frame[a]}, marker {marker[a]})")
    position = values[:, [col[c] for c in ("tx", "ty", "tz")]]
    quat = values[:, [col[c] for c in QUAT_COLUMNS]] if has_quat else None
    keep, quat = clean_poses(position, quat, labels, source=src, strict=strict)
    if n and not keep.any():
        raise VisionArticError(f"{src}: no usable rows: all {n} rows are missing observations "
                               "(empty or NaN pose values, zero quaternions)")
    known = set(BASE_COLUMNS) | set(QUAT_COLUMNS)
    extra = {h: values[keep, i] for i, h in enumerate(header) if h not in known}
    return Tracks(frame=frame[keep], time=values[keep, col["time"]], marker=marker[keep],
                  position=position[keep], quat_xyzw=None if quat is None else quat[keep],
                  extra=extra, source=src, names=names)
