"""Marker sheets and ChArUco boards laid out on paper at true scale.

Every page carries a header (what is on it, and to print it at 100% / "actual size"), a
100 mm scale bar to measure after printing, and, for markers, each marker's id,
dictionary and size beside it. Markers get a white quiet zone of at least one module
(of their own grid) around the black square; as many as fit go on each page, in id
order. A board is the ``cv2.aruco.CharucoBoard`` that ``calibrate`` builds from the same
options (:func:`vision_artic.tracking.calibrate.make_board`), on one page, turned to
landscape when only that fits.

Positions are metres from the page's top-left corner (x right, y down).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from numbers import Integral, Real
from typing import ClassVar

import numpy as np
from PIL import Image

from vision_artic.core.params import (
    POSITIVE,
    TEXT,
    Interval,
    ParameterError,
    Satisfies,
    Validated,
)
from vision_artic.printing.page import Page
from vision_artic.render.markers import dictionary_size, marker_texture, modules_per_side
from vision_artic.render.settings import check_dictionary

#: Paper sizes (width, height) in metres, portrait.
PAPER_SIZES_M = {"a4": (0.210, 0.297), "letter": (0.2159, 0.2794)}
#: Blank border kept on every side of the page (printers do not print to the edge), metres.
MARGIN_M = 0.008
#: Height of the header text and the scale bar's caption, metres (about 8 pt).
TEXT_M = 0.0028
#: Height of the header (two lines) and of the footer (the scale bar), metres.
HEADER_M = 2.6 * TEXT_M
FOOTER_M = 0.0045 + 1.4 * TEXT_M
#: Length of the scale bar, metres.
SCALE_BAR_M = 0.100
#: Space between markers (for cutting), metres.
GAP_M = 0.004
#: Marker labels: largest and smallest text height, metres (about 7 and 4 pt).
LABEL_MAX_M, LABEL_MIN_M = 0.0025, 0.0014
#: Default resolution of the written pages, dots per inch.
DEFAULT_DPI = 600.0
PRINT_LINE = ('Print at 100% / "actual size" (not "fit to page"), '
              "then measure the bar at the bottom.")


@dataclass
class PrintedPage:
    """One laid-out page.

    Attributes
    ----------
    image : PIL.Image.Image
        The page, mode ``"1"``, ``round(paper * dpi / 0.0254)`` pixels.
    dpi : float
        Its resolution, dots per inch.
    paper_m : (float, float)
        Page width and height, metres (landscape when the board needed it).
    markers : dict of int to (float, float)
        Marker id -> centre of its black square on the page, metres.
    board_origin_m : (float, float) or None
        Where the board frame's origin (the top-left corner of the top-left square;
        board x along the columns, y down the rows) lies on the page, metres.
    """

    image: Image.Image
    dpi: float
    paper_m: tuple[float, float]
    markers: dict[int, tuple[float, float]] = field(default_factory=dict)
    board_origin_m: tuple[float, float] | None = None


class DoesNotFit(ParameterError):
    """A marker or board too large for the paper, with settings that would fit.

    ``hint`` holds ``{0}``, ``{1}``, ... where the settings of ``fits`` go (each a
    mapping of field to value); :meth:`requirement_with` writes them with other names
    for the fields (the command line's options).
    """

    def __init__(self, owner: str, field: str, problem: str, hint: str,
                 fits: Sequence[dict[str, str]]) -> None:
        self.problem, self.hint, self.fits = problem, hint, list(fits)
        super().__init__(owner, field, self.requirement_with(str))

    def requirement_with(self, name: Callable[[str], str]) -> str:
        """The requirement with each field of :attr:`fits` written as ``name(field)``."""
        settings = [" ".join(f"{name(k)} {v}" for k, v in fit.items()) for fit in self.fits]
        return f"{self.problem}; {self.hint.format(*settings)}"


def _known_paper(name: str) -> bool:
    return name.strip().lower() in PAPER_SIZES_M


@dataclass
class Paper(Validated):
    """The paper pages are laid out on: a key of :data:`PAPER_SIZES_M` (any case) and
    the resolution, dots per inch."""

    paper: str = "a4"
    dpi: float = DEFAULT_DPI

    _parameter_constraints: ClassVar = {
        "paper": [Satisfies(_known_paper, "one of " + ", ".join(map(repr, PAPER_SIZES_M)))],
        "dpi": [Interval(Real, 72, 2400)],
    }

    @property
    def size_m(self) -> tuple[float, float]:
        """(width, height) of the paper, metres, portrait."""
        return PAPER_SIZES_M[self.paper.strip().lower()]


def _marker_ids(ids: object) -> bool:
    return len(ids) > 0 and all(isinstance(i, Integral) and not isinstance(i, bool)
                                for i in ids)


@dataclass
class MarkerSheet(Validated):
    """What :func:`marker_pages` lays out (see its parameters)."""

    ids: list[int]
    dictionary: str
    size_m: float
    quiet_modules: int = 1

    _parameter_constraints: ClassVar = {
        "ids": [Satisfies(_marker_ids, "a non-empty list of integer marker ids")],
        "dictionary": [TEXT], "size_m": [POSITIVE],
        "quiet_modules": [Interval(Integral, 1, None)],
    }

    def _check_together(self) -> None:
        check_dictionary(self)
        n_dict = dictionary_size(self.dictionary)
        bad = [i for i in self.ids if not 0 <= i < n_dict]
        if bad:
            raise self.fail("ids", f"must be ids of {self.dictionary} (0 to {n_dict - 1}), "
                                   f"got {bad[0]}")


def _marker_bits(dictionary: str, marker_id: int) -> np.ndarray:
    """(n, n) uint8 modules of a marker, its one-module black border included."""
    return marker_texture(dictionary, marker_id, 0)[..., 0]


def _frame(page: Page, lines: list[str]) -> None:
    """Header lines at the top, the scale bar centred at the bottom."""
    w, h = page.paper_m
    for k, line in enumerate(lines):
        page.text(MARGIN_M, MARGIN_M + k * 1.3 * TEXT_M, line, TEXT_M)
    page.scale_bar((w - SCALE_BAR_M) / 2, h - MARGIN_M - FOOTER_M + 0.003, SCALE_BAR_M,
                   TEXT_M)


def _usable(paper_m: tuple[float, float]) -> tuple[float, float]:
    """Width and height left for content between margins, header and footer, metres."""
    return paper_m[0] - 2 * MARGIN_M, paper_m[1] - 2 * MARGIN_M - HEADER_M - FOOTER_M


def marker_pages(ids: list[int], dictionary: str, size_m: float, paper: str = "a4",
                 dpi: float = DEFAULT_DPI, quiet_modules: int = 1) -> list[PrintedPage]:
    """Pages of markers at true scale: each black square ``size_m`` metres across.

    Parameters
    ----------
    ids : list of int
        Marker ids, in the order they are laid out.
    dictionary : str
        OpenCV dictionary name.
    size_m : float
        Side of the black square (the marker's border included), metres.
    paper : str
        A key of :data:`PAPER_SIZES_M`.
    dpi : float
        Resolution of the pages, dots per inch.
    quiet_modules : int
        White quiet zone around each black square, in modules (at least 1).

    Raises
    ------
    ParameterError
        Unknown dictionary or paper, an id outside the dictionary, no ids, a quiet zone
        under one module, or a marker that does not fit the paper (:class:`DoesNotFit`,
        saying the largest size that fits).
    """
    sheet = Paper(paper, dpi)
    sheet.validate()
    MarkerSheet(list(ids), dictionary, size_m, quiet_modules).validate()
    paper_m = sheet.size_m
    n_mod = modules_per_side(dictionary)
    quiet = quiet_modules * size_m / n_mod
    cell = size_m + 2 * quiet
    label_m = float(np.clip(cell / 14, LABEL_MIN_M, LABEL_MAX_M))
    probe = Page(paper_m, 72)
    label_w = max(probe.text_width_m(f"id {max(ids)}  {size_m * 1000:g} mm", label_m),
                  probe.text_width_m(dictionary, label_m))
    cell_w, cell_h = max(cell, label_w), cell + 2.6 * label_m
    usable_w, usable_h = _usable(paper_m)
    cols = int((usable_w + GAP_M) // (cell_w + GAP_M))
    rows = int((usable_h + GAP_M) // (cell_h + GAP_M))
    if cols < 1 or rows < 1:
        fit = math.floor(min(usable_w, usable_h - 2.6 * label_m) / (1 + 2 * quiet_modules
                                                                    / n_mod) * 1e4) / 1e4
        raise DoesNotFit(
            "MarkerSheet", "size_m",
            f"must fit on {paper} paper ({usable_w * 1000:.0f} x {usable_h * 1000:.0f} mm "
            f"printable) with its quiet zone, got {size_m:g} ({cell * 1000:.1f} mm with "
            "it)", "the largest that fits is {0}", [{"size_m": f"{fit:g}"}])
    per_page = cols * rows
    n_pages = -(-len(ids) // per_page)
    x_start = MARGIN_M + (usable_w - (cols * cell_w + (cols - 1) * GAP_M)) / 2
    y_start = MARGIN_M + HEADER_M
    pages = []
    for p in range(n_pages):
        page = Page(paper_m, dpi)
        chunk = ids[p * per_page:(p + 1) * per_page]
        _frame(page, [f"vision-artic markers: {dictionary}, black square {size_m * 1000:g} mm "
                      f"(--dict {dictionary} --marker-size {size_m:g}), page {p + 1} of "
                      f"{n_pages}", PRINT_LINE])
        centres = {}
        for k, marker_id in enumerate(chunk):
            r, c = divmod(k, cols)
            x = x_start + c * (cell_w + GAP_M) + (cell_w - cell) / 2 + quiet
            y = y_start + r * (cell_h + GAP_M) + quiet
            page.modules(_marker_bits(dictionary, marker_id), x, y, size_m)
            cx = x + size_m / 2
            page.text(cx, y + size_m + quiet + 0.3 * label_m,
                      f"id {marker_id}  {size_m * 1000:g} mm", label_m, "ma")
            page.text(cx, y + size_m + quiet + 1.5 * label_m, dictionary, label_m, "ma")
            centres[int(marker_id)] = (cx, y + size_m / 2)
        pages.append(PrintedPage(page.image(), float(dpi), paper_m, centres))
    return pages


def board_page(squares: tuple[int, int], square_m: float, marker_m: float, dictionary: str,
               paper: str = "a4", dpi: float = DEFAULT_DPI) -> PrintedPage:
    """The ChArUco board ``calibrate`` accepts with the same options, on one page.

    The board is ``cv2.aruco.CharucoBoard(squares, square_m, marker_m, dictionary)``
    (OpenCV >= 4.6 layout) as :func:`vision_artic.tracking.calibrate.make_board` builds
    it: chessboard squares ``square_m`` across, markers ``marker_m`` across in the white
    squares. The page turns to landscape when only that fits.

    Raises
    ------
    VisionArticError
        An impossible board (as ``calibrate`` would refuse it), unknown paper or
        resolution (:class:`ParameterError`), or a board that fits the paper neither way
        (:class:`DoesNotFit`, saying what fits).
    """
    from vision_artic.core.track_config import CalibrationConfig
    from vision_artic.tracking.calibrate import make_board

    config = CalibrationConfig(squares=tuple(int(n) for n in squares), square_size_m=square_m,
                               marker_size_m=marker_m, dictionary=dictionary)
    board = make_board(config)
    sheet = Paper(paper, dpi)
    sheet.validate()
    paper_m = sheet.size_m
    cols, rows = config.squares
    n_mod = modules_per_side(dictionary)
    rim = max(marker_m / n_mod, 0.003)          # white border around the board
    bw, bh = cols * square_m + 2 * rim, rows * square_m + 2 * rim
    caption_m = 1.4 * TEXT_M
    orientations = [paper_m, paper_m[::-1]]
    fits = [o for o in orientations
            if bw <= _usable(o)[0] and bh + caption_m <= _usable(o)[1]]
    if not fits:
        raise _board_does_not_fit(config, paper, orientations, rim, caption_m)
    paper_m = fits[0]
    usable_w, usable_h = _usable(paper_m)
    page = Page(paper_m, dpi)
    command = (f"vision-artic calibrate VIDEO -o camera.yaml --squares {cols}x{rows} "
               f"--square-size {square_m:g} --marker-size {marker_m:g} --dict {dictionary}")
    _frame(page, [f"vision-artic ChArUco board {cols}x{rows}: squares {square_m * 1000:g} mm, "
                  f"markers {marker_m * 1000:g} mm, {dictionary}", PRINT_LINE])
    x0 = MARGIN_M + (usable_w - bw) / 2 + rim
    y0 = MARGIN_M + HEADER_M + (usable_h - caption_m - bh) / 2 + rim
    obj = board.getObjPoints()
    ids = np.asarray(board.getIds()).ravel()
    with_marker = set()
    for corners, marker_id in zip(obj, ids, strict=True):
        tl = np.asarray(corners, dtype=np.float64).reshape(4, 3)[0]
        with_marker.add((int(tl[0] // square_m), int(tl[1] // square_m)))
        page.modules(_marker_bits(dictionary, int(marker_id)), x0 + tl[0], y0 + tl[1],
                     marker_m)
    for r in range(rows):
        for c in range(cols):
            if (c, r) not in with_marker:
                page.fill(x0 + c * square_m, y0 + r * square_m, square_m, square_m)
    page.text(paper_m[0] / 2, y0 + rows * square_m + rim + 0.4 * TEXT_M, command, TEXT_M, "ma")
    return PrintedPage(page.image(), float(dpi), paper_m, {}, (x0, y0))


def _board_does_not_fit(config, paper: str, orientations, rim: float,
                        caption_m: float) -> DoesNotFit:
    cols, rows = config.squares
    sq, mk = config.square_size_m, config.marker_size_m
    best = 0.0
    counts = (0, 0)
    for o in orientations:
        uw, uh = _usable(o)
        best = max(best, min((uw - 2 * rim) / cols, (uh - caption_m - 2 * rim) / rows))
        fc, fr = int((uw - 2 * rim) // sq), int((uh - caption_m - 2 * rim) // sq)
        if min(fc, fr) >= 2 and fc * fr > counts[0] * counts[1]:
            counts = (fc, fr)
    best = math.floor(best * 1e4) / 1e4
    uw, uh = _usable(orientations[0])
    problem = (f"must fit a {cols}x{rows} board on {paper} paper ({uw * 1000:.0f} x "
               f"{uh * 1000:.0f} mm printable), got {sq:g} ({cols * sq * 1000:g} x "
               f"{rows * sq * 1000:g} mm)")
    fits = [{"square_size_m": f"{best:g}",
             "marker_size_m": f"{math.floor(best * mk / sq * 1e4) / 1e4:g}"}]
    hint = f"what fits: {cols}x{rows} with {{0}}"
    if counts[0]:
        fits.append({"squares": f"{counts[0]}x{counts[1]}"})
        hint += f", or {{1}} at {sq * 1000:g} mm"
    return DoesNotFit("board_page", "square_size_m", problem, hint, fits)
