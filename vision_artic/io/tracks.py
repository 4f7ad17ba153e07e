"""The tracks CSV of the contract: one row per marker per frame in which it was seen.

Columns ``frame,time,marker,tx,ty,tz,qx,qy,qz,qw`` first (the quaternion columns may be
absent for position-only tracks), any further numeric columns after them. Poses are of
the marker in some fixed frame (the camera's for the tracker): ``fixed_T_marker``.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vision_artic.errors import VisionArticError
from vision_artic.geometry import from_pq
from vision_artic.io.atomic import atomic_path

BASE_COLUMNS = ["frame", "time", "marker", "tx", "ty", "tz"]
QUAT_COLUMNS = ["qx", "qy", "qz", "qw"]
CORNER_COLUMNS = [f"c{i}{a}" for i in range(4) for a in "xy"]
#: Largest accepted deviation of a quaternion's norm from 1 before it is an error.
QUAT_NORM_TOLERANCE = 1e-3


@dataclass
class Tracks:
    """Marker observations in long form (one entry per marker per frame).

    Attributes
    ----------
    frame : ndarray of shape (n,), int64
        0-based frame index.
    time : ndarray of shape (n,), float64
        Seconds from the start of the video.
    marker : ndarray of shape (n,), int64
        Marker id.
    position : ndarray of shape (n, 3), float64
        Marker origin in the fixed frame, metres.
    quat_xyzw : ndarray of shape (n, 4) or None
        Marker orientation in the fixed frame; None for position-only tracks.
    extra : dict of str to ndarray of shape (n,)
        Further columns (corners in pixels, ``reproj_err``, ``ambiguity``, ``visible``...).
    source : str
        Where the tracks came from (a file name), used in error messages.
    """

    frame: np.ndarray
    time: np.ndarray
    marker: np.ndarray
    position: np.ndarray
    quat_xyzw: np.ndarray | None
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    source: str = "<tracks>"

    def __post_init__(self) -> None:
        self.frame = np.asarray(self.frame, dtype=np.int64).reshape(-1)
        self.time = np.asarray(self.time, dtype=np.float64).reshape(-1)
        self.marker = np.asarray(self.marker, dtype=np.int64).reshape(-1)
        self.position = np.asarray(self.position, dtype=np.float64).reshape(-1, 3)
        if self.quat_xyzw is not None:
            self.quat_xyzw = np.asarray(self.quat_xyzw, dtype=np.float64).reshape(-1, 4)
        n = len(self.frame)
        for name, arr in [("time", self.time), ("marker", self.marker),
                          ("position", self.position)]:
            if len(arr) != n:
                raise VisionArticError(f"{self.source}: {name} has {len(arr)} rows, frame {n}")
        self.extra = {k: np.asarray(v).reshape(-1) for k, v in self.extra.items()}

    def __len__(self) -> int:
        return len(self.frame)

    @property
    def position_only(self) -> bool:
        """True when the tracks hold no orientation."""
        return self.quat_xyzw is None

    @property
    def markers(self) -> list[int]:
        """Sorted unique marker ids."""
        return sorted(int(m) for m in np.unique(self.marker))

    @property
    def n_frames(self) -> int:
        """Number of frames spanned (last frame index + 1), 0 when empty."""
        return int(self.frame.max()) + 1 if len(self.frame) else 0

    def matrices(self) -> np.ndarray:
        """Poses ``fixed_T_marker`` of every row, (n, 4, 4); identity rotation if position-only."""
        return from_pq(self.position, self.quat_xyzw)

    def select(self, mask: np.ndarray) -> Tracks:
        """Rows where ``mask`` (bool (n,) or index array) holds."""
        return Tracks(
            frame=self.frame[mask], time=self.time[mask], marker=self.marker[mask],
            position=self.position[mask],
            quat_xyzw=None if self.quat_xyzw is None else self.quat_xyzw[mask],
            extra={k: v[mask] for k, v in self.extra.items()}, source=self.source,
        )

    def of_marker(self, marker_id: int) -> Tracks:
        """Rows of one marker, sorted by frame."""
        idx = np.flatnonzero(self.marker == marker_id)
        return self.select(idx[np.argsort(self.frame[idx], kind="stable")])

    def marker_poses(self, marker_id: int) -> tuple[np.ndarray, np.ndarray]:
        """Frames (k,) and poses ``fixed_T_marker`` (k, 4, 4) of one marker."""
        t = self.of_marker(marker_id)
        return t.frame, t.matrices()

    def sorted(self) -> Tracks:
        """Rows ordered by (frame, marker)."""
        return self.select(np.lexsort((self.marker, self.frame)))

    @staticmethod
    def concatenate(parts: list[Tracks], source: str = "<tracks>") -> Tracks:
        """Join several Tracks with the same columns."""
        if not parts:
            return empty_tracks(source=source)
        keys = list(parts[0].extra)
        return Tracks(
            frame=np.concatenate([p.frame for p in parts]),
            time=np.concatenate([p.time for p in parts]),
            marker=np.concatenate([p.marker for p in parts]),
            position=np.concatenate([p.position for p in parts]),
            quat_xyzw=None if parts[0].quat_xyzw is None
            else np.concatenate([p.quat_xyzw for p in parts]),
            extra={k: np.concatenate([p.extra[k] for p in parts]) for k in keys},
            source=source,
        )


def empty_tracks(position_only: bool = False, source: str = "<tracks>",
                 extra_columns: list[str] | None = None) -> Tracks:
    """A Tracks with no rows."""
    return Tracks(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros((0, 3)),
                  None if position_only else np.zeros((0, 4)),
                  {k: np.zeros(0) for k in (extra_columns or [])}, source=source)


def _fmt(x: float) -> str:
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    return repr(float(x)) if math.isfinite(x) else "nan"


def write_tracks(path: str | os.PathLike, tracks: Tracks) -> None:
    """Write ``tracks`` as the contract's CSV, atomically, rows in (frame, marker) order."""
    t = tracks.sorted()
    header = BASE_COLUMNS + ([] if t.position_only else QUAT_COLUMNS) + list(t.extra)
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for i in range(len(t)):
            row = [str(int(t.frame[i])), f"{t.time[i]:.6f}", str(int(t.marker[i]))]
            row += [f"{v:.9g}" for v in t.position[i]]
            if not t.position_only:
                row += [f"{v:.9g}" for v in t.quat_xyzw[i]]
            for k in t.extra:
                v = t.extra[k][i]
                if isinstance(v, (bool, np.bool_)):
                    row.append(str(int(v)))
                elif isinstance(v, (int, np.integer)):
                    row.append(str(int(v)))
                else:
                    row.append(f"{float(v):.9g}")
            w.writerow(row)


