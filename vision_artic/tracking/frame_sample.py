"""A bounded sample of a long video's tracked rows, for what must hold its rows at once
(grouping and learning in ``process``): memory stays flat in the video's length.

The frames are cut into chunks of :data:`CHUNK_FRAMES` consecutive frames. While the
video has at most :data:`MAX_FRAMES` frames every chunk is kept (so every row: the
sample is the whole video); beyond, every second chunk, then every fourth, and so on:
the sample stays spread over the whole video (the whole range of motion), and each kept
chunk keeps its consecutive frames (the frame-to-frame noise, still stretches and
autocorrelation that grouping and the error bars measure).
"""

from __future__ import annotations

import numpy as np

from vision_artic.core.tracks import Tracks

#: Most frames a sample spans (10 minutes at 15 fps, 5 at 30): the learner fits at most
#: a few hundred observations a link in any case.
MAX_FRAMES = 9000
#: Consecutive frames kept or dropped together.
CHUNK_FRAMES = 300


class FrameSample:
    """Rows of whole chunks of ``chunk_frames`` frames (default :data:`CHUNK_FRAMES`), at
    most ``max_frames`` frames' worth (default :data:`MAX_FRAMES`); batches of rows come
    in frame order (:meth:`add`)."""

    def __init__(self, max_frames: int | None = None, chunk_frames: int | None = None
                 ) -> None:
        self.chunk_frames = int(chunk_frames or CHUNK_FRAMES)
        self.max_chunks = max(int(max_frames or MAX_FRAMES) // self.chunk_frames, 1)
        self.stride = 1  # chunks kept: those whose index is a multiple of it
        self.chunks: dict[int, list[Tracks]] = {}
        self.source = "<tracks>"
        self.n_frames = 0  # frames spanned by the rows seen

    def add(self, t: Tracks) -> None:
        """Take the rows of ``t`` that fall in a kept chunk."""
        self.source = str(t.source)
        if len(t) == 0:
            return
        self.n_frames = max(self.n_frames, int(t.frame.max()) + 1)
        chunk = t.frame // self.chunk_frames
        for c in np.unique(chunk).tolist():
            if c % self.stride == 0:
                self.chunks.setdefault(c, []).append(t.select(chunk == c))
        while len(self.chunks) > self.max_chunks:
            self.stride *= 2
            self.chunks = {c: v for c, v in self.chunks.items() if c % self.stride == 0}

    @property
    def thinned(self) -> bool:
        """Some chunks were dropped: the sample is not the whole video."""
        return self.stride > 1

    @property
    def n_frames_kept(self) -> int:
        """Frames spanned by the kept chunks."""
        return sum(min(self.chunk_frames, self.n_frames - c * self.chunk_frames)
                   for c in self.chunks)

    def tracks(self) -> Tracks:
        """The kept rows, in frame order (as they came)."""
        return Tracks.concatenate([b for c in sorted(self.chunks) for b in self.chunks[c]],
                                  source=self.source)
