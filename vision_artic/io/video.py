"""Frame sources: a video file, a folder of images or a glob of images, streamed.

:func:`open_frames` inspects the input and returns a :class:`FrameSource`; iterating
it yields ``(frame_index, time_s, image_bgr)`` one frame at a time, so memory stays
flat however long the video. Images come in name order. Problems are
:class:`VisionArticError` naming the file: a missing input, a file OpenCV cannot open,
an unreadable image, or a video that ends before the frame count in its header (a
truncated or corrupt file), the last one raised only after the frames before it were
yielded.

Video frames are decoded one or two frames ahead in a background thread (OpenCV
releases the GIL while decoding), so decoding overlaps the caller's work on the
previous frame; memory stays bounded by the prefetch depth.
"""

from __future__ import annotations

import contextlib
import glob
import logging
import os
import queue
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from vision_artic.errors import VisionArticError
from vision_artic.io import quiet_opencv

log = logging.getLogger(__name__)
quiet_opencv()  # a damaged video is our one line, not OpenCV's or FFmpeg's

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm")
#: Frame rate assumed for image sequences, frames per second.
DEFAULT_IMAGE_FPS = 30.0


@dataclass
class FrameSource:
    """A stream of frames.

    Attributes
    ----------
    path : str
        The input as given (file, folder or glob pattern).
    kind : str
        "video" or "images".
    fps : float
        Frames per second (``time_s = frame_index / fps``).
    n_frames : int or None
        Number of frames announced (the video header or the image count).
    width, height : int or None
        Frame size in pixels (None until known for an empty input).
    files : list of str
        The image files, in order (empty for a video).
    prefetch : int
        Frames decoded ahead in a background thread (0: decode in the caller's thread).
    gray : bool
        Yield grey (h, w) uint8 frames instead of BGR (h, w, 3), converted in the reading
        thread while the decoded frame is in cache (``track_video`` needs no colour).
    step : int
        Yield every ``step``-th frame only (indices 0, step, 2 step, ...); the frames
        between are grabbed without being converted (a video) or not read (images).
    """

    path: str
    kind: str
    fps: float
    n_frames: int | None
    width: int | None = None
    height: int | None = None
    files: list[str] = field(default_factory=list)
    prefetch: int = 2
    step: int = 1
    gray: bool = False

    def __len__(self) -> int:
        return int(self.n_frames or 0)

    def __iter__(self) -> Iterator[tuple[int, float, np.ndarray]]:
        make = self._iter_video if self.kind == "video" else self._iter_images
        if self.prefetch > 0:
            yield from _prefetched(make, self.prefetch)
        else:
            yield from make()

    def _iter_images(self) -> Iterator[tuple[int, float, np.ndarray]]:
        for i in range(0, len(self.files), max(int(self.step), 1)):
            yield i, i / self.fps, self._converted(_read_image(self.files[i]))

    def _converted(self, frame: np.ndarray) -> np.ndarray:
        return cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if self.gray else frame

    def _iter_video(self) -> Iterator[tuple[int, float, np.ndarray]]:
        cap = cv2.VideoCapture(self.path)
        if not cap.isOpened():
            raise VisionArticError(f"{self.path}: cannot open the video")
        i = 0
        try:
            step = max(int(self.step), 1)
            while True:
                if i % step:
                    if not cap.grab():
                        break
                    i += 1
                    continue
                ok, frame = cap.read()
                if not ok or frame is None:
                    break
                yield i, i / self.fps, self._converted(frame)
                i += 1
        finally:
            cap.release()
        if self.n_frames is not None and i < self.n_frames:
            raise VisionArticError(
                f"{self.path}: video truncated or corrupt: decoding stopped after {i} of "
                f"{self.n_frames} frames")
        if i == 0:
            raise VisionArticError(
                f"{self.path}: the video holds no decodable frame; check the file or codec")


