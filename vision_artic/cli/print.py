"""``vision-artic print markers|board``: markers and ChArUco boards to print at true scale
(a PDF with the page size in the file, or PNGs with their DPI when ``-o`` ends in .png)."""

from __future__ import annotations

import argparse


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    from vision_artic.core.dictionaries import DEFAULT_BOARD_DICTIONARY, DEFAULT_DICTIONARY

    p = subparsers.add_parser(
        "print", help="markers and boards to print at true scale (PDF or PNG)",
        description="Lay out markers or a ChArUco board on paper at true scale. Every page "
                    "has a 100 mm scale bar: print at 100% / \"actual size\" and measure it.")
    kinds = p.add_subparsers(dest="print_kind", metavar="KIND", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-o", "--output", required=True, metavar="FILE.pdf|FILE.png",
                        help="a PDF (one page each) or PNG (FILE-1.png, ... for several pages)")
    common.add_argument("--paper", default="a4", choices=["a4", "letter"],
                        help="paper size (default a4)")
    common.add_argument("--dpi", type=float, default=600.0,
                        help="resolution of the pages, dots per inch (default 600)")
    m = kinds.add_parser("markers", parents=[common], help="markers, as many per page as fit",
                         description="Markers at true scale (the black square is --size "
                                     "metres on paper), each labelled with its id, dictionary "
                                     "and size, with a white quiet zone around it.")
    m.add_argument("--dict", dest="dictionary", default=DEFAULT_DICTIONARY, metavar="NAME",
                   help=f"marker dictionary (default {DEFAULT_DICTIONARY})")
    m.add_argument("--ids", required=True, metavar="IDS",
                   help="marker ids: a list and ranges, e.g. 0-7 or 0,3,10-12")
    m.add_argument("--size", dest="size_m", type=float, required=True, metavar="METRES",
                   help="side of the black square, metres (track's --marker-size)")
    m.add_argument("--quiet-zone", dest="quiet_modules", type=int, default=1,
                   metavar="MODULES",
                   help="white border around each marker, modules (default 1, at least 1)")
    b = kinds.add_parser("board", parents=[common], help="a ChArUco board for calibrate",
                         description="A ChArUco board that calibrate accepts with the same "
                                     "--squares, --square-size, --marker-size and --dict.")
    b.add_argument("--squares", default="5x7", metavar="XxY",
                   help="board squares across x down (default 5x7)")
    b.add_argument("--square-size", dest="square_size_m", type=float, required=True,
                   metavar="METRES",
                   help="side of a chessboard square, metres")
    b.add_argument("--marker-size", dest="marker_size_m", type=float, required=True,
                   metavar="METRES",
                   help="side of a board marker, metres")
    b.add_argument("--dict", dest="dictionary", default=DEFAULT_BOARD_DICTIONARY,
                   metavar="NAME",
                   help=f"the board's marker dictionary (default {DEFAULT_BOARD_DICTIONARY})")


def run(args: argparse.Namespace) -> int:
    from vision_artic.cli.calibrate import parse_squares
    from vision_artic.io.marker_text import parse_ids
    from vision_artic.io.pages import write_pages
    from vision_artic.printing import board_page, marker_pages

    if args.print_kind == "markers":
        ids = parse_ids(args.ids, "--ids")
        pages = marker_pages(ids, args.dictionary, args.size_m, args.paper, args.dpi,
                             args.quiet_modules)
        what = f"{len(ids)} marker(s) of {args.size_m * 1000:g} mm"
    else:
        squares = parse_squares(args.squares)
        pages = [board_page(squares, args.square_size_m, args.marker_size_m, args.dictionary,
                            args.paper, args.dpi)]
        what = (f"a {squares[0]}x{squares[1]} ChArUco board of "
                f"{args.square_size_m * 1000:g} mm")
    paths = write_pages(args.output, pages)
    print(f"wrote {what} on {len(pages)} {args.paper} page(s) at {args.dpi:g} dpi: "
          f"{', '.join(str(p) for p in paths)}. Print at 100% / \"actual size\" and check "
          "that the scale bar measures 100 mm.")
    return 0
