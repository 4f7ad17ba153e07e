"""Property-based tests (hypothesis) of every reader of a file a user hands the tool.

For each format: files generated valid read back equal to what was written; files
generated broken (truncated at any offset, bytes flipped, lines deleted, duplicated or
swapped, a number replaced by nan / inf / 1e300 / text) either read (the damage was
harmless) or raise the project's one error type, :class:`VisionArticError`, naming the
file, and never anything else. Examples are few and inputs small: the whole set is meant
to stay within seconds.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError
from vision_artic.io.calibration import read_calibration, write_calibration
from vision_artic.io.model_file import model_from_dict, read_model_dict
from vision_artic.io.tracks import read_tracks, write_tracks
from vision_artic.io.tum import read_tum_body

#: Few examples each, no deadline (a loaded 2-core machine), temp dirs shared safely; the
#: same examples on every run (CI must not pass or fail by draw: the seeded fuzz
#: benchmark, benchmarks/fuzz_inputs.py, explores further).
FEW = settings(max_examples=25, deadline=None, database=None, derandomize=True,
               suppress_health_check=[HealthCheck.function_scoped_fixture,
                                      HealthCheck.too_slow])
SOME = settings(FEW, max_examples=40)
REPLACEMENTS = ["nan", "NaN", "inf", "-inf", "Infinity", "1e300", "-1e300", "abc", "", "-1"]
NUMBER = re.compile(rb"-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")


# --------------------------------------------------------------------------- mutations


@st.composite
def text_mutation(draw, data: bytes) -> bytes:
    """One mutation of a text file's bytes."""
    kind = draw(st.sampled_from(["truncate", "flip", "delete", "duplicate", "swap", "number"]))
    lines = data.split(b"\n")
    if kind == "truncate":
        return data[:draw(st.integers(0, max(len(data) - 1, 0)))]
    if kind == "flip":
        b = bytearray(data)
        i = draw(st.integers(0, len(b) - 1))
        b[i] ^= 1 << draw(st.integers(0, 7))
        return bytes(b)
    if kind in ("delete", "duplicate", "swap"):
        i = draw(st.integers(0, len(lines) - 1))
        if kind == "delete":
            del lines[i]
        elif kind == "duplicate":
            lines.insert(i, lines[i])
        else:
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        return b"\n".join(lines)
    numbers = list(NUMBER.finditer(data))
    m = numbers[draw(st.integers(0, len(numbers) - 1))]
    new = draw(st.sampled_from(REPLACEMENTS)).encode()
    return data[:m.start()] + new + data[m.end():]


@st.composite
def binary_mutation(draw, data: bytes) -> bytes:
    """One mutation of a binary file: truncated, bytes flipped, zero-length or text."""
    kind = draw(st.sampled_from(["truncate", "truncate", "flip", "zero", "text"]))
    if kind == "truncate":
        return data[:draw(st.integers(0, len(data) - 1))]
    if kind == "flip":
        b = bytearray(data)
        for i in draw(st.lists(st.integers(0, len(b) - 1), min_size=1, max_size=16)):
            b[i] ^= 0xFF
        return bytes(b)
    if kind == "zero":
        return b""
    return b"not what the name says\n" * draw(st.integers(1, 20))


def _reads_or_names_the_file(read, path: Path) -> object | None:
    """``read(path)``'s result, or None when it raised VisionArticError naming ``path``;
    any other exception fails the test."""
    try:
        return read(path)
    except VisionArticError as exc:
        assert str(path) in str(exc), exc
        assert "\n" not in str(exc).strip(), exc
        return None


# --------------------------------------------------------------------------- tracks CSV

finite = st.floats(-10, 10, allow_nan=False, width=32)


@st.composite
def tracks_strategy(draw) -> Tracks:
    n_markers = draw(st.integers(1, 3))
    n_frames = draw(st.integers(1, 6))
    markers = draw(st.lists(st.integers(0, 10_000), min_size=n_markers, max_size=n_markers,
                            unique=True))
    frame = np.repeat(np.arange(n_frames), n_markers)
    marker = np.tile(markers, n_frames)
    n = len(frame)
    pos = np.array(draw(st.lists(st.tuples(finite, finite, finite), min_size=n, max_size=n)))
    quat = Rotation.random(n, random_state=draw(st.integers(0, 2**31))).as_quat()
    return Tracks(frame=frame, time=frame / 30.0, marker=marker, position=pos,
                  quat_xyzw=quat, source="generated")


