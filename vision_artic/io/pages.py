"""Writing laid-out pages: a PDF with the page size in the file, or PNGs with their DPI.

Pillow's PDF writer embeds each bilevel page losslessly (CCITT group 4) and sets the
page's MediaBox to ``pixels * 72 / dpi`` points, so a viewer printing at 100% puts every
pixel at its place. A PNG stores the resolution in its ``pHYs`` chunk (pixels per
metre). Files are written atomically.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

from PIL import Image

from vision_artic.errors import VisionArticError
from vision_artic.io.atomic import atomic_path

#: Output kinds by file extension.
FORMATS = {".pdf": "PDF", ".png": "PNG"}


class Page(Protocol):
    """A laid-out page (e.g. :class:`vision_artic.printing.layout.PrintedPage`)."""

    image: Image.Image
    dpi: float


def write_pages(path: str | os.PathLike, pages: Sequence[Page]) -> list[Path]:
    """Write ``pages`` (each a Pillow image and its dots per inch) to ``path`` (``.pdf``:
    one file, one page each; ``.png``: one file per page, ``NAME-1.png``, ``NAME-2.png``,
    ... when there are several).

    Returns the paths written. Raises :class:`VisionArticError` for another extension or
    a file that cannot be written.
    """
    path = Path(path)
    kind = FORMATS.get(path.suffix.lower())
    if kind is None:
        raise VisionArticError(f"{path}: output must end in .pdf or .png")
    if not pages:
        raise VisionArticError(f"{path}: nothing to write")
    try:
        if kind == "PDF":
            with atomic_path(path) as tmp:
                pages[0].image.save(tmp, format="PDF", resolution=pages[0].dpi, save_all=True,
                                    append_images=[p.image for p in pages[1:]],
                                    title=path.stem, producer="vision-artic")
            return [path]
        out = [path] if len(pages) == 1 else [path.with_name(f"{path.stem}-{k + 1}.png")
                                              for k in range(len(pages))]
        for p, page in zip(out, pages, strict=True):
            with atomic_path(p) as tmp:
                page.image.save(tmp, format="PNG", dpi=(page.dpi, page.dpi), optimize=True)
        return out
    except OSError as exc:
        raise VisionArticError(f"{path}: cannot write ({exc.strerror or exc})") from None
