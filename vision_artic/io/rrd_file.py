"""The .rrd file a recording stream saves to, written atomically."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator

import rerun as rr

from vision_artic.io.atomic import atomic_path


@contextlib.contextmanager
def rrd_file_stream(path: str | os.PathLike, make_stream: Callable[[], rr.RecordingStream],
                    default_blueprint: object | None = None
                    ) -> Iterator[rr.RecordingStream]:
    """A stream from ``make_stream()`` saving to ``path`` (with ``default_blueprint``).

    The data goes to a temporary file beside ``path``, which replaces ``path`` only once
    the stream was flushed and closed without an exception.
    """
    with atomic_path(path, suffix=".rrd") as tmp:
        rec = make_stream()
        rec.save(tmp, default_blueprint=default_blueprint)
        try:
            yield rec
        finally:
            rec.flush()
            rec.disconnect()
