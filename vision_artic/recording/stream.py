"""Opening a recording stream that saves atomically, and the recording's clock.

Everything is logged through an explicit ``rr.RecordingStream`` (never rerun's global
one), mostly with ``send_columns``, on the timelines of
:mod:`vision_artic.recording.schema`. The stream waits after each ``send_columns`` until
its data is in the file: rerun's file sink queues without bound, so a producer faster than
the writer would hold the recording in memory.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from typing import Any

import numpy as np
import rerun as rr

from vision_artic.io.rrd_file import flush_rrd, rrd_file_stream
from vision_artic.recording.blueprint import blueprint
from vision_artic.recording.schema import APP_ID, FRAME_TIMELINE, TIME_TIMELINE


class PacedRecordingStream(rr.RecordingStream):
    """An ``rr.RecordingStream`` whose ``send_columns`` returns once the data it sent has
    reached the sink (the file): memory holds one send at a time, not the recording."""

    def send_columns(self, *args: Any, **kwargs: Any) -> None:
        """``rr.RecordingStream.send_columns``, then a flush (bounded:
        :func:`~vision_artic.io.rrd_file.flush_rrd`)."""
        super().send_columns(*args, **kwargs)
        flush_rrd(self)


@contextlib.contextmanager
def open_recording(path: str | os.PathLike, *, recording_id: str | None = None,
                   has_camera: bool = True, has_model: bool = True,
                   scene_points: np.ndarray | None = None, cost_timeline: bool = True
                   ) -> Iterator[rr.RecordingStream]:
    """A recording stream saving to ``path`` atomically, blueprint included (a
    :class:`PacedRecordingStream`).

    Data goes to a temporary file beside ``path`` which replaces ``path`` only once the
    stream was flushed and closed without an exception. ``scene_points`` ((n, 3), camera
    frame, metres) aim the 3D view's eye (see :func:`vision_artic.recording.blueprint.scene_eye`);
    ``cost_timeline``: the blueprint plots the candidates' costs over time.
    """
    def make() -> rr.RecordingStream:
        rec = PacedRecordingStream(APP_ID, recording_id=recording_id)
        rec.set_log_time_enabled(False)
        rec.set_log_tick_enabled(False)
        return rec

    view = blueprint(has_camera=has_camera, has_model=has_model, scene_points=scene_points,
                     cost_timeline=cost_timeline)
    with rrd_file_stream(path, make, view) as rec:
        yield rec


class Clock:
    """Frame -> time (seconds) from known frame times; interpolated/extrapolated elsewhere.

    Parameters
    ----------
    frame_time : dict of int to float, optional
        Seconds of some frames (the tracks' ``time`` column by frame). Without any, the
        clock has no times and only the ``frame`` timeline is written.
    """

    def __init__(self, frame_time: dict[int, float] | None = None) -> None:
        ft = frame_time or {}
        self.frames = np.array(sorted(ft), dtype=np.int64)
        self.times = np.array([ft[int(f)] for f in self.frames], dtype=np.float64)

    @classmethod
    def of(cls, frames: np.ndarray, times: np.ndarray) -> Clock:
        """The clock of per-row ``frames`` (int) and ``times`` (seconds), e.g. a tracks
        file's columns (rows of one frame share its time), built from the arrays."""
        clock = cls()
        clock.frames, first = np.unique(np.asarray(frames, dtype=np.int64),
                                        return_index=True)
        clock.times = np.asarray(times, dtype=np.float64)[first]
        return clock

    def __call__(self, frames: np.ndarray) -> np.ndarray | None:
        """Seconds of ``frames`` (float array of their shape), or None without known times."""
        frames = np.asarray(frames, dtype=np.float64)
        if len(self.frames) == 0:
            return None
        if len(self.frames) == 1:
            return np.full(frames.shape, self.times[0])
        t = np.interp(frames, self.frames, self.times)
        dt = (self.times[-1] - self.times[0]) / (self.frames[-1] - self.frames[0])
        t = np.where(frames < self.frames[0], self.times[0] + (frames - self.frames[0]) * dt, t)
        t = np.where(frames > self.frames[-1],
                     self.times[-1] + (frames - self.frames[-1]) * dt, t)
        return t

    def indexes(self, frames: np.ndarray) -> list[rr.TimeColumn]:
        """The ``frame`` (and, with known times, ``time``) columns of ``frames``."""
        frames = np.asarray(frames, dtype=np.int64)
        out = [rr.TimeColumn(FRAME_TIMELINE, sequence=frames)]
        t = self(frames)
        if t is not None:
            out.append(rr.TimeColumn(TIME_TIMELINE, duration=t))
        return out

    def set(self, rec: rr.RecordingStream, frame: int) -> None:
        """Set ``rec``'s time to ``frame`` (and its time) for the ``log`` calls that follow."""
        rec.set_time(FRAME_TIMELINE, sequence=int(frame))
        t = self(np.array([frame]))
        if t is not None:
            rec.set_time(TIME_TIMELINE, duration=float(t[0]))


def gap_starts(frames: np.ndarray, n_frames: int) -> np.ndarray:
    """Frames right after each run of consecutive observed ``frames`` (where a Clear goes),
    below ``n_frames``."""
    if len(frames) == 0:
        return frames
    ends = frames[np.append(np.diff(frames) > 1, True)] + 1
    return ends[ends < n_frames]


def clear_in_gaps(rec: rr.RecordingStream, path: str, frames: np.ndarray, clock: Clock,
                  n_frames: int) -> None:
    """A non-recursive Clear of ``path`` in the first frame of each gap of ``frames``, so
    that an unseen pose does not linger."""
    clear_at(rec, path, gap_starts(frames, n_frames), clock)


def clear_at(rec: rr.RecordingStream, path: str, frames: np.ndarray, clock: Clock) -> None:
    """A non-recursive Clear of ``path`` in each of ``frames`` (none when empty)."""
    if len(frames):
        rec.send_columns(path, indexes=clock.indexes(frames),
                         columns=rr.Clear.columns(is_recursive=[False] * len(frames)))
