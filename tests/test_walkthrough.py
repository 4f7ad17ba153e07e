"""The README's "Model your own object" walk-through, end to end on rendered pages: print
the board and the markers, rasterise the PDFs, render the pages as the shipped camera
(calib/camera_720p.yaml) sees them, calibrate from the board views, track the marker
sheet with that calibration: the printed scale is what `track` measures."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pypdfium2 as pdfium
import pytest
from scipy.spatial.transform import Rotation

from vision_artic.cli.main import main
from vision_artic.io.calibration import read_calibration
from vision_artic.io.tracks import read_tracks
from vision_artic.printing import board_page, marker_pages
from vision_artic.render.camera import Camera
from vision_artic.render.page import board_page_poses, render_page_views

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
TEXTURE_DPI = 200.0


def rasterised(pdf_path: Path) -> tuple[np.ndarray, tuple[float, float]]:
    """The first page of a PDF as gray pixels, and its size in metres (from the file)."""
    pdf = pdfium.PdfDocument(str(pdf_path))
    page = pdf[0]
    img = page.render(scale=TEXTURE_DPI / 72, grayscale=True).to_numpy()
    w_pt, h_pt = page.get_size()
    pdf.close()
    return img.reshape(img.shape[:2]), (w_pt / 72 * 0.0254, h_pt / 72 * 0.0254)


def write_views(folder: Path, images: list[np.ndarray]) -> None:
    folder.mkdir()
    for i, img in enumerate(images):
        cv2.imwrite(str(folder / f"view_{i:02d}.png"), img)


def test_print_calibrate_track(tmp_path, capsys):
    camera = Camera(read_calibration(ROOT / "calib" / "camera_720p.yaml"))
    board_args = ["--squares", "5x7", "--square-size", "0.033", "--marker-size", "0.025",
                  "--dict", "DICT_6X6_250"]
    assert main(["print", "board", *board_args, "-o", str(tmp_path / "board.pdf")]) == 0
    page, size_m = rasterised(tmp_path / "board.pdf")
    origin = board_page((5, 7), 0.033, 0.025, "DICT_6X6_250").board_origin_m
    poses = board_page_poses(camera, (5, 7), 0.033, origin, n_views=14, seed=4)
    write_views(tmp_path / "board_views", render_page_views(camera, page, size_m, poses))
    calib = tmp_path / "camera.yaml"
    capsys.readouterr()
    assert main(["calibrate", str(tmp_path / "board_views"), "-o", str(calib),
                 *board_args]) == 0
    report = capsys.readouterr().out
    assert "coverage" in report and "tilts" in report
    est = read_calibration(calib)
    assert abs(est.fx / camera.intrinsics.fx - 1) < 0.01
    assert abs(est.fy / camera.intrinsics.fy - 1) < 0.01

    assert main(["print", "markers", "--dict", "DICT_APRILTAG_36h11", "--ids", "0-7",
                 "--size", "0.06", "-o", str(tmp_path / "markers.pdf")]) == 0
    page, size_m = rasterised(tmp_path / "markers.pdf")
    centres = marker_pages(list(range(8)), "DICT_APRILTAG_36h11", 0.06)[0].markers
    rng = np.random.default_rng(5)
    poses = []
    for _ in range(8):            # page 1 held 0.7-1 m away, turned up to 30 degrees
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("xyz", rng.uniform(-30, 30, 3), degrees=True) \
            .as_matrix()
        centre = np.r_[rng.uniform(-0.05, 0.05, 2), rng.uniform(0.7, 1.0)]
        T[:3, 3] = centre - T[:3, :3] @ np.r_[size_m[0] / 2, size_m[1] / 2, 0.0]
        poses.append(T)
    write_views(tmp_path / "marker_views", render_page_views(camera, page, size_m, poses,
                                                             seed=1))
    tracks_csv = tmp_path / "tracks.csv"
    assert main(["track", str(tmp_path / "marker_views"), "--calib", str(calib),
                 "--dict", "DICT_APRILTAG_36h11", "--marker-size", "0.06",
                 "-o", str(tracks_csv)]) == 0
    tracks = read_tracks(tracks_csv)
    assert sorted(set(tracks.marker.tolist())) == sorted(centres) == [0, 1, 2, 3, 4, 5]
    printed = np.linalg.norm(np.subtract(centres[0], centres[5]))
    pos = {(int(f), int(m)): p for f, m, p in zip(tracks.frame, tracks.marker,
                                                  tracks.position, strict=True)}
    for f in range(len(poses)):
        measured = np.linalg.norm(pos[f, 0] - pos[f, 5])
        assert abs(measured / printed - 1) < 0.01, (f, measured, printed)
        # and where the camera put it: the page pose's marker centre, within 1% of the range
        truth = (poses[f] @ np.r_[centres[0][0], centres[0][1], 0.0, 1.0])[:3]
        assert np.linalg.norm(pos[f, 0] - truth) < 0.01 * truth[2], (f, pos[f, 0], truth)
