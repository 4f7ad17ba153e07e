"""Printable markers and ChArUco boards at true scale.

:func:`marker_pages` and :func:`board_page` lay them out on paper
(:mod:`~vision_artic.printing.layout`, rasterised by :mod:`~vision_artic.printing.page`);
:func:`vision_artic.io.pages.write_pages` writes them to a PDF or PNGs.
"""

from vision_artic.printing.layout import (
    DEFAULT_DPI,
    PAPER_SIZES_M,
    PrintedPage,
    board_page,
    marker_pages,
)

__all__ = ["DEFAULT_DPI", "PAPER_SIZES_M", "PrintedPage", "board_page", "marker_pages"]
