"""The frames a live run tracked, kept as an H.264 MP4 (the recording's video).

A camera's frames exist nowhere else, so each tracked frame is encoded as it comes, in
a background thread (PyAV, libx264 ``ultrafast``: the cheapest encoding that rerun
plays), frame ``k`` at the time the tracker gave it. The file is written atomically: it
is encoded beside its path under a hidden name and renamed onto it on
:meth:`CaptureWriter.close`.
"""

from __future__ import annotations

import contextlib
import os
import queue
import threading
from fractions import Fraction
from pathlib import Path

import numpy as np

from vision_artic.io.atomic import ensure_dir

#: Time base of the capture's timestamps, seconds per tick (90 kHz).
TIME_BASE = Fraction(1, 90_000)
#: x264 quality and speed of the capture.
CRF = 23
PRESET = "ultrafast"
#: Frames waiting for the encoder at most (the tracker waits beyond that).
QUEUE_FRAMES = 8


def _even(bgr: np.ndarray) -> np.ndarray:
    """Pad an odd width or height by one pixel (4:2:0 needs even sizes)."""
    h, w = bgr.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return bgr
    return np.pad(bgr, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")


class CaptureWriter:
    """Encode BGR frames to an H.264 MP4 in a background thread.

    Parameters
    ----------
    path : path-like
        The ``.mp4`` to write (atomically, on :meth:`close`).
    width, height : int
        Frame size, pixels.
    fps : float
        Nominal frame rate, frames per second (the encoder's rate control; each frame's
        timestamp is its own time).
    """

    def __init__(self, path: str | os.PathLike, width: int, height: int, fps: float) -> None:
        import av

        self.path = Path(path)
        self.n_frames = 0
        ensure_dir(self.path.parent)
        self._tmp = self.path.with_name(f".{self.path.stem}.{os.getpid()}.part.mp4")
        self._container = av.open(str(self._tmp), "w", format="mp4")
        rate = Fraction(fps).limit_denominator(1000)
        stream = self._container.add_stream("libx264", rate=rate)
        stream.width, stream.height = width + width % 2, height + height % 2
        stream.pix_fmt = "yuv420p"
        stream.time_base = TIME_BASE
        stream.codec_context.time_base = TIME_BASE
        stream.options = {"crf": str(CRF), "preset": PRESET, "bf": "0"}
        stream.thread_count = 1
        self._stream = stream
        self._last_pts = -1
        self._queue: queue.Queue = queue.Queue(maxsize=QUEUE_FRAMES)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="live-capture", daemon=True)
        self._thread.start()

    def write(self, image: np.ndarray, time_s: float) -> None:
        """Queue one BGR frame shown at ``time_s`` seconds (waits while the queue is full)."""
        self._queue.put((image, time_s))
        self.n_frames += 1

    def _run(self) -> None:
        import av

        try:
            while (item := self._queue.get()) is not None:
                image, time_s = item
                frame = av.VideoFrame.from_ndarray(_even(image), format="bgr24")
                # timestamps strictly increase, whatever the source's clock did
                pts = max(int(round(time_s / TIME_BASE)), self._last_pts + 1)
                self._last_pts = frame.pts = pts
                frame.time_base = TIME_BASE
                self._container.mux(self._stream.encode(frame))
            self._container.mux(self._stream.encode())
        except BaseException as exc:  # reported by close()
            self._error = exc

    def close(self) -> Path | None:
        """Finish the file; returns its path, or None when no frame was written (then no
        file is left)."""
        from vision_artic.io.atomic import WRITE_ERRNOS, OutputWriteError

        self._queue.put(None)
        self._thread.join()
        try:
            self._container.close()
            if self._error is not None:
                raise self._error
            if self.n_frames:
                os.replace(self._tmp, self.path)
                return self.path
        except OSError as exc:  # PyAV's errno errors (ENOSPC...) are OSErrors
            if exc.errno in WRITE_ERRNOS:
                raise OutputWriteError(f"{self.path}: cannot write it: {exc.strerror or exc}"
                                       ) from None
            raise
        finally:
            with contextlib.suppress(FileNotFoundError):
                self._tmp.unlink()
        return None
