"""The .rrd file a recording stream saves to, written atomically, and its write errors.

rerun writes the file in its own thread. When a write fails (a full disk, a quota, a
file-size limit) that thread stops: later calls raise a ``RuntimeError``, or a flush
waits for it forever. Every flush here is therefore bounded (:func:`flush_rrd`), and a
writer that stopped is reported as :class:`~vision_artic.io.atomic.OutputWriteError`:
one line naming the file and the system's reason.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import resource
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import rerun as rr

from vision_artic.io.atomic import OutputWriteError, atomic_path

#: Words of the ``RuntimeError`` rerun raises once its file writer stopped on an error.
RERUN_WRITE_FAILURES = ("File-writer thread", "Failed to write", "Failed to encode LogMsg")
#: Seconds a flush waits before the file is checked (can it still grow?).
FLUSH_POLL_S = 1.0
#: Seconds without the file growing after which a flush gives up.
FLUSH_GIVE_UP_S = 300.0


@contextlib.contextmanager
def rrd_file_stream(path: str | os.PathLike, make_stream: Callable[[], rr.RecordingStream],
                    default_blueprint: object | None = None
                    ) -> Iterator[rr.RecordingStream]:
    """A stream from ``make_stream()`` saving to ``path`` (with ``default_blueprint``).

    The data goes to a temporary file beside ``path``, which replaces ``path`` only once
    the stream was flushed and closed without an exception. The stream's ``rrd_paths``
    attribute is ``(path, temporary file)``, for :func:`flush_rrd`.

    Raises
    ------
    OutputWriteError
        rerun's writer could not write the file (disk full, quota, size limit): one line
        naming ``path`` and the reason; the temporary file is removed and an earlier
        ``path`` kept.
    """
    path = Path(path)
    with atomic_path(path, suffix=".rrd") as tmp:
        rec = make_stream()
        rec.rrd_paths = (path, tmp)
        try:
            rec.save(tmp, default_blueprint=default_blueprint)
            try:
                yield rec
            except BaseException:
                _disconnect_bounded(rec)  # the file goes; a stopped writer may hang it
                raise
            flush_rrd(rec)
            rec.disconnect()
            # the writer's last writes (the end of the file) may fail without a word
            reason = _cannot_grow(tmp)
            if reason is not None:
                raise _stopped(path, tmp, reason)
        except RuntimeError as exc:
            if not any(w in str(exc) for w in RERUN_WRITE_FAILURES):
                raise
            raise _stopped(path, tmp) from None


def flush_rrd(rec: rr.RecordingStream) -> None:
    """Flush ``rec`` into its file; bounded: :class:`OutputWriteError` when rerun's writer
    stopped (the file cannot grow) or the file did not grow for :data:`FLUSH_GIVE_UP_S`.

    A stream not made by :func:`rrd_file_stream` is flushed as rerun does (no bound).
    """
    paths = getattr(rec, "rrd_paths", None)
    if paths is None:
        rec.flush()
        return
    path, tmp = paths
    size, still = -1, 0.0
    while True:
        try:
            rec.flush(timeout_sec=FLUSH_POLL_S)
            return
        except RuntimeError as exc:
            if any(w in str(exc) for w in RERUN_WRITE_FAILURES):
                raise _stopped(path, tmp) from None
            if "timed out" not in str(exc).lower():
                raise
        reason = _cannot_grow(tmp)
        if reason is not None:
            raise _stopped(path, tmp, reason)
        grown = _size(tmp)
        still = 0.0 if grown != size else still + FLUSH_POLL_S
        size = grown
        if still >= FLUSH_GIVE_UP_S:
            raise _stopped(path, tmp, f"rerun's file writer wrote nothing for "
                                      f"{FLUSH_GIVE_UP_S:.0f} s")


def _disconnect_bounded(rec: rr.RecordingStream) -> None:
    """Disconnect ``rec`` in a daemon thread, waiting at most :data:`FLUSH_POLL_S` (rerun's
    disconnect, and its exit hook, flush and wait forever for a writer that stopped)."""
    def disconnect() -> None:
        with contextlib.suppress(Exception):
            rec.disconnect()

    thread = threading.Thread(target=disconnect, name="rrd-disconnect", daemon=True)
    thread.start()
    thread.join(FLUSH_POLL_S)
    if thread.is_alive():  # stuck: rerun's exit hook would wait for the same writer
        atexit.unregister(rr.rerun_shutdown)


def _stopped(path: Path, tmp: Path, reason: str | None = None) -> OutputWriteError:
    reason = reason or _cannot_grow(tmp) or "rerun's file writer stopped"
    return OutputWriteError(f"{path}: cannot write the recording: {reason} (an earlier "
                            "version of it, if any, is kept)")


def _size(p: Path) -> int:
    try:
        return p.stat().st_size
    except OSError:
        return -1


def _cannot_grow(tmp: Path) -> str | None:
    """Why the file ``tmp`` cannot grow (the system's words), without writing to it:
    its file system is full or it reached the process's file-size limit; None otherwise."""
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    if soft != resource.RLIM_INFINITY and _size(tmp) >= soft:
        return os.strerror(27)  # EFBIG: "File too large"
    try:
        st = os.statvfs(tmp.parent)
    except OSError:
        return None
    free = st.f_bfree if os.geteuid() == 0 else st.f_bavail
    return os.strerror(28) if free * st.f_frsize < 65536 else None  # ENOSPC
