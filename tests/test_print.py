"""`vision-artic print`: pages rasterised back from the PDF (pypdfium2) and the PNGs, the
markers and the board found by OpenCV at the printed size."""

from __future__ import annotations

import cv2
import numpy as np
import pypdfium2 as pdfium
import pytest
from PIL import Image

from vision_artic.cli.main import main
from vision_artic.core.track_config import CalibrationConfig
from vision_artic.printing import board_page
from vision_artic.tracking.calibrate import make_board

RENDER_DPI = 300.0
PX_PER_M = RENDER_DPI / 0.0254
A4_PT = (210 / 25.4 * 72, 297 / 25.4 * 72)


def rasterise(pdf_path) -> list[tuple[np.ndarray, tuple[float, float]]]:
    """Each page of a PDF as gray pixels at RENDER_DPI, with its size in points."""
    pdf = pdfium.PdfDocument(str(pdf_path))
    out = []
    for page in pdf:
        img = page.render(scale=RENDER_DPI / 72, grayscale=True).to_numpy()
        out.append((img.reshape(img.shape[0], img.shape[1]), page.get_size()))
    pdf.close()
    return out


def marker_squares(gray: np.ndarray, dictionary: str) -> dict[int, np.ndarray]:
    """Marker id -> its four corners (4, 2), refined to the sub-pixel edge crossing."""
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(
        getattr(cv2.aruco, dictionary)))
    corners, ids, _ = det.detectMarkers(gray)
    out = {}
    for c, i in zip(corners, ids.ravel(), strict=True):
        c = c.reshape(4, 1, 2).astype(np.float32)
        cv2.cornerSubPix(gray, c, (5, 5), (-1, -1),
                         (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-3))
        out[int(i)] = c.reshape(4, 2)
    return out


def test_markers_pdf_true_scale_ids_and_quiet_zone(tmp_path, capsys):
    out = tmp_path / "markers.pdf"
    rc = main(["print", "markers", "--dict", "DICT_APRILTAG_36h11", "--ids", "0-7,20",
               "--size", "0.05", "-o", str(out)])
    assert rc == 0 and "actual size" in capsys.readouterr().out
    pages = rasterise(out)
    assert len(pages) == 2
    found: list[int] = []
    for gray, size_pt in pages:
        assert np.allclose(size_pt, A4_PT, atol=0.1)          # the page size is in the file
        squares = marker_squares(gray, "DICT_APRILTAG_36h11")
        found += sorted(squares)
        for c in squares.values():
            sides = np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1)
            assert np.all(np.abs(sides / (0.05 * PX_PER_M) - 1) < 0.005), sides
            # quiet zone: one module (50 mm / 8) of white all round the black square
            module = 0.05 / 8 * PX_PER_M
            x0, y0 = np.floor(c.min(axis=0)).astype(int)
            x1, y1 = np.ceil(c.max(axis=0)).astype(int)
            m_out, m_in = int(module) - 2, 2
            ring = np.ones_like(gray, bool)
            ring[y0 - m_in:y1 + m_in, x0 - m_in:x1 + m_in] = False
            box = np.zeros_like(gray, bool)
            box[y0 - m_out:y1 + m_out, x0 - m_out:x1 + m_out] = True
            assert gray[ring & box].min() == 255
    assert sorted(found) == [0, 1, 2, 3, 4, 5, 6, 7, 20]


def test_scale_bar_is_100_mm(tmp_path):
    out = tmp_path / "m.pdf"
    assert main(["print", "markers", "--ids", "3", "--size", "0.04", "-o", str(out),
                 "--paper", "letter"]) == 0
    gray, size_pt = rasterise(out)[0]
    assert np.allclose(size_pt, (612, 792), atol=0.1)
    dark = gray[int(gray.shape[0] * 0.8):] < 128
    runs = [np.flatnonzero(row) for row in dark]
    longest = max((r[-1] - r[0] + 1 for r in runs if len(r) and len(r) == r[-1] - r[0] + 1),
                  default=0)
    assert abs(longest / (0.1 * PX_PER_M) - 1) < 0.005


def test_board_pdf_is_the_calibrate_board(tmp_path):
    out = tmp_path / "board.pdf"
    assert main(["print", "board", "--squares", "5x7", "--square-size", "0.035",
                 "--marker-size", "0.026", "--dict", "DICT_6X6_250", "-o", str(out)]) == 0
    (gray, size_pt), = rasterise(out)
    assert np.allclose(size_pt, A4_PT, atol=0.1)
    board = make_board(CalibrationConfig((5, 7), 0.035, 0.026, "DICT_6X6_250"))
    ch_corners, ch_ids, _, marker_ids = cv2.aruco.CharucoDetector(board).detectBoard(gray)
    assert sorted(marker_ids.ravel()) == sorted(np.asarray(board.getIds()).ravel())
    assert len(ch_ids) == 4 * 6
    obj, img = board.matchImagePoints(ch_corners, ch_ids)
    obj, img = obj.reshape(-1, 3)[:, :2], img.reshape(-1, 2)
    # every pair of corners: pixel distance = board distance at the page's resolution
    i, j = np.triu_indices(len(obj), 1)
    ratio = (np.linalg.norm(img[i] - img[j], axis=1)
             / (np.linalg.norm(obj[i] - obj[j], axis=1) * PX_PER_M))
    assert np.all(np.abs(ratio - 1) < 0.005), (ratio.min(), ratio.max())