def read_tracks(path: str | os.PathLike, position_only: bool = False) -> Tracks:
    """Read and validate a tracks CSV.

    Raises :class:`VisionArticError` naming the file and the row or column for: a
    missing or unreadable file, missing columns, non-numeric values, NaN or infinite
    values in the pose columns, non-unit quaternions, duplicate (frame, marker) rows.
    With ``position_only`` the quaternion columns are ignored even when present.
    """
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise VisionArticError(f"{src}: tracks file not found")
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        raise VisionArticError(f"{src}: cannot read tracks file ({exc})") from None
    if not rows:
        raise VisionArticError(f"{src}: empty tracks file (no header)")
    header = [h.strip() for h in rows[0]]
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
    has_quat = len(present_q) == 4 and not position_only
    col = {name: i for i, name in enumerate(header)}
    data = rows[1:]
    n = len(data)
    values = np.full((n, len(header)), np.nan)
    for r, row in enumerate(data):
        line = r + 2  # 1-based, after the header
        if len(row) != len(header):
            raise VisionArticError(
                f"{src}: row {line} has {len(row)} fields, the header has {len(header)}")
        for c, field_text in enumerate(row):
            try:
                values[r, c] = float(field_text)
            except ValueError:
                raise VisionArticError(
                    f"{src}: row {line}, column {header[c]}: not a number: {field_text!r}"
                ) from None
    pose_cols = BASE_COLUMNS + (QUAT_COLUMNS if has_quat else [])
    for name in pose_cols:
        bad = np.flatnonzero(~np.isfinite(values[:, col[name]]))
        if len(bad):
            raise VisionArticError(
                f"{src}: row {bad[0] + 2}, column {name}: NaN or infinite value "
                f"({len(bad)} such rows); drop those rows or fill them")
    for name in ("frame", "marker"):
        v = values[:, col[name]]
        bad = np.flatnonzero(v != np.round(v))
        if len(bad):
            raise VisionArticError(f"{src}: row {bad[0] + 2}, column {name}: not an integer")
    frame = values[:, col["frame"]].astype(np.int64)
    marker = values[:, col["marker"]].astype(np.int64)
    if n:
        if frame.min() < 0:
            r = int(np.argmin(frame))
            raise VisionArticError(f"{src}: row {r + 2}, column frame: negative frame index")
        key = frame * (int(marker.max() - marker.min()) + 1) + (marker - marker.min())
        _, first, counts = np.unique(key, return_index=True, return_counts=True)
        if np.any(counts > 1):
            dup_key = np.flatnonzero(counts > 1)[0]
            rows_dup = np.flatnonzero(key == key[first[dup_key]])
            raise VisionArticError(
                f"{src}: rows {rows_dup[0] + 2} and {rows_dup[1] + 2}: duplicate "
                f"(frame {frame[rows_dup[0]]}, marker {marker[rows_dup[0]]})")
    quat = None
    if has_quat:
        quat = values[:, [col[c] for c in QUAT_COLUMNS]]
        norms = np.linalg.norm(quat, axis=1)
        bad = np.flatnonzero(np.abs(norms - 1.0) > QUAT_NORM_TOLERANCE)
        if len(bad):
            raise VisionArticError(
                f"{src}: row {bad[0] + 2}: quaternion (qx,qy,qz,qw) has norm "
                f"{norms[bad[0]]:.4g}, not 1 ({len(bad)} such rows)")
        quat = quat / norms[:, None]
    known = set(BASE_COLUMNS) | set(QUAT_COLUMNS)
    extra = {h: values[:, i] for i, h in enumerate(header) if h not in known}
    return Tracks(frame=frame, time=values[:, col["time"]], marker=marker,
                  position=values[:, [col[c] for c in ("tx", "ty", "tz")]],
                  quat_xyzw=quat, extra=extra, source=src)
