"""Live frame sources: a camera, a stream URL OpenCV opens, or a video file, read in a
background thread into a one-frame slot.

The slot never queues: a camera (or a file paced at its frame rate, ``realtime``)
overwrites a frame the consumer has not taken yet and counts it as dropped, so a slow
consumer sees the newest frame, never a backlog. A file read without pacing hands over
every frame (the reader waits for the consumer), as ``process`` reads it.

The end of a file is the end of the run; a camera or stream that stops delivering, or a
file that ends before the frame count of its header, is *lost*: :class:`SourceLost`
after the frames read before it. So is any source that delivers no frame for
``stall_timeout_s`` seconds (a read from an unplugged device or a dead connection may
block rather than fail); one that delivers again sooner goes on.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from vision_artic.core.process_config import STALL_TIMEOUT_S
from vision_artic.errors import VisionArticError
from vision_artic.io import quiet_opencv

log = logging.getLogger(__name__)
quiet_opencv()  # a damaged video is our one line, not OpenCV's or FFmpeg's

#: Frame rate assumed when a camera or stream announces none, frames per second.
DEFAULT_FPS = 30.0
#: Kinds of source (see :func:`source_kind`).
KINDS = ("camera", "stream", "file")


class SourceLost(VisionArticError):
    """The camera or stream stopped delivering frames (or a file ended early)."""


@dataclass(frozen=True)
class LiveFrame:
    """One frame as the reader got it.

    Attributes
    ----------
    index : int
        0-based index of the frame among those the source delivered (dropped ones
        included).
    time_s : float
        Seconds since the source's start: ``index / fps`` for a file, the arrival time
        after the first frame's for a camera or stream.
    arrival : float
        ``time.perf_counter()`` when the frame was read (for a paced file: when it was
        due), seconds.
    image : ndarray of shape (H, W, 3)
        BGR uint8.
    """

    index: int
    time_s: float
    arrival: float
    image: np.ndarray


def source_kind(spec: str) -> str:
    """``"camera"`` for a device index (``0``), ``"stream"`` for a URL (``rtsp://...``,
    ``http://...``), ``"file"`` otherwise."""
    if spec.strip().isdigit():
        return "camera"
    if "://" in spec:
        return "stream"
    return "file"


class LiveSource:
    """A camera, stream or video file read by a background thread into a one-frame slot.

    Parameters
    ----------
    spec : str
        A camera index (``"0"``), a URL OpenCV opens, or a video file.
    realtime : bool
        Pace a file at its frame rate, dropping frames the consumer is too slow for, as
        a camera does (cameras and streams are paced by themselves).
    stall_timeout_s : float
        Seconds without a frame handed over after which :meth:`get` raises
        :class:`SourceLost`.

    Raises
    ------
    VisionArticError
        The file does not exist, OpenCV cannot open the source, or ``stall_timeout_s``
        is not a positive number.
    """

    def __init__(self, spec: str, *, realtime: bool = False,
                 stall_timeout_s: float = STALL_TIMEOUT_S) -> None:
        if not (np.isfinite(stall_timeout_s) and stall_timeout_s > 0):
            raise VisionArticError(f"stall timeout must be a positive number of seconds, "
                                   f"got {stall_timeout_s!r}")
        self.stall_timeout_s = float(stall_timeout_s)
        self.spec = spec
        self.kind = source_kind(spec)
        if self.kind == "file" and not Path(spec).is_file():
            raise VisionArticError(f"{spec}: video file not found (SOURCE is a camera index, "
                                   "a stream URL or a video file)")
        target: int | str = int(spec) if self.kind == "camera" else spec
        self._cap = cv2.VideoCapture(target)
        if not self._cap.isOpened():
            self._cap.release()
            raise VisionArticError(f"{spec}: cannot open the {self.kind}")
        fps = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self.fps = fps if np.isfinite(fps) and fps > 0 else DEFAULT_FPS
        n = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        self.n_frames: int | None = n if self.kind == "file" and n > 0 else None
        self.width = int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        self.height = int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        #: Drop unconsumed frames (camera, stream, paced file) rather than wait.
        self.drops = self.kind != "file" or realtime
        self.realtime = realtime
        self.frames_read = 0
        self.frames_dropped = 0
        self._slot: LiveFrame | None = None
        self._done = False
        self._error: VisionArticError | None = None
        self._stop = threading.Event()
        self._cond = threading.Condition()
        self._last_arrival = time.perf_counter()
        self._thread = threading.Thread(target=self._run, name="live-source", daemon=True)

    def start(self) -> LiveSource:
        """Start reading; returns self."""
        self._last_arrival = time.perf_counter()
        self._thread.start()
        return self

    def _run(self) -> None:
        t_start = time.perf_counter()
        t_first: float | None = None
        try:
            while not self._stop.is_set():
                ok, image = self._cap.read()
                if not ok or image is None:
                    self._ended()
                    return
                i = self.frames_read
                if self.kind == "file":
                    t = i / self.fps
                    if self.realtime:  # due at its time after the start
                        delay = t_start + t - time.perf_counter()
                        if delay > 0 and self._stop.wait(delay):
                            return
                    arrival = time.perf_counter()
                else:
                    arrival = time.perf_counter()
                    t_first = arrival if t_first is None else t_first
                    t = arrival - t_first
                self.frames_read += 1
                self._last_arrival = arrival
                self._publish(LiveFrame(i, t, arrival, image))
        finally:
            with self._cond:
                self._done = True
                self._cond.notify_all()

    def _ended(self) -> None:
        """The source delivered no more frames: the end of a file, else lost."""
        n = self.frames_read
        if self.kind == "file" and (self.n_frames is None or n >= self.n_frames) and n > 0:
            return
        what = (f"the video ended after {n} of {self.n_frames} frames (truncated or corrupt)"
                if self.kind == "file" else f"the {self.kind} stopped delivering frames "
                                            f"after {n}")
        self._error = SourceLost(f"{self.spec}: {what}")

    def _publish(self, frame: LiveFrame) -> None:
        with self._cond:
            if self._slot is not None:
                if self.drops:
                    self.frames_dropped += 1
                else:
                    while self._slot is not None and not self._stop.is_set():
                        self._cond.wait(0.1)
            self._slot = frame
            self._last_arrival = time.perf_counter()  # handed over: the source delivers
            self._cond.notify_all()

    def get(self, timeout: float = 0.1) -> LiveFrame | None:
        """The newest frame not taken yet, waiting up to ``timeout`` seconds for one.

        Returns None when no frame came in time (see :attr:`finished`).

        Raises
        ------
        SourceLost
            Once the frames read before the loss are taken; also when no frame came for
            ``stall_timeout_s`` seconds.
        """
        with self._cond:
            if self._slot is None and not self._done:
                self._cond.wait(timeout)
            frame, self._slot = self._slot, None
            self._cond.notify_all()
            if frame is None and self._done and self._error is not None:
                raise self._error
            stalled = time.perf_counter() - self._last_arrival
            if frame is None and not self._done and stalled > self.stall_timeout_s:
                raise SourceLost(f"{self.spec}: the {self.kind} delivered no frame for "
                                 f"{stalled:.1f} s, more than --stall-timeout "
                                 f"{self.stall_timeout_s:g} (after {self.frames_read} frames)")
            return frame

    @property
    def pending(self) -> bool:
        """A newer frame waits in the slot (the consumer is behind)."""
        with self._cond:
            return self._slot is not None

    @property
    def finished(self) -> bool:
        """The reader stopped and every frame it read was taken."""
        with self._cond:
            return self._done and self._slot is None

    def stop(self) -> None:
        """Stop the reader and release the device or file."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
        if not self._thread.is_alive():  # a read blocked on a dead device keeps it
            self._cap.release()
