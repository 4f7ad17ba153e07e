"""Calibration files as users have them: OpenCV YAML and XML, ROS camera_info YAML."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from vision_artic.cli.main import main
from vision_artic.core.camera import CameraIntrinsics
from vision_artic.errors import VisionArticError
from vision_artic.io.calibration import read_calibration, write_calibration

ROOT = Path(__file__).resolve().parents[1]

#: A ROS camera_info file as ROS camera_calibration (calibrator.py) writes it: K and P
#: through numpy.array2string, D with "%8f".
ROS_PLUMB_BOB = """\
image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [634.18063,   0.     , 320.3346 ,
           0.     , 633.67453, 239.18936,
           0.     ,   0.     ,   1.     ]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.371823, 0.142862, 0.000843, -0.000716, 0.000000]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1., 0., 0.,
         0., 1., 0.,
         0., 0., 1.]
projection_matrix:
  rows: 3
  cols: 4
  data: [634.18063,   0.     , 320.3346 ,   0.     ,
           0.     , 633.67453, 239.18936,   0.     ,
           0.     ,   0.     ,   1.     ,   0.     ]
"""


def _ros_yaml(K, D, model, size=(1280, 960), cols=None):
    """A camera_info YAML in ROS camera_calibration's layout (``cols`` overrides D's)."""
    def mat(x, precision):
        text = np.array2string(np.asarray(x), precision=precision, suppress_small=True,
                               separator=", ")
        return "[" + text.replace("[", "").replace("]", "").replace("\n", "\n        ") + "]"

    D = np.asarray(D, dtype=float)
    return "\n".join([
        f"image_width: {size[0]}", f"image_height: {size[1]}", "camera_name: fisheye_cam",
        "camera_matrix:", "  rows: 3", "  cols: 3", "  data: " + mat(K, 5),
        f"distortion_model: {model}",
        "distortion_coefficients:", "  rows: 1", f"  cols: {cols or D.size}",
        "  data: [" + ", ".join(f"{x:8f}" for x in D) + "]",
        "rectification_matrix:", "  rows: 3", "  cols: 3", "  data: " + mat(np.eye(3), 8),
        "projection_matrix:", "  rows: 3", "  cols: 4",
        "  data: " + mat(np.c_[K, np.zeros(3)], 5), ""])


FISHEYE_K = np.array([[388.9211, 0.0, 641.3372], [0.0, 389.1021, 478.8874], [0.0, 0.0, 1.0]])
FISHEYE_D = [0.031245, -0.012467, 0.004318, -0.001102]


def test_round_trip(tmp_path):
    cam = CameraIntrinsics(np.array([[900, 0, 640], [0, 901, 360], [0, 0, 1.0]]),
                           [-0.05, 0.01, 0, 0, 0], 1280, 720, rms=0.2)
    write_calibration(tmp_path / "c.yaml", cam)
    back = read_calibration(tmp_path / "c.yaml")
    np.testing.assert_allclose(back.camera_matrix, cam.camera_matrix)
    np.testing.assert_allclose(back.dist_coeffs, cam.dist_coeffs)
    assert (back.width, back.height, back.rms) == (1280, 720, 0.2)
    assert back.model == "pinhole"
    assert "distortion_model" not in (tmp_path / "c.yaml").read_text()


def test_fisheye_round_trip(tmp_path):
    cam = CameraIntrinsics(FISHEYE_K, FISHEYE_D, 1280, 960, rms=0.31, model="fisheye")
    write_calibration(tmp_path / "f.yaml", cam)
    text = (tmp_path / "f.yaml").read_text()
    assert text.startswith("%YAML") and "distortion_model: equidistant" in text
    back = read_calibration(tmp_path / "f.yaml")
    assert back.model == "fisheye"
    np.testing.assert_array_equal(back.camera_matrix, cam.camera_matrix)
    np.testing.assert_array_equal(back.dist_coeffs, cam.dist_coeffs)
    assert (back.width, back.height, back.rms) == (1280, 960, 0.31)


@pytest.mark.parametrize("name", ["ost.yaml", "camera_info.txt", "head_camera"])
def test_ros_plumb_bob_any_extension(tmp_path, name):
    p = tmp_path / name
    p.write_text(ROS_PLUMB_BOB)
    cam = read_calibration(p)
    assert cam.model == "pinhole" and (cam.width, cam.height) == (640, 480)
    np.testing.assert_array_equal(cam.camera_matrix, [[634.18063, 0, 320.3346],
                                                      [0, 633.67453, 239.18936], [0, 0, 1]])
    np.testing.assert_array_equal(cam.dist_coeffs, [-0.371823, 0.142862, 0.000843, -0.000716, 0])
    assert cam.rms is None


@pytest.mark.parametrize("model", ["equidistant", "fisheye"])
def test_ros_equidistant(tmp_path, model):
    p = tmp_path / "fisheye.yaml"
    p.write_text(_ros_yaml(FISHEYE_K, FISHEYE_D, model))
    cam = read_calibration(p)
    assert cam.model == "fisheye" and (cam.width, cam.height) == (1280, 960)
    np.testing.assert_allclose(cam.camera_matrix, FISHEYE_K, atol=1e-5)
    np.testing.assert_allclose(cam.dist_coeffs, FISHEYE_D, atol=1e-6)


def test_ros_rational_polynomial_with_cols_5(tmp_path):
    """Older ROS writers put cols: 5 whatever the count: the data decide."""
    D = [0.52, -0.11, 0.0004, -0.0002, 0.004, 0.88, 0.02, 0.01]
    p = tmp_path / "wide.yaml"
    p.write_text(_ros_yaml(FISHEYE_K, D, "rational_polynomial", cols=5))
    cam = read_calibration(p)
    assert cam.model == "pinhole"
    np.testing.assert_allclose(cam.dist_coeffs, D, atol=1e-6)


def test_ros_without_distortion_model_is_plumb_bob(tmp_path):
    p = tmp_path / "old.yaml"
    p.write_text(ROS_PLUMB_BOB.replace("distortion_model: plumb_bob\n", ""))
    assert read_calibration(p).model == "pinhole"


def test_opencv_xml(tmp_path):
    K = np.array([[812.5, 0, 639.2], [0, 811.9, 361.7], [0, 0, 1.0]])
    D = np.array([[0.081, -0.154, 0.0012, -0.0007, 0.061]])
    for name in ["camera.xml", "camera.yaml"]:  # the content decides, not the extension
        p = tmp_path / name
        fs = cv2.FileStorage(str(tmp_path / "w.xml"), cv2.FILE_STORAGE_WRITE)
        fs.write("calibration_time", "Tue 03 Mar 2026 10:12:44")
        fs.write("image_width", 1280)
        fs.write("image_height", 720)
        fs.write("camera_matrix", K)
        fs.write("distortion_coefficients", D)
        fs.write("rms", 0.27)
        fs.release()
        (tmp_path / "w.xml").rename(p)
        assert p.read_text().startswith("<?xml")
        cam = read_calibration(p)
        np.testing.assert_array_equal(cam.camera_matrix, K)
        np.testing.assert_array_equal(cam.dist_coeffs, D.ravel())
        assert (cam.width, cam.height, cam.rms, cam.model) == (1280, 720, 0.27, "pinhole")


def test_opencv_sample_fisheye_model_flag(tmp_path):
    """OpenCV's calibration sample marks a fisheye calibration with fisheye_model: 1."""
    p = tmp_path / "out_camera_data.xml"
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 1280)
    fs.write("image_height", 960)
    fs.write("flags", 0)
    fs.write("fisheye_model", 1)
    fs.write("camera_matrix", FISHEYE_K)
    fs.write("distortion_coefficients", np.array(FISHEYE_D).reshape(4, 1))
    fs.release()
    cam = read_calibration(p)
    assert cam.model == "fisheye"
    np.testing.assert_array_equal(cam.dist_coeffs, FISHEYE_D)


