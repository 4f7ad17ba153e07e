"""Tracks handed on a block at a time: what a writer of a long video's tracks needs up
front (markers, the frames' times, a sample of positions) and the rows, whole frames per
block in (frame, marker) order, so that nothing downstream holds them all at once.

:class:`TrackSummary` gathers the up-front part from batches of rows as they come;
:func:`tracks_in_blocks` serves tracks already in memory the same way (a disk-backed
source is :class:`vision_artic.io.tracks_spill.TracksSpill`).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from vision_artic.core.tracks import Tracks

#: Rows per block (whole frames: a block may hold more, by the rows of its last frame).
BLOCK_ROWS = 4096
#: Most positions kept as the sample of the scene (the 3D view's eye).
SCENE_SAMPLE = 4096


class TrackSummary:
    """What is known of tracks without their rows: marker ids, each frame's time, the
    column layout and an evenly thinned sample of the positions. Fed with batches of rows
    in (frame, marker) order (:meth:`add`); 16 bytes a frame."""

    def __init__(self) -> None:
        self.markers: set[int] = set()
        self.n_rows = 0
        self.source = "<tracks>"
        self.names: dict[int, str] = {}
        self.position_only = False
        self.extra_columns: list[str] = []
        self._frames: list[np.ndarray] = []
        self._times: list[np.ndarray] = []
        self._sample = np.empty((0, 3))
        self._stride = 1
        self._last_frame = -1

    def add(self, t: Tracks) -> None:
        """Take note of the rows of ``t`` (later frames than any before, or the same)."""
        if self.n_rows == 0:
            self.source, self.position_only = str(t.source), t.position_only
            self.extra_columns = list(t.extra)
        self.names.update(t.names)
        if len(t) == 0:
            return
        self.markers.update(int(m) for m in np.unique(t.marker))
        f, first = np.unique(t.frame, return_index=True)
        if f[0] == self._last_frame:  # a frame split over batches
            f, first = f[1:], first[1:]
        if len(f):
            self._frames.append(f)
            self._times.append(t.time[first])
            self._last_frame = int(f[-1])
        rows = np.arange(self.n_rows, self.n_rows + len(t))
        self._sample = np.vstack([self._sample, t.position[rows % self._stride == 0]])
        while len(self._sample) > SCENE_SAMPLE:  # thin evenly: every other one kept
            self._sample, self._stride = self._sample[::2], 2 * self._stride
        self.n_rows += len(t)
        if len(self._frames) > 64:  # few arrays, not one a batch
            self._frames = [np.concatenate(self._frames)]
            self._times = [np.concatenate(self._times)]

    @property
    def frames(self) -> np.ndarray:
        """Frames with rows, increasing (int64)."""
        return np.concatenate(self._frames) if self._frames else np.empty(0, np.int64)

    @property
    def times(self) -> np.ndarray:
        """Seconds of :attr:`frames`."""
        return np.concatenate(self._times) if self._times else np.empty(0)

    @property
    def n_frames(self) -> int:
        """Frames spanned (last frame index + 1), 0 without rows."""
        return self._last_frame + 1

    @property
    def scene_points(self) -> np.ndarray:
        """At most :data:`SCENE_SAMPLE` of the positions, evenly spaced, (k, 3) metres."""
        return self._sample


class TrackBlocks:
    """Tracks to be read a block at a time: :attr:`summary` up front, :meth:`blocks` the
    rows. Subclasses say where the rows are."""

    summary: TrackSummary

    def blocks(self) -> Iterator[Tracks]:
        """Consecutive blocks of whole frames (about :data:`BLOCK_ROWS` rows each), rows in
        (frame, marker) order, together all rows once."""
        raise NotImplementedError

    def __len__(self) -> int:
        return self.summary.n_rows


class _InMemory(TrackBlocks):
    def __init__(self, tracks: Tracks, block_rows: int) -> None:
        order = np.lexsort((tracks.marker, tracks.frame))
        self.tracks = tracks if np.array_equal(order, np.arange(len(order))) \
            else tracks.select(order)
        self.block_rows = block_rows
        self.summary = TrackSummary()
        self.summary.add(self.tracks)

    def blocks(self) -> Iterator[Tracks]:
        yield from (self.tracks.select(s) for s in frame_blocks(self.tracks.frame,
                                                                self.block_rows))


def frame_blocks(frame: np.ndarray, block_rows: int = BLOCK_ROWS) -> list[slice]:
    """Slices of rows (``frame`` non-decreasing) of about ``block_rows`` rows each, cut
    only between frames."""
    n = len(frame)
    cuts = [0]
    while cuts[-1] < n:
        at = min(cuts[-1] + block_rows, n)
        if at < n:  # to the end of that row's frame
            at = int(np.searchsorted(frame, frame[at - 1], side="right"))
        cuts.append(at)
    return [slice(a, b) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]


def tracks_in_blocks(tracks: Tracks, block_rows: int = BLOCK_ROWS) -> TrackBlocks:
    """``tracks`` (in memory) as :class:`TrackBlocks` (sorted by (frame, marker) first)."""
    return _InMemory(tracks, block_rows)
