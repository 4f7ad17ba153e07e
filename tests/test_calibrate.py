"""ChArUco calibration: the real OpenCV image set, and bad inputs."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from vision_artic.cli.main import main
from vision_artic.core.params import ParameterError
from vision_artic.core.track_config import CalibrationConfig
from vision_artic.errors import VisionArticError
from vision_artic.io.calibration import read_calibration
from vision_artic.io.video import open_frames
from vision_artic.tracking.calibrate import calibrate_charuco, make_board

# tutorial_camera_charuco.yml, obtained by OpenCV from the same four images
REF = {"fx": 452.51, "fy": 456.77, "cx": 317.70, "cy": 277.75}


@pytest.mark.real
def test_real_charuco_images_cli(data_dir, tmp_path, capsys):
    out = tmp_path / "calib.yaml"
    rc = main(["calibrate", str(data_dir / "opencv_aruco" / "img_0[0-3].jpg"), "-o", str(out),
               "--squares", "5x7", "--square-size", "0.04", "--marker-size", "0.02",
               "--dict", "DICT_6X6_250"])
    assert rc == 0
    assert "RMS" in capsys.readouterr().out
    cam = read_calibration(out)
    assert (cam.width, cam.height) == (640, 480)
    assert abs(cam.fx / REF["fx"] - 1) < 0.02 and abs(cam.fy / REF["fy"] - 1) < 0.02
    assert abs(cam.cx - REF["cx"]) < 4 and abs(cam.cy - REF["cy"]) < 4
    assert cam.rms is not None and cam.rms < 0.3
    fs = cv2.FileStorage(str(out), cv2.FILE_STORAGE_READ)
    assert fs.getNode("camera_matrix").mat().shape == (3, 3)
    fs.release()


@pytest.mark.real
def test_too_few_views_and_bad_board(data_dir, tmp_path, capsys):
    imgs = str(data_dir / "opencv_aruco" / "img_0[0-3].jpg")
    with pytest.raises(VisionArticError, match="found in 4 view"):
        calibrate_charuco(open_frames(imgs), CalibrationConfig(min_views=5))
    with pytest.raises(VisionArticError, match="found in 0 view"):
        calibrate_charuco(open_frames(imgs), CalibrationConfig(dictionary="DICT_4X4_50"))
    with pytest.raises(VisionArticError, match="RMS reprojection error"):
        calibrate_charuco(open_frames(imgs), CalibrationConfig(max_rms_px=0.01))
    rc = main(["calibrate", imgs, "-o", str(tmp_path / "c.yaml"), "--squares", "5by7",
               "--square-size", "0.04", "--marker-size", "0.02"])
    assert rc == 2 and "--squares" in capsys.readouterr().err
    assert not (tmp_path / "c.yaml").exists()


def test_board_geometry_checked():
    with pytest.raises(VisionArticError, match="smaller than the square"):
        make_board(CalibrationConfig((5, 7), 0.02, 0.04, "DICT_6X6_250"))
    with pytest.raises(VisionArticError, match="2x2"):
        make_board(CalibrationConfig((1, 7), 0.04, 0.02, "DICT_6X6_250"))


@pytest.mark.parametrize("settings, message", [
    (dict(squares=(5,)), "CalibrationConfig.squares must be two integers >= 2"),
    (dict(squares=(5.5, 7)), "squares"),
    (dict(square_size_m=0.0), "CalibrationConfig.square_size_m must be a number > 0"),
    (dict(dictionary="DICT_NOPE"), "CalibrationConfig.dictionary must be a marker dictionary"),
    (dict(legacy="yes"), "CalibrationConfig.legacy must be True or False or None"),
    (dict(max_views=0), "CalibrationConfig.max_views must be an integer >= 1, got 0"),
    (dict(min_corners=0), "CalibrationConfig.min_corners must be an integer >= 1, got 0"),
    (dict(max_rms_px=-1.0), "CalibrationConfig.max_rms_px must be a number > 0, got -1.0"),
    (dict(fisheye=1), "CalibrationConfig.fisheye must be True or False, got 1"),
])
def test_every_calibration_setting_checked(settings, message):
    with pytest.raises(ParameterError, match=message) as ei:
        CalibrationConfig(**settings).validate()
    assert "--" not in str(ei.value)


@pytest.mark.real
def test_cli_names_the_option_of_a_bad_setting(data_dir, tmp_path, capsys):
    imgs = str(data_dir / "opencv_aruco" / "img_0[0-3].jpg")
    rc = main(["calibrate", imgs, "-o", str(tmp_path / "c.yaml"), "--square-size", "0.04",
               "--marker-size", "0.02", "--max-rms", "0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and err == ["vision-artic calibrate: error: --max-rms must be a number > 0, "
                               "got 0.0"]


def test_synthetic_board_video_recovers_intrinsics(tmp_path):
    """Many rendered board views: fx within 1.5 %, and view selection caps the count."""
    from vision_artic.render.sheet import render_sheet, sheet_from_board

    board = make_board(CalibrationConfig((5, 7), 0.04, 0.02, "DICT_6X6_250"))
    sheet = sheet_from_board(board, (0.2, 0.28), ppm=5000.0)  # 5 x 7 squares of 4 cm
    K = np.array([[800.0, 0, 319.5], [0, 800.0, 239.5], [0, 0, 1]])
    rng = np.random.default_rng(0)
    folder = tmp_path / "views"
    folder.mkdir()
    for i in range(12):
        # random tilts and offsets of the board (its frame: origin at the top-left square)
        T = np.eye(4)
        T[:3, :3] = cv2.Rodrigues(np.r_[rng.uniform(-0.5, 0.5, 2), rng.uniform(-0.3, 0.3)])[0]
        T[:3, 3] = np.r_[rng.uniform(-0.05, 0.05, 2) - [0.1, 0.14], rng.uniform(0.45, 0.6)]
        img = render_sheet(sheet, K, 640, 480, T, rng)
        cv2.imwrite(str(folder / f"v{i:02d}.png"), img)
    res = calibrate_charuco(open_frames(folder), CalibrationConfig(max_views=8))
    assert res.n_views == 8 and res.n_candidates >= 10
    assert abs(res.intrinsics.fx / 800 - 1) < 0.015  # 8 rendered views
    assert res.rms < 0.5


@pytest.mark.real
def test_calibration_config_validated(data_dir, tmp_path, capsys):
    imgs = str(data_dir / "opencv_aruco" / "img_0[0-3].jpg")
    with pytest.raises(VisionArticError, match="min_views must be at least 1"):
        calibrate_charuco(open_frames(imgs), CalibrationConfig(min_views=10, max_views=5))
    rc = main(["calibrate", imgs, "-o", str(tmp_path / "c.yaml"), "--square-size", "0.04",
               "--marker-size", "0.02", "--min-views", "0"])
    assert rc == 2 and "--min-views" in capsys.readouterr().err


def test_cli_defaults_are_the_config():
    from vision_artic.cli.main import build_parser

    args = build_parser().parse_args(["calibrate", "in", "-o", "c.yaml", "--square-size",
                                      "0.04", "--marker-size", "0.02"])
    d = CalibrationConfig()
    assert (args.squares, args.dictionary, args.legacy, args.max_views, args.min_views,
            args.max_rms_px, args.fisheye) == ("5x7", d.dictionary, d.legacy, d.max_views,
                                            d.min_views, d.max_rms_px, d.fisheye)


def test_fisheye_calibration_of_rendered_views(tmp_path, capsys):
    """ChArUco views through a wide fisheye (120 degrees across): ``--fisheye`` recovers fx
    within 1% and projects the rays within 47 degrees of the axis (where the views put the
    board) within 0.75 px median and 1 px at most of the true lens. Measured with 24 views,
    seeds 1-4: fx 0.08-0.14% off, medians 0.21, 0.22, 0.65 (this seed, the worst) and
    0.39 px, largest 0.89 px: which views a seed draws matters more than the corners."""
    from vision_artic.render.camera import fisheye_camera
    from vision_artic.render.charuco import CharucoSpec, render_charuco_views

    cam = fisheye_camera(640, 480)
    spec = CharucoSpec(square_m=0.08, marker_m=0.06, margin_m=0.04)
    images, _ = render_charuco_views(cam, spec, n_views=24, seed=3, supersample=2)
    folder = tmp_path / "views"
    folder.mkdir()
    for i, img in enumerate(images):
        cv2.imwrite(str(folder / f"v{i:02d}.png"), img)
    out = tmp_path / "fisheye.yaml"
    rc = main(["calibrate", str(folder), "-o", str(out), "--squares", "5x7", "--square-size",
               "0.08", "--marker-size", "0.06", "--dict", spec.dictionary, "--fisheye"])
    assert rc == 0 and "fisheye" in capsys.readouterr().out
    est = read_calibration(out)
    assert est.model == "fisheye" and len(est.dist_coeffs) == 4
    assert abs(est.fx / cam.intrinsics.fx - 1) < 0.01
    assert abs(est.fy / cam.intrinsics.fy - 1) < 0.01
    xs, ys = np.meshgrid(np.linspace(0, 639, 33), np.linspace(0, 479, 25))
    uv = np.stack([xs.ravel(), ys.ravel()], axis=1)
    uv = uv[np.linalg.norm(uv - cam.K[:2, 2], axis=1) < 240]
    ideal = cam.intrinsics.undistort_points(uv)
    rays = np.c_[(ideal - cam.K[:2, 2]) / cam.K[0, 0], np.ones(len(uv))]
    d = np.linalg.norm(est.project_points(rays) - uv, axis=1)
    assert np.median(d) < 0.75 and d.max() < 1.0


@pytest.mark.real
def test_coverage_report_of_the_shipped_set_and_real_images(data_dir, tmp_path, capsys):
    """The shipped rendered set covers the image and tilts both ways: no warning. OpenCV's
    four real images (board in the middle, seen from above): the image's corners and
    left/right tilts are missing, and the warnings say so."""
    shipped = Path(__file__).resolve().parents[1] / "calib" / "charuco_720p"
    res = calibrate_charuco(open_frames(shipped),
                            CalibrationConfig((5, 7), 0.04, 0.03, "DICT_6X6_250"))
    rep = res.report
    assert rep.warnings == [] and rep.covered_fraction == 1.0
    assert [v.frame for v in rep.views] == res.frames
    assert max(v.yaw_deg for v in rep.views) > 20 and min(v.yaw_deg for v in rep.views) < -20
    assert all(0 < v.rms_px < 0.5 for v in rep.views)
    imgs = str(data_dir / "opencv_aruco" / "img_0[0-3].jpg")
    rc = main(["calibrate", imgs, "-o", str(tmp_path / "c.yaml"), "--square-size", "0.04",
               "--marker-size", "0.02", "--dict", "DICT_6X6_250"])
    out, err = capsys.readouterr()
    assert rc == 0 and "coverage: board corners reached" in out and "per-view RMS" in out
    assert "top-left, top-right, bottom-left, bottom-right corner(s)" in err
    assert "turn the board left/right" in err
    assert "turn the board up/down" not in err       # they are seen from above, 21-25 deg


def test_bad_view_named(tmp_path):
    from vision_artic.tracking.coverage import ViewReport, _coverage_warnings

    views = [ViewReport(i, 0.1, 24, 30.0, 25.0 * (-1) ** i, 25.0 * (-1) ** (i // 2))
             for i in range(8)]
    views[5].rms_px = 1.2
    grid = np.ones((5, 5), int)
    (warning,) = _coverage_warnings(grid, views)
    assert "frame 5 1.20 px" in warning


def test_video_examined_at_most_max_frames(tmp_path):
    shipped = sorted((Path(__file__).resolve().parents[1] / "calib" / "charuco_720p")
                     .glob("*.jpg"))
    video = tmp_path / "board.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30, (1280, 720))
    for f in shipped:
        writer.write(cv2.imread(str(f)))
    writer.release()
    res = calibrate_charuco(open_frames(video),
                            CalibrationConfig((5, 7), 0.04, 0.03, "DICT_6X6_250"),
                            max_frames=6)
    assert res.n_candidates == 6 and all(f % 3 == 0 for f in res.frames)
    assert abs(res.intrinsics.fx / 900 - 1) < 0.02


def test_frame_step_yields_every_kth_frame_unchanged(tmp_path):
    """FrameSource.step (calibrate's frame spacing on a long video): the frames yielded
    are the same as when reading every frame, for a video and for an image folder."""
    import cv2
    import numpy as np

    from vision_artic.io.mp4 import VideoWriter
    from vision_artic.io.video import open_frames

    rng = np.random.default_rng(0)
    images = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(10)]
    writer = VideoWriter(tmp_path / "v.mp4", 64, 48, 30.0)
    folder = tmp_path / "imgs"
    folder.mkdir()
    for k, img in enumerate(images):
        writer.write(img)
        cv2.imwrite(str(folder / f"{k:03d}.png"), img)
    writer.close()
    for src in (tmp_path / "v.mp4", folder):
        every = {i: img for i, _, img in open_frames(src)}
        frames = open_frames(src)
        frames.step = 3
        got = list(frames)
        assert [i for i, _, _ in got] == [0, 3, 6, 9]
        for i, t, img in got:
            assert np.array_equal(img, every[i]) and t == i / frames.fps


def _rolling_shutter(img: np.ndarray, shift_px: float) -> np.ndarray:
    """The image as a rolling shutter sees a board shaken sideways while it is read out
    (row ``y`` shifted by ``shift_px * sin(2 pi y / height)``), motion-blurred along x."""
    h, w = img.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    out = cv2.remap(img, xs - shift_px * np.sin(2 * np.pi * ys / h), ys, cv2.INTER_LINEAR)
    return cv2.filter2D(out, -1, np.full((1, 3), 1 / 3, np.float32))


def test_views_fitting_much_worse_are_left_out(tmp_path):
    """A rendered board video, three of its 20 views warped as by a rolling shutter and
    blurred: those three fit much worse than the rest, are left out of the final
    calibration (and named), and the focal length and principal point come out closer
    to the truth than with them."""
    from vision_artic.io.mp4 import VideoWriter
    from vision_artic.render import default_camera
    from vision_artic.render.charuco import CharucoSpec, render_charuco_views
    from vision_artic.tracking import calibrate as calib

    cam = default_camera(640, 360)
    spec = CharucoSpec()
    images, _ = render_charuco_views(cam, spec, n_views=20, seed=5, supersample=2)
    warped = (4, 11, 15)
    for k in warped:
        images[k] = _rolling_shutter(images[k], 3.0)
    video = tmp_path / "board.mp4"
    with VideoWriter(video, cam.width, cam.height, 30.0, crf=16) as w:
        for img in images:
            w.write(img)
    config = CalibrationConfig(spec.squares, spec.square_m, spec.marker_m, spec.dictionary)
    res = calibrate_charuco(open_frames(video), config)
    assert sorted(res.left_out) == list(warped), res.left_out
    assert not set(res.left_out) & set(res.frames)
    assert any("left out of the calibration" in w and "frame 15" in w
               for w in res.report.warnings)
    # the same views all kept: what the calibration was before views were left out
    keep = calib.BAD_VIEW_FACTOR
    try:
        calib.BAD_VIEW_FACTOR = np.inf
        kept = calibrate_charuco(open_frames(video), config)
    finally:
        calib.BAD_VIEW_FACTOR = keep
    assert kept.left_out == [] and kept.n_views == 20
    K = cam.K
    err = lambda r: np.abs(r.intrinsics.camera_matrix[[0, 0, 1], [0, 2, 2]]  # noqa: E731
                           - K[[0, 0, 1], [0, 2, 2]])
    assert err(res).max() < err(kept).max(), (err(res), err(kept))
    assert res.rms < kept.rms