def _drop(text, key):
    """``text`` without the top-level ``key`` (and its indented block)."""
    out, skipping = [], False
    for line in text.splitlines(keepends=True):
        if line.startswith(f"{key}:"):
            skipping = True
            continue
        if skipping and line.startswith(" "):
            continue
        skipping = False
        out.append(line)
    return "".join(out)


def _opencv_yaml(tmp_path):
    write_calibration(tmp_path / "full.yaml", CameraIntrinsics(
        np.array([[900, 0, 640], [0, 900, 360], [0, 0, 1.0]]), [-0.05, 0.01, 0, 0, 0], 1280, 720))
    return (tmp_path / "full.yaml").read_text()


@pytest.mark.parametrize("kind", ["ros", "opencv"])
@pytest.mark.parametrize("key", ["image_width", "image_height", "camera_matrix",
                                 "distortion_coefficients"])
def test_partial_files_name_the_missing_key(tmp_path, kind, key):
    full = ROS_PLUMB_BOB if kind == "ros" else _opencv_yaml(tmp_path)
    p = tmp_path / "partial.yaml"
    p.write_text(_drop(full, key))
    with pytest.raises(VisionArticError, match=f"{key} missing") as ei:
        read_calibration(p)
    assert str(p) in str(ei.value) and "\n" not in str(ei.value)
    if key.startswith("image_"):
        assert "add image_width and image_height" in str(ei.value)


@pytest.mark.parametrize("key", ["camera_matrix", "distortion_coefficients"])
def test_ros_matrix_without_data(tmp_path, key):
    lines = ROS_PLUMB_BOB.splitlines(keepends=True)
    start = lines.index(f"{key}:\n")
    end = next(i for i in range(start + 1, len(lines)) if not lines[i].startswith(" "))
    data = next(i for i in range(start, end) if lines[i].startswith("  data:"))
    p = tmp_path / "nodata.yaml"
    p.write_text("".join(lines[:data] + lines[end:]))
    with pytest.raises(VisionArticError, match=f"{key}.data missing"):
        read_calibration(p)