def test_board_raster_matches_opencv_generate_image():
    """At 254 dpi (10 px/mm) a 35 mm square is 350 px: the page's board is OpenCV's own
    ``generateImage`` of the same board (measured: 0.2% of pixels differ, at module edges
    OpenCV rounds otherwise)."""
    page = board_page((5, 7), 0.035, 0.026, "DICT_6X6_250", dpi=254)
    gray = np.asarray(page.image.convert("L"))
    x0, y0 = (int(round(v * 10000)) for v in page.board_origin_m)
    mine = gray[y0:y0 + 7 * 350, x0:x0 + 5 * 350]
    ref = make_board(CalibrationConfig((5, 7), 0.035, 0.026, "DICT_6X6_250")) \
        .generateImage((5 * 350, 7 * 350), marginSize=0, borderBits=1)
    assert np.mean(mine != ref) < 0.005


def test_png_pages_store_their_dpi(tmp_path, capsys):
    out = tmp_path / "markers.png"
    assert main(["print", "markers", "--ids", "0-7", "--size", "0.06", "--dpi", "200",
                 "-o", str(out)]) == 0
    files = sorted(tmp_path.glob("markers-*.png"))
    assert [f.name for f in files] == ["markers-1.png", "markers-2.png"]
    im = Image.open(files[0])
    assert im.info["dpi"] == pytest.approx((200, 200), abs=0.01)
    assert im.size == (round(0.210 / 0.0254 * 200), round(0.297 / 0.0254 * 200))
    gray = np.asarray(im.convert("L"))
    squares = marker_squares(gray, "DICT_APRILTAG_36h11")
    assert sorted(squares) == [0, 1, 2, 3, 4, 5]
    side = np.linalg.norm(squares[0][0] - squares[0][1])
    assert abs(side / (0.06 / 0.0254 * 200) - 1) < 0.005
    one = tmp_path / "one.png"
    assert main(["print", "board", "--squares", "3x4", "--square-size", "0.03",
                 "--marker-size", "0.02", "-o", str(one)]) == 0
    assert one.exists()


@pytest.mark.parametrize("argv, message", [
    (["markers", "--ids", "0", "--size", "0.3"], "the largest that fits is --size 0.155"),
    (["board", "--squares", "5x7", "--square-size", "0.04", "--marker-size", "0.03"],
     "what fits: 5x7 with --square-size 0.036"),
    (["markers", "--ids", "0-2", "--size", "0.05", "--quiet-zone", "0"],
     "--quiet-zone must be an integer >= 1, got 0"),
    (["markers", "--ids", "1-x", "--size", "0.05"], "--ids"),
    (["markers", "--ids", "600", "--size", "0.05"],
     "--ids must be ids of DICT_APRILTAG_36h11 (0 to 586), got 600"),
    (["markers", "--ids", "0", "--size", "0.05", "--dpi", "50"],
     "--dpi must be a number in [72, 2400], got 50.0"),
    (["markers", "--ids", "0", "--size", "-0.05"], "--size must be a number > 0, got -0.05"),
    (["markers", "--ids", "0", "--size", "0.05", "--dict", "DICT_NOPE"],
     "--dict must be a cv2.aruco dictionary name"),
    (["board", "--square-size", "0.02", "--marker-size", "0.03"], "smaller than the square"),
])
def test_bad_requests_exit_2_with_one_line(tmp_path, capsys, argv, message):
    out = tmp_path / "x.pdf"
    assert main(["print", *argv, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_what_fits_does_fit(tmp_path, capsys):
    out = tmp_path / "x.pdf"
    assert main(["print", "markers", "--ids", "0", "--size", "0.3", "-o", str(out)]) == 2
    size = capsys.readouterr().err.split("--size ")[-1].strip()
    assert main(["print", "markers", "--ids", "0", "--size", size, "-o", str(out)]) == 0
    bigger = f"{float(size) + 0.001:g}"
    assert main(["print", "markers", "--ids", "0", "--size", bigger, "-o", str(out)]) == 2
    board = ["print", "board", "--squares", "5x7", "-o", str(out)]
    assert main([*board, "--square-size", "0.04", "--marker-size", "0.03"]) == 2
    hint = capsys.readouterr().err.splitlines()[-1].split(" with ")[1].split(",")[0].split()
    assert main([*board, *hint]) == 0


def test_other_extension_refused(tmp_path, capsys):
    assert main(["print", "markers", "--ids", "0", "--size", "0.05", "-o",
                 str(tmp_path / "m.jpg")]) == 2
    assert ".pdf or .png" in capsys.readouterr().err


def test_library_messages_name_settings_not_flags():
    from vision_artic.core.params import ParameterError
    from vision_artic.printing import marker_pages

    with pytest.raises(ParameterError) as e:
        marker_pages([0], "DICT_APRILTAG_36h11", 0.3)
    assert e.value.field == "size_m" and "--" not in str(e.value)
    assert str(e.value).startswith("MarkerSheet.size_m must fit on a4 paper")
    assert "; the largest that fits is size_m 0.155" in str(e.value)
    with pytest.raises(ParameterError) as e:
        board_page((5, 7), 0.04, 0.03, "DICT_6X6_250")
    assert e.value.field == "square_size_m" and "--" not in str(e.value)
    assert "what fits: 5x7 with square_size_m 0.036" in str(e.value)
    assert " marker_size_m 0.027" in str(e.value)
    with pytest.raises(ParameterError, match=r"Paper.dpi must be a number in \[72, 2400\]"):
        marker_pages([0], "DICT_APRILTAG_36h11", 0.05, dpi=10)
    with pytest.raises(ParameterError, match="MarkerSheet.ids must be a non-empty list"):
        marker_pages([], "DICT_APRILTAG_36h11", 0.05)
