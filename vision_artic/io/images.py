"""Writing rendered images to files (JPEG, PNG, ... by extension), atomically."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vision_artic.errors import VisionArticError
from vision_artic.io.atomic import atomic_path


def write_images(outdir: str | os.PathLike, images: Sequence[np.ndarray],
                 name: str = "view_{:02d}.jpg", jpeg_quality: int = 92) -> list[Path]:
    """Write ``images`` ((h, w, 3) uint8 BGR each) to ``outdir/name.format(i)``
    (folder created); returns the paths. ``jpeg_quality`` 0-100 for JPEG files."""
    import cv2

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, img in enumerate(images):
        p = outdir / name.format(i)
        with atomic_path(p) as tmp:
            if not cv2.imwrite(str(tmp), img, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)]):
                raise VisionArticError(f"{p}: cannot write image")
        paths.append(p)
    return paths