@pytest.mark.parametrize("text, match", [
    ("this: is: not: [opencv yaml", "not a readable"),
    ("%YAML:1.0\n---\nimage_width: 640\n", "camera_matrix missing"),
    ("%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n"
     "   rows: 3\n   cols: 3\n   dt: d\n   data: [ -1., 0., 320., 0., 500., 240., 0., 0., 1. ]\n"
     "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n"
     "   data: [ 0., 0., 0., 0., 0. ]\n", "focal lengths must be positive"),
    ("<?xml version=\"1.0\"?>\n<opencv_storage>\n<image_width>640", "not a readable OpenCV XML"),
    ("- 1\n- 2\n", "not a readable"),
    (ROS_PLUMB_BOB.replace("plumb_bob", "fov"), "distortion_model 'fov' not supported"),
    (ROS_PLUMB_BOB.replace("0.000000]", "0.000000, 0.1, 0.2]"), "pinhole camera takes 4, 5"),
    (_ros_yaml(FISHEYE_K, FISHEYE_D + [0.0], "equidistant"), "fisheye camera takes 4"),
    (ROS_PLUMB_BOB.replace("0.     , 320.3346 ,\n", "0.     ,\n"), "camera_matrix must be 3x3"),
    (ROS_PLUMB_BOB.replace("image_width: 640", "image_width: wide"), "image_width must be"),
    (ROS_PLUMB_BOB.replace("-0.371823", "x"), "distortion_coefficients.data must be"),
])
def test_bad_calibration_files(tmp_path, text, match):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    with pytest.raises(VisionArticError, match=match) as ei:
        read_calibration(p)
    assert str(p) in str(ei.value)


def test_binary_file(tmp_path):
    p = tmp_path / "video.mp4"
    p.write_bytes(b"\x00\x00\x00\x18ftypmp42" + bytes(range(256)) * 4)
    with pytest.raises(VisionArticError, match="not a readable calibration"):
        read_calibration(p)


def test_missing(tmp_path):
    with pytest.raises(VisionArticError, match="not found"):
        read_calibration(tmp_path / "none.yaml")


def test_track_with_a_partial_calibration_exits_2(tmp_path, capsys):
    bad = tmp_path / "ost.yaml"
    bad.write_text(_drop(ROS_PLUMB_BOB, "distortion_coefficients"))
    assert main(["track", str(tmp_path / "video.mp4"), "--calib", str(bad),
                 "--marker-size", "0.06", "-o", str(tmp_path / "t.csv")]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: distortion_coefficients missing" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("rel", ["calib/camera_720p.yaml", "videos/cabinet/calib.yaml",
                                 "videos/garage_door/calib.yaml", "videos/microwave/calib.yaml",
                                 "videos/table_on_floor/calib.yaml",
                                 "videos/yard_stick/calib.yaml"])
def test_shipped_calibrations(rel):
    cam = read_calibration(ROOT / rel)
    assert (cam.model, cam.width, cam.height) == ("pinhole", 1280, 720)
    assert cam.fx == cam.fy == 900.0
    np.testing.assert_allclose(cam.dist_coeffs, [-0.05, 0.01, 0, 0, 0])


@pytest.mark.real
def test_real_opencv_calibrations(data_dir):
    charuco = read_calibration(data_dir / "opencv_aruco" / "tutorial_camera_charuco.yml")
    assert (charuco.model, charuco.width, charuco.height) == ("pinhole", 640, 480)
    np.testing.assert_allclose([charuco.fx, charuco.fy, charuco.cx, charuco.cy],
                               [452.51, 456.77, 317.70, 277.75], atol=0.01)
    np.testing.assert_allclose(charuco.dist_coeffs,
                               [0.12137, -1.08547, 1.18e-4, -4.62e-4, 2.95426], atol=1e-5)
    video = read_calibration(data_dir / "aruco_video" / "intrinsics.yml")
    assert (video.model, video.width, video.height) == ("pinhole", 640, 480)
    np.testing.assert_array_equal(video.camera_matrix, [[628.158, 0, 324.099],
                                                        [0, 628.156, 260.908], [0, 0, 1]])
    np.testing.assert_array_equal(video.dist_coeffs,
                                  [0.0995485, -0.206384, 0.00754589, 0.00336531, 0])


@pytest.mark.real
def test_real_test_description_is_no_calibration(data_dir):
    """duckietown's test_info.yaml lists several cameras' K: not a calibration file."""
    with pytest.raises(VisionArticError, match="camera_matrix missing"):
        read_calibration(data_dir / "duckietown" / "test_info.yaml")