@FEW
@given(tracks=tracks_strategy())
def test_tracks_read_back_equal(tracks, tmp_path_factory):
    p = tmp_path_factory.mktemp("t") / "tracks.csv"
    write_tracks(p, tracks)
    back = read_tracks(p)
    t = tracks.sorted()
    assert np.array_equal(back.frame, t.frame) and np.array_equal(back.marker, t.marker)
    np.testing.assert_allclose(back.position, t.position, rtol=1e-8, atol=1e-12)
    # the same rotation (q and -q alike), normalised
    dots = np.abs(np.sum(back.quat_xyzw * t.quat_xyzw, axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-7)


@SOME
@given(data=st.data(), tracks=tracks_strategy())
def test_broken_tracks_raise_our_error_naming_the_file(data, tracks, tmp_path_factory):
    p = tmp_path_factory.mktemp("t") / "tracks.csv"
    write_tracks(p, tracks)
    p.write_bytes(data.draw(text_mutation(p.read_bytes())))
    _reads_or_names_the_file(read_tracks, p)


def test_text_in_a_number_is_refused(tmp_path):
    p = tmp_path / "tracks.csv"
    p.write_text("frame,time,marker,tx,ty,tz,qx,qy,qz,qw\n0,0,1,0.1,abc,1,0,0,0,1\n")
    with pytest.raises(VisionArticError, match=re.escape(str(p)) + ".*not a number"):
        read_tracks(p)


# --------------------------------------------------------------------------- TUM files


def _write_tum(path: Path, t: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> None:
    rows = np.column_stack([t, pos, quat])
    path.write_text("# timestamp tx ty tz qx qy qz qw\n"
                    + "\n".join(" ".join(repr(float(v)) for v in r) for r in rows) + "\n")


@st.composite
def tum_strategy(draw):
    n = draw(st.integers(1, 8))
    t = np.cumsum(draw(st.lists(st.floats(0.001, 1.0), min_size=n, max_size=n))) + 1e9
    pos = np.array(draw(st.lists(st.tuples(finite, finite, finite), min_size=n, max_size=n)))
    quat = Rotation.random(n, random_state=draw(st.integers(0, 2**31))).as_quat()
    return t, pos, quat


@FEW
@given(body=tum_strategy())
def test_tum_reads_back_equal(body, tmp_path_factory):
    t, pos, quat = body
    p = tmp_path_factory.mktemp("tum") / "door.txt"
    _write_tum(p, t, pos, quat)
    b = read_tum_body(p)
    assert b.name == "door"
    np.testing.assert_allclose(b.time, t, rtol=1e-12)
    np.testing.assert_allclose(b.position, pos, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(b.quat_xyzw * quat, axis=1)), 1.0, atol=1e-9)


@SOME
@given(data=st.data(), body=tum_strategy())
def test_broken_tum_raise_our_error_naming_the_file(data, body, tmp_path_factory):
    p = tmp_path_factory.mktemp("tum") / "door.txt"
    _write_tum(p, *body)
    p.write_bytes(data.draw(text_mutation(p.read_bytes())))
    _reads_or_names_the_file(lambda q: read_tum_body(q), p)


# --------------------------------------------------------------------------- ROS bags


def _bag(path: Path, kind: str, t: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> None:
    """A bag of PoseStamped on /door (parent frame 'world')."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_typestore

    ros1 = kind == "ros1"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    T = store.types
    msgtype = "geometry_msgs/msg/PoseStamped"
    writer = Writer1(path) if ros1 else Writer2(path, version=9,
                                                 storage_plugin=StoragePlugin.SQLITE3)
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    with writer:
        conn = writer.add_connection("/door", msgtype, typestore=store)
        for i, (ti, p, q) in enumerate(zip(t, pos, quat, strict=True)):
            sec, nsec = int(ti), int(round((ti - int(ti)) * 1e9))
            stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
            header = (T["std_msgs/msg/Header"](seq=i, stamp=stamp, frame_id="world") if ros1
                      else T["std_msgs/msg/Header"](stamp=stamp, frame_id="world"))
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
                orientation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))
            msg = T[msgtype](header=header, pose=pose)
            writer.write(conn, sec * 10**9 + nsec, serialize(msg, msgtype))


BAGS = settings(FEW, max_examples=8)


@BAGS
@given(kind=st.sampled_from(["ros1", "ros2"]), body=tum_strategy())
def test_bags_read_back_equal(kind, body, tmp_path_factory):
    from vision_artic.io.rosbag import read_rosbag_bodies

    t, pos, quat = body
    p = tmp_path_factory.mktemp("bag") / ("poses.bag" if kind == "ros1" else "poses")
    _bag(p, kind, t, pos, quat)
    (b,) = read_rosbag_bodies([p])
    np.testing.assert_allclose(b.time, np.round(t, 9), rtol=1e-12)
    np.testing.assert_allclose(b.position, pos, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(b.quat_xyzw * quat, axis=1)), 1.0, atol=1e-9)


@BAGS
@given(data=st.data(), kind=st.sampled_from(["ros1", "ros2"]), body=tum_strategy())
def test_broken_bags_raise_our_error_naming_the_bag(data, kind, body, tmp_path_factory):
    from vision_artic.io.rosbag import read_rosbag_bodies

    p = tmp_path_factory.mktemp("bag") / ("poses.bag" if kind == "ros1" else "poses")
    _bag(p, kind, *body)
    target = p if kind == "ros1" else next(p.glob("*.db3"))
    if kind == "ros2" and data.draw(st.booleans()):
        target = p / "metadata.yaml"
        target.write_bytes(data.draw(text_mutation(target.read_bytes())))
    else:
        target.write_bytes(data.draw(binary_mutation(target.read_bytes())))
    _reads_or_names_the_file(lambda q: read_rosbag_bodies([q]), p)


# --------------------------------------------------------------------------- calibration


@st.composite
def camera_strategy(draw) -> CameraIntrinsics:
    w, h = draw(st.integers(16, 4000)), draw(st.integers(16, 4000))
    fx, fy = draw(st.floats(10, 5000)), draw(st.floats(10, 5000))
    cx, cy = draw(st.floats(0, w)), draw(st.floats(0, h))
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    fisheye = draw(st.booleans())
    n = 4 if fisheye else draw(st.sampled_from([4, 5, 8]))
    D = np.array(draw(st.lists(st.floats(-0.5, 0.5), min_size=n, max_size=n)))
    return CameraIntrinsics(K, D, w, h, None, model="fisheye" if fisheye else "pinhole")


def _write_ros_camera_info(path: Path, cam: CameraIntrinsics) -> None:
    D = cam.dist_coeffs.ravel()
    path.write_text("\n".join([
        f"image_width: {cam.width}", f"image_height: {cam.height}", "camera_name: cam",
        "camera_matrix:", "  rows: 3", "  cols: 3",
        "  data: [" + ", ".join(repr(float(v)) for v in cam.camera_matrix.ravel()) + "]",
        f"distortion_model: {'equidistant' if cam.is_fisheye else 'plumb_bob'}",
        "distortion_coefficients:", "  rows: 1", f"  cols: {D.size}",
        "  data: [" + ", ".join(repr(float(v)) for v in D) + "]", ""]))


def _write_xml(path: Path, cam: CameraIntrinsics) -> None:
    import cv2

    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", cam.width)
    fs.write("image_height", cam.height)
    fs.write("camera_matrix", cam.camera_matrix)
    fs.write("distortion_coefficients", cam.dist_coeffs.reshape(1, -1))
    if cam.is_fisheye:
        fs.write("distortion_model", "equidistant")
    fs.release()


WRITERS = {"calib.yaml": write_calibration, "calib.xml": _write_xml,
           "camera_info.yaml": _write_ros_camera_info}


@SOME
@given(cam=camera_strategy(), name=st.sampled_from(sorted(WRITERS)))
def test_calibrations_read_back_equal(cam, name, tmp_path_factory):
    p = tmp_path_factory.mktemp("cal") / name
    WRITERS[name](p, cam)
    back = read_calibration(p)
    assert (back.width, back.height, back.model) == (cam.width, cam.height, cam.model)
    np.testing.assert_allclose(back.camera_matrix, cam.camera_matrix, rtol=1e-12)
    np.testing.assert_allclose(back.dist_coeffs.ravel(), cam.dist_coeffs.ravel(), rtol=1e-12,
                               atol=1e-15)


@settings(SOME, max_examples=80)
@given(data=st.data(), cam=camera_strategy(), name=st.sampled_from(sorted(WRITERS)))
def test_broken_calibrations_raise_our_error_naming_the_file(data, cam, name,
                                                            tmp_path_factory):
    p = tmp_path_factory.mktemp("cal") / name
    WRITERS[name](p, cam)
    p.write_bytes(data.draw(text_mutation(p.read_bytes())))
    cam2 = _reads_or_names_the_file(read_calibration, p)
    if cam2 is not None:  # what reads is a camera: finite, 3x3, positive focal lengths
        assert np.all(np.isfinite(cam2.camera_matrix)) and cam2.camera_matrix.shape == (3, 3)
        assert cam2.camera_matrix[0, 0] > 0 and cam2.camera_matrix[1, 1] > 0


@pytest.mark.parametrize("edit, match", [
    (lambda s: s.replace("0., 0., 1. ]", "0., 0. ]"), "camera_matrix.*holds 8 values"),
    (lambda s: s.replace("rows: 3", "rows: x", 1), "camera_matrix.*'rows'"),
    (lambda s: s.replace("900.,", "ab,", 1), "camera_matrix.*not a number"),
    (lambda s: s.replace("900.,", ".Nan,", 1), "not finite"),
    (lambda s: s.replace("dt: d", "dt: q", 1), "'dt'"),
])
def test_calibration_matrix_errors_name_file_and_key(tmp_path, edit, match):
    shipped = Path(__file__).resolve().parents[1] / "calib" / "camera_720p.yaml"
    p = tmp_path / "cam.yaml"
    p.write_text(edit(shipped.read_text()))
    with pytest.raises(VisionArticError, match=re.escape(str(p)) + ".*" + match):
        read_calibration(p)


# --------------------------------------------------------------------------- MODEL.json


@pytest.fixture(scope="module")
def model_file(tmp_path_factory) -> Path:
    """A learned drawer (one prismatic link) as MODEL.json."""
    from test_cli_learn import _drawer_tracks

    from vision_artic.cli.main import main

    d = tmp_path_factory.mktemp("model")
    write_tracks(d / "drawer.csv", _drawer_tracks(n=30))
    assert main(["learn", str(d / "drawer.csv"), "-o", str(d / "model.json"), "--repeats",
                 "1", "--no-progress"]) == 0
    return d / "model.json"


def test_model_reads_back_equal(model_file, tmp_path):
    from vision_artic.io.model_file import model_to_dict, write_model

    d = read_model_dict(model_file)
    p = tmp_path / "again.json"
    write_model(p, model_from_dict(d))
    again = read_model_dict(p)
    assert [(lk["type"], lk["dof"]) for lk in again["links"]] == [
        (lk["type"], lk["dof"]) for lk in d["links"]]
    for a, b in zip(again["links"], d["links"], strict=True):
        np.testing.assert_allclose(a["params"]["axis"], b["params"]["axis"], atol=1e-9)
        assert a["fit"] == b["fit"]
    assert model_to_dict(model_from_dict(again))["parts"] == d["parts"]


def _leaves(x, path=()):
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _leaves(v, (*path, i))
    yield path


JUNK = [float("nan"), float("inf"), 1e300, -1.0, 0, "text", None, [], {}, [1.0, 2.0], True]


@SOME
@given(data=st.data())
def test_broken_models_raise_our_error_naming_the_file(data, model_file, tmp_path_factory):
    """Text mutations, and JSON ones: a value anywhere replaced by junk, a list element
    deleted or duplicated."""
    p = tmp_path_factory.mktemp("m") / "model.json"
    raw = model_file.read_bytes()
    if data.draw(st.booleans()):
        p.write_bytes(data.draw(text_mutation(raw)))
    else:
        d = json.loads(raw)
        paths = [q for q in _leaves(d) if q]
        where = data.draw(st.sampled_from(paths))
        parent = d
        for k in where[:-1]:
            parent = parent[k]
        op = data.draw(st.sampled_from(["junk", "delete", "duplicate"]))
        if op == "junk" or not isinstance(parent, list):
            if op == "delete":
                del parent[where[-1]]
            else:
                parent[where[-1]] = data.draw(st.sampled_from(JUNK))
        elif op == "delete":
            del parent[where[-1]]
        else:
            parent.insert(where[-1], parent[where[-1]])
        p.write_text(json.dumps(d))
    d = _reads_or_names_the_file(read_model_dict, p)
    if d is not None:  # what validates rebuilds, or fails in our words
        try:
            model_from_dict(d, source=str(p))
        except VisionArticError as exc:
            assert str(p) in str(exc)


# --------------------------------------------------------------------------- option syntax


@FEW
@given(sizes=st.dictionaries(st.integers(0, 10_000), st.floats(1e-4, 10), min_size=1,
                             max_size=5))
def test_marker_sizes_read_back_equal(sizes):
    from vision_artic.io.marker_text import parse_marker_sizes

    text = ",".join(f"{k}={v!r}" for k, v in sizes.items())
    assert parse_marker_sizes(text) == sizes


@SOME
@given(text=st.text(alphabet="0123456789=,.-e xna", max_size=20))
def test_marker_sizes_text_parses_or_is_refused_in_our_words(text):
    from vision_artic.io.marker_text import parse_marker_sizes

    try:
        out = parse_marker_sizes(text, "--marker-sizes")
    except VisionArticError as exc:
        assert "--marker-sizes" in str(exc)
    else:
        assert all(isinstance(k, int) and v > 0 for k, v in out.items())


@st.composite
def list_lines(draw):
    n = draw(st.integers(1, 4))
    lines = []
    for i in range(n):
        settings_ = {}
        if draw(st.booleans()):
            settings_["marker-size"] = draw(st.floats(1e-3, 1.0))
        if draw(st.booleans()):
            settings_["dict"] = draw(st.sampled_from(["DICT_4X4_50", "DICT_APRILTAG_36h11"]))
        lines.append((f"videos/v{i}.mp4", settings_))
    return lines


@FEW
@given(lines=list_lines())
def test_list_files_read_back_equal(lines, tmp_path_factory):
    from vision_artic.batch import read_list_file

    d = tmp_path_factory.mktemp("list")
    text = "# videos\n" + "\n".join(
        " ".join([v, *(f"{k}={val!r}" if isinstance(val, float) else f"{k}={val}"
                       for k, val in s.items())]) for v, s in lines) + "\n"
    (d / "videos.txt").write_text(text)
    jobs = read_list_file(d / "videos.txt")
    assert [Path(j.video) for j in jobs] == [(d / v).absolute() for v, _ in lines]
    assert [j.marker_size_m for j in jobs] == [s.get("marker-size") for _, s in lines]
    assert [j.dictionary for j in jobs] == [s.get("dict") for _, s in lines]


@SOME
@given(data=st.data(), lines=list_lines())
def test_broken_list_files_raise_our_error_naming_the_file(data, lines, tmp_path_factory):
    from vision_artic.batch import read_list_file

    d = tmp_path_factory.mktemp("list")
    text = "\n".join(" ".join([v, *(f"{k}={val}" for k, val in s.items())])
                     for v, s in lines) + "\n"
    p = d / "videos.txt"
    p.write_bytes(data.draw(text_mutation(text.encode())))
    jobs = _reads_or_names_the_file(read_list_file, p)
    for j in jobs or []:
        assert j.marker_size_m is None or (np.isfinite(j.marker_size_m) and j.marker_size_m > 0)


# --------------------------------------------------------------------------- .rrd, videos


@pytest.fixture(scope="module")
def rendered(tmp_path_factory) -> dict[str, Path]:
    """A 0.5 s microwave at 320x180, its tracks' recording, and its frames as PNG."""
    import cv2

    from vision_artic.cli.main import main

    d = tmp_path_factory.mktemp("rendered")
    assert main(["render", "microwave", "-o", str(d), "--seconds", "0.5", "--width", "320",
                 "--height", "180"]) == 0
    gt = json.loads((d / "ground_truth.json").read_text())
    assert main(["track", str(d / "video.mp4"), "--calib", str(d / "calib.yaml"), "--dict",
                 gt["dictionary"], "--marker-size", "0.05", "-o", str(d / "t.csv"), "--rrd",
                 str(d / "rec.rrd"), "--no-progress"]) == 0
    (d / "frames").mkdir()
    cap = cv2.VideoCapture(str(d / "video.mp4"))
    i = 0
    while True:
        ok, img = cap.read()
        if not ok:
            break
        cv2.imwrite(str(d / "frames" / f"{i:03d}.png"), img)
        i += 1
    return {"dir": d, "video": d / "video.mp4", "rrd": d / "rec.rrd", "frames": d / "frames",
            "n": i}


def test_recording_reads(rendered):
    from vision_artic.recording.reader import read_recording_summary

    summary = read_recording_summary(rendered["rrd"])
    assert summary  # holds what track logged


@settings(FEW, max_examples=15)
@given(data=st.data())
def test_broken_recordings_raise_our_error_naming_the_file(data, rendered, tmp_path_factory):
    from vision_artic.recording.isolated import inspect_recording

    p = tmp_path_factory.mktemp("rrd") / "rec.rrd"
    p.write_bytes(data.draw(binary_mutation(rendered["rrd"].read_bytes())))
    _reads_or_names_the_file(inspect_recording, p)  # as `inspect` reads: in a child


def _all_frames(path: Path) -> int:
    from vision_artic.io.video import open_frames

    return sum(1 for _ in open_frames(path))


def test_video_and_image_folder_read_every_frame(rendered):
    assert _all_frames(rendered["video"]) == rendered["n"] > 0
    assert _all_frames(rendered["frames"]) == rendered["n"]


@settings(FEW, max_examples=15)
@given(data=st.data())
def test_broken_videos_raise_our_error_naming_the_file(data, rendered, tmp_path_factory,
                                                       capfd):
    """Truncated at any offset, bytes flipped, zero-length, a text file named .mp4: the
    frames before the damage, then our one line; nothing from FFmpeg on the stderr."""
    p = tmp_path_factory.mktemp("vid") / "video.mp4"
    p.write_bytes(data.draw(binary_mutation(rendered["video"].read_bytes())))
    capfd.readouterr()
    n = _reads_or_names_the_file(_all_frames, p)
    assert n is None or n > 0
    assert capfd.readouterr().err == ""  # C-level stderr included


@settings(FEW, max_examples=10)
@given(data=st.data())
def test_broken_images_in_a_folder_raise_our_error_naming_the_image(data, rendered,
                                                                   tmp_path_factory):
    d = tmp_path_factory.mktemp("imgs") / "frames"
    shutil.copytree(rendered["frames"], d)
    victim = d / f"{data.draw(st.integers(0, rendered['n'] - 1)):03d}.png"
    victim.write_bytes(data.draw(binary_mutation(victim.read_bytes())))
    try:
        n = _all_frames(d)
    except VisionArticError as exc:
        assert str(victim) in str(exc) or str(d) in str(exc), exc
    else:
        assert n == rendered["n"]


# --------------------------------------------------------------------------- size limits


@pytest.mark.parametrize("reader, name", [("tracks", "t.csv"), ("tum", "t.txt")])
def test_files_beyond_the_row_limit_are_refused_in_one_line(tmp_path, monkeypatch, reader,
                                                            name):
    """The limit is lowered here; benchmarks/resource_limits.py measures the real one on a
    10-million-row file (refused, memory bounded)."""
    import vision_artic.io.tracks as tracks_mod
    import vision_artic.io.tum as tum_mod

    monkeypatch.setattr(tracks_mod, "MAX_TRACKS_ROWS", 50)
    monkeypatch.setattr(tum_mod, "MAX_TRACKS_ROWS", 50)
    p = tmp_path / name

    def write(n: int) -> None:
        if reader == "tracks":
            p.write_text("frame,time,marker,tx,ty,tz,qx,qy,qz,qw\n" + "".join(
                f"{i},{i / 30},1,0,0,1,0,0,0,1\n" for i in range(n)))
        else:
            p.write_text("".join(f"{1 + i / 30} 0 0 1 0 0 0 1\n" for i in range(n)))

    read = read_tracks if reader == "tracks" else read_tum_body
    write(50)
    assert len(read(p).time) == 50
    write(51)
    with pytest.raises(VisionArticError, match=re.escape(str(p)) + ": more than 50 "):
        read(p)
