"""Text files in and out: atomic writes (a reader never sees a half-written output) and
reads that fail with one line naming the file."""

from __future__ import annotations

import contextlib
import errno
import glob
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from vision_artic.errors import VisionArticError

#: errno values of a write the environment refuses (disk full, quota, read-only, rights,
#: I/O error): reported as :class:`OutputWriteError`, one line, not as a bug.
WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES,
                          errno.EPERM, errno.EIO})


class OutputWriteError(VisionArticError):
    """An output could not be written (disk full, read-only, no permission); the file it
    would have replaced is untouched."""


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    The temporary file keeps ``path``'s suffix (or ``suffix``) so that writers which
    choose a format by extension (OpenCV's FileStorage, video writers) still work, and
    names the writing process (``.{stem}.{pid}.XXXX{suffix}``). On an exception the
    temporary file is removed and ``path`` is left untouched; on success the temporary
    files of ``path`` that killed processes left are removed too. The data are flushed
    to the disk before the rename, so that ``path`` is whole even after a power loss.

    Raises
    ------
    OutputWriteError
        An :class:`OSError` of :data:`WRITE_ERRNOS` while creating, writing (in the
        ``with`` body) or renaming: one line naming ``path`` and the reason.
    """
    path = Path(path)
    suffix = suffix if suffix is not None else path.suffix
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.{os.getpid()}.", suffix=suffix,
                                   dir=path.parent)
        os.close(fd)
    except OSError as exc:
        raise _write_error(path, exc) from None
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates 0600 files; give the result the permissions of a normal file
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp_path, 0o666 & ~umask)
        _fsync(tmp_path)
        os.replace(tmp_path, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        if isinstance(exc, OSError) and exc.errno in WRITE_ERRNOS:
            raise _write_error(path, exc) from None
        raise
    _remove_stale_temporaries(path, suffix)


def _write_error(path: Path, exc: OSError) -> BaseException:
    """``exc`` as an OutputWriteError when the environment refused the write, else as is."""
    if exc.errno not in WRITE_ERRNOS:
        return exc
    return OutputWriteError(f"{path}: cannot write it: {exc.strerror or exc} "
                            "(an earlier version of it, if any, is kept)")


def _fsync(path: Path) -> None:
    """Flush ``path``'s data to the disk (skipped where the file system cannot; a disk
    full or I/O error raises)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno in WRITE_ERRNOS:
            raise
    finally:
        os.close(fd)


def _remove_stale_temporaries(path: Path, suffix: str) -> None:
    """Remove the temporary files of ``path`` whose writing process no longer runs."""
    prefix = f".{path.stem}."
    for p in path.parent.glob(f"{glob.escape(prefix)}*{glob.escape(suffix)}"):
        pid = p.name[len(prefix):].split(".", 1)[0]
        if pid.isdigit() and not _running(int(pid)):
            with contextlib.suppress(OSError):
                p.unlink()


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def read_text(path: str | os.PathLike, kind: str) -> str:
    """The UTF-8 text of ``path``; VisionArticError "``path``: ``kind`` not found" or
    "cannot read ``kind``" otherwise (``kind`` e.g. ``"tracks file"``)."""
    p = Path(path)
    if not p.is_file():
        raise VisionArticError(f"{p}: {kind} not found")
    try:
        return p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise VisionArticError(f"{p}: cannot read {kind} ({exc})") from None


def ensure_dir(path: str | os.PathLike) -> Path:
    """Create the output folder ``path`` (and its parents) if missing; returns it. A
    folder that cannot be made is an :class:`OutputWriteError` naming it."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputWriteError(f"{path}: cannot create the output folder: "
                               f"{exc.strerror or exc}") from None
    return path
