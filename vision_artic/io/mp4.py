"""MP4 files of rendered frames: H.264 through PyAV, mp4v through OpenCV, read back.

H.264 is written ``yuv420p`` with a keyframe every ``gop`` frames and no B-frames, so
that presentation order is decoding order (rerun's video asset maps frame references
one to one); one encoder thread makes the file byte-identical from run to run on the
same PyAV/x264 build. OpenCV's headless wheel cannot write H.264, and the ``mp4v``
(MPEG-4 Part 2) it writes is what many cameras produce, hence :func:`write_video`'s
second codec.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from fractions import Fraction
from pathlib import Path

import numpy as np

from vision_artic.core.encoding import DEFAULT_CRF, DEFAULT_GOP
from vision_artic.errors import VisionArticError
from vision_artic.io.atomic import atomic_path

#: Codecs of :func:`write_video`.
CODECS = ("h264", "mp4v")


class VideoWriter:
    """Write BGR frames to an H.264 MP4, atomically (the file appears on :meth:`close`).

    PyAV is imported here, on the first writer, not with the module.

    Parameters
    ----------
    path : path-like
        Output ``.mp4``.
    width, height : int
        Frame size in pixels (even numbers: yuv420p).
    fps : float
        Frame rate; frame ``i`` gets the timestamp ``i / fps`` seconds.
    crf : int
        x264 constant rate factor (lower: better quality, bigger file).
    gop : int
        Keyframe interval, frames.
    preset : str
        x264 preset.
    threads : int
        Encoder threads; 1 gives byte-identical files from run to run.
    """

    def __init__(self, path: str | os.PathLike, width: int, height: int, fps: float,
                 crf: int = DEFAULT_CRF, gop: int = DEFAULT_GOP, preset: str = "medium",
                 threads: int = 1) -> None:
        if width % 2 or height % 2:
            raise VisionArticError(f"{path}: H.264 yuv420p needs an even frame size, got "
                                   f"{width}x{height}")
        import av  # PyAV: only needed when writing

        self.path = Path(path)
        self.width, self.height = int(width), int(height)
        self._ctx = atomic_path(self.path, suffix=".mp4")
        tmp = self._ctx.__enter__()
        self._container = av.open(str(tmp), mode="w", format="mp4")
        rate = Fraction(fps).limit_denominator(1001)
        self._stream = self._container.add_stream("libx264", rate=rate)
        self._stream.width, self._stream.height = self.width, self.height
        self._stream.pix_fmt = "yuv420p"
        self._stream.time_base = 1 / rate
        self._stream.codec_context.time_base = 1 / rate
        self._stream.thread_count = int(threads)
        self._stream.options = {"crf": str(int(crf)), "g": str(int(gop)), "bf": "0",
                                "preset": preset, "threads": str(int(threads)),
                                "keyint_min": str(int(gop))}
        self._n = 0
        self._closed = False

    def write(self, frame_bgr: np.ndarray) -> None:
        """Append one frame (height, width, 3) uint8 BGR."""
        f = np.ascontiguousarray(frame_bgr, dtype=np.uint8)
        if f.shape != (self.height, self.width, 3):
            raise ValueError(f"frame of shape {f.shape}, expected "
                             f"({self.height}, {self.width}, 3)")
        import av

        vf = av.VideoFrame.from_ndarray(f, format="bgr24")
        vf.pts = self._n
        for packet in self._stream.encode(vf):
            self._container.mux(packet)
        self._n += 1

    def close(self) -> None:
        """Flush the encoder and move the file into place."""
        if self._closed:
            return
        self._closed = True
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()
        self._ctx.__exit__(None, None, None)

    def abort(self) -> None:
        """Discard the partial file."""
        if self._closed:
            return
        self._closed = True
        try:
            self._container.close()
        finally:
            exc = RuntimeError("video writing aborted")
            self._ctx.__exit__(RuntimeError, exc, None)   # removes the temporary file

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def write_video(path: str | os.PathLike, frames: Iterable[np.ndarray], fps: float,
                codec: str = "h264", crf: int = DEFAULT_CRF) -> Path:
    """Encode ``frames`` ((height, width, 3) uint8 BGR each, at least one) to ``path``.

    ``codec`` is one of :data:`CODECS`: ``"h264"`` through :class:`VideoWriter` at
    ``crf``, or ``"mp4v"`` through ``cv2.VideoWriter`` (``crf`` unused).
    """
    path = Path(path)
    frames = list(frames)
    if codec not in CODECS:
        raise VisionArticError(f"{path}: unknown codec {codec!r}; use one of "
                               f"{', '.join(CODECS)}")
    if not frames:
        raise VisionArticError(f"{path}: no frames to write")
    height, width = frames[0].shape[:2]
    if codec == "mp4v":
        import cv2

        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps,
                                 (width, height))
        if not writer.isOpened():
            raise VisionArticError(f"{path}: OpenCV cannot write mp4v here")
        for f in frames:
            writer.write(f)
        writer.release()
        return path
    with VideoWriter(path, width, height, fps, crf=crf) as writer:
        for f in frames:
            writer.write(f)
    return path


def read_video_frames(path: str | os.PathLike) -> list[np.ndarray]:
    """All frames of a video as BGR uint8 arrays, decoded by OpenCV (for tests/tools)."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise VisionArticError(f"{path}: cannot open video")
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    cap.release()
    return frames