def _prefetched(make: Callable[[], Iterator], depth: int) -> Iterator:
    """Run the iterator ``make()`` in a background thread, ``depth`` items ahead.

    Items, the end, and any exception of the iterator reach the caller in order. When
    the caller stops early (break, Ctrl-C, an exception) the thread is told to stop and
    the iterator closed (releasing the video).
    """
    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(msg) -> bool:
        while not stop.is_set():
            try:
                q.put(msg, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def work() -> None:
        it = make()
        try:
            for item in it:
                if not put((0, item)):
                    return
            put((1, None))
        except BaseException as e:  # handed to the caller
            put((2, e))
        finally:
            it.close()

    thread = threading.Thread(target=work, name="frame-reader", daemon=True)
    thread.start()
    try:
        while True:
            kind, value = q.get()
            if kind == 0:
                yield value
            elif kind == 1:
                return
            else:
                raise value
    finally:
        stop.set()
        while True:  # unblock a pending put
            try:
                q.get_nowait()
            except queue.Empty:
                break
        thread.join(timeout=5.0)


def _read_image(f: str) -> np.ndarray:
    """The BGR image of file ``f``; a damaged one (libjpeg's or libpng's complaints) is
    decoded as far as it goes, with one warning in our words instead of theirs."""
    with _c_stderr_captured() as captured:
        img = cv2.imread(f, cv2.IMREAD_COLOR)
    if img is None:
        raise VisionArticError(f"{f}: cannot read the image (missing, corrupt or not an image)")
    if captured:
        log.warning("%s: damaged image, decoded as far as it goes (%s)", f, captured[0])
    return img


_STDERR_LOCK = threading.Lock()
#: What libjpeg and libpng print on a damaged image (one line each).
_DECODER_LINES = ("Corrupt JPEG data", "Premature end of JPEG", "Invalid SOS parameters",
                  "Unsupported marker", "libpng warning", "libpng error")


@contextlib.contextmanager
def _c_stderr_captured() -> Iterator[list[str]]:
    """Collect what C code writes on file descriptor 2 meanwhile: the image decoders'
    lines go into the yielded list, anything else (other threads' output) is written to
    the real stderr afterwards."""
    lines: list[str] = []
    with _STDERR_LOCK, tempfile.TemporaryFile() as tmp:
        try:
            sys.stderr.flush()
            saved = os.dup(2)
        except (OSError, ValueError):  # no usable stderr: nothing to protect
            yield lines
            return
        os.dup2(tmp.fileno(), 2)
        try:
            yield lines
        finally:
            with contextlib.suppress(OSError, ValueError):
                sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            other = []
            for line in tmp.read().decode("utf-8", "replace").splitlines(keepends=True):
                (lines if line.startswith(_DECODER_LINES) else other).append(line)
            if other:
                os.write(2, "".join(other).encode())
            lines[:] = [ln.strip() for ln in lines]


def _natural_files(paths: list[str]) -> list[str]:
    return sorted(p for p in paths if os.path.isfile(p)
                  and os.path.splitext(p)[1].lower() in IMAGE_EXTENSIONS)


def open_frames(source: str | os.PathLike, fps: float | None = None) -> FrameSource:
    """Open a video file, a folder of images or a glob pattern of images.

    Parameters
    ----------
    source : str or path
        A video file (anything OpenCV's FFmpeg back end decodes), a folder (its image
        files in name order) or a glob pattern such as ``"shots/*.png"``.
    fps : float or None
        Frame rate for images (default 30) or to override a video's header.

    Returns
    -------
    FrameSource
        Iterable of ``(frame_index, time_s, image_bgr)``.
    """
    src = str(source)
    if fps is not None and not fps > 0:
        raise VisionArticError(f"frame rate must be positive, got {fps}")
    p = Path(src)
    if p.is_dir():
        files = _natural_files([str(q) for q in p.iterdir()])
        if not files:
            raise VisionArticError(f"{src}: folder holds no image files "
                                   f"({', '.join(IMAGE_EXTENSIONS)})")
        return _image_source(src, files, fps)
    if p.is_file():
        if p.suffix.lower() in IMAGE_EXTENSIONS:
            return _image_source(src, [src], fps)
        cap = cv2.VideoCapture(src)
        try:
            if not cap.isOpened():
                raise VisionArticError(
                    f"{src}: cannot open as a video (corrupt, truncated or unknown format)")
            n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
            vfps = float(cap.get(cv2.CAP_PROP_FPS))
            w = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
            h = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        finally:
            cap.release()
        if fps is None:
            if not (vfps > 0 and np.isfinite(vfps)):
                log.warning("%s: no frame rate in the header, assuming %s fps", src,
                            DEFAULT_IMAGE_FPS)
                vfps = DEFAULT_IMAGE_FPS
            fps = vfps
        return FrameSource(src, "video", float(fps), n if n > 0 else None,
                           w or None, h or None)
    if glob.has_magic(src):
        files = _natural_files(glob.glob(src))
        if not files:
            raise VisionArticError(f"{src}: the pattern matches no image file")
        return _image_source(src, files, fps)
    raise VisionArticError(f"{src}: no such video, folder or image pattern")


def _image_source(src: str, files: list[str], fps: float | None) -> FrameSource:
    first = _read_image(files[0])
    return FrameSource(src, "images", float(fps or DEFAULT_IMAGE_FPS), len(files),
                       int(first.shape[1]), int(first.shape[0]), files)
