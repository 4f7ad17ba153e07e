"""Rows of a long video's tracks kept on disk, not in memory, until they are read back a
block at a time (the recording of ``track --rrd`` and ``process``).

The rows go, as they come, into an anonymous temporary file (removed when it is closed
or the process ends, however it ends) as fixed-size binary records: exact float64, no
text round trip.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator

import numpy as np

from vision_artic.core.track_blocks import BLOCK_ROWS, TrackBlocks, TrackSummary
from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError
from vision_artic.io.atomic import OutputWriteError


class TracksSpill(TrackBlocks):
    """Tracks written to a temporary file batch by batch (:meth:`append`, batches in
    (frame, marker) order with the same columns), read back by :meth:`blocks`.

    Parameters
    ----------
    directory : str or None
        Where the temporary file goes (None: the system's temporary folder).
    block_rows : int
        About how many rows a block read back holds (whole frames).
    """

    def __init__(self, directory: str | None = None, block_rows: int = BLOCK_ROWS) -> None:
        self.summary = TrackSummary()
        self.block_rows = block_rows
        self._directory = directory
        self._fh = None
        self._dtype: np.dtype | None = None
        self._extra: list[str] = []
        self.error: str | None = None  # why the rows could not be kept

    def _layout(self, t: Tracks) -> np.dtype:
        fields = [("frame", "<i8"), ("time", "<f8"), ("marker", "<i8"),
                  ("position", "<f8", (3,))]
        if not t.position_only:
            fields.append(("quat", "<f8", (4,)))
        self._extra = list(t.extra)
        fields += [(f"x{i}", "<f8") for i in range(len(self._extra))]
        return np.dtype(fields)

    def append(self, t: Tracks) -> None:
        """Write the rows of ``t``. A write the disk refuses does not stop the caller (its
        tracks file may still be written): the spill stops there, and :meth:`blocks`
        raises :class:`OutputWriteError` saying why."""
        if self._dtype is None:
            self._dtype = self._layout(t)
        elif list(t.extra) != self._extra or (t.position_only != self.summary.position_only
                                              and self.summary.n_rows):
            raise VisionArticError(f"{t.source}: rows with other columns than before")
        self.summary.add(t)
        if len(t) == 0 or self.error is not None:
            return
        rec = np.empty(len(t), self._dtype)
        rec["frame"], rec["time"], rec["marker"] = t.frame, t.time, t.marker
        rec["position"] = t.position
        if not t.position_only:
            rec["quat"] = t.quat_xyzw
        for i, k in enumerate(self._extra):
            rec[f"x{i}"] = t.extra[k]
        try:
            if self._fh is None:
                self._fh = tempfile.TemporaryFile(prefix="vision_artic_rows_",
                                                  dir=self._directory)
            self._fh.write(rec.tobytes())
        except OSError as exc:
            self.error = ("cannot keep the tracked rows for the recording in a temporary "
                          f"file ({exc.strerror or exc})")
            self.close()

    def blocks(self) -> Iterator[Tracks]:
        """The rows back, whole frames a block, as :class:`Tracks`.

        Raises
        ------
        OutputWriteError
            Writing them had failed (:meth:`append`).
        """
        if self.error is not None:
            raise OutputWriteError(self.error)
        if self._fh is None or self._dtype is None:
            return
        self._fh.flush()
        self._fh.seek(0)
        n, done = self.summary.n_rows, 0
        carry = np.empty(0, self._dtype)
        while done < n or len(carry):
            rec = np.empty(min(self.block_rows, n - done), self._dtype)
            got = self._fh.readinto(rec.view(np.uint8)) if len(rec) else 0
            if got != rec.nbytes:
                raise VisionArticError("the temporary file of the tracked rows was cut short")
            done += len(rec)
            rec = np.concatenate([carry, rec]) if len(carry) else rec
            carry = rec[:0]
            if done < n:  # the last frame's rows may go on in the next read
                last = int(np.searchsorted(rec["frame"], rec["frame"][-1], side="left"))
                rec, carry = rec[:last], rec[last:]
            if len(rec):
                yield self._tracks(rec)

    def _tracks(self, rec: np.ndarray) -> Tracks:
        s = self.summary
        return Tracks(frame=rec["frame"], time=rec["time"], marker=rec["marker"],
                      position=rec["position"],
                      quat_xyzw=None if s.position_only else rec["quat"],
                      extra={k: rec[f"x{i}"] for i, k in enumerate(self._extra)},
                      source=s.source, names=dict(s.names))

    def close(self) -> None:
        """Remove the temporary file."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> TracksSpill:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
