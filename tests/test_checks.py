"""Plausibility checks (vision_artic.checks): a marker size in millimetres, markers
beyond 20 m or behind the camera, a calibration of another image size,
--static-camera on a moving camera, a tracks file in millimetres. Each one gets a
warning line, or exit 2 with one line where nothing sensible can come out."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vision_artic import checks, sim
from vision_artic.cli.main import main
from vision_artic.core.part_tracks import PartTracks
from vision_artic.core.tracks import Tracks
from vision_artic.geometry import make_transforms
from vision_artic.io.calibration import write_calibration
from vision_artic.io.tracks import read_tracks, write_tracks
from vision_artic.render.camera import default_camera
from vision_artic.render.marker_images import render_markers_image

W, H = 320, 180


def _tracks(positions: np.ndarray, markers: np.ndarray | None = None) -> Tracks:
    n = len(positions)
    markers = np.zeros(n, np.int64) if markers is None else markers
    frames = np.arange(n) if len(set(markers)) == 1 else np.repeat(
        np.arange(n // 2), 2)
    return Tracks(frame=frames, time=frames / 30.0, marker=markers,
                  position=np.asarray(positions, float),
                  quat_xyzw=np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)), source="t.csv")


# ------------------------------------------------------------------------ marker sizes


def test_marker_size_problem():
    assert checks.marker_size_problem(0.141) is None
    assert checks.marker_size_problem({3: 0.05, 7: 0.1}) is None
    text = checks.marker_size_problem(141)
    assert "did you give millimetres?" in text and "marker_size_m 0.141" in text
    assert "2 mm wide" in checks.marker_size_problem(0.002)
    assert "--marker-sizes 50" in checks.marker_size_problem({3: 50}, "--marker-sizes")


def _facing(t):
    return make_transforms(Rotation.from_euler("x", 180, degrees=True), np.array([t]))[0]


def _video(path, camera, n=8):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (W, H))
    for i in range(n):
        w.write(render_markers_image(camera, [(3, 0.06, _facing([0.01 * i, 0, 0.6])),
                                              (5, 0.06, _facing([-0.1, 0.02 * i, 0.6]))],
                                     supersample=2, seed=i))
    w.release()
    return path


def test_marker_size_in_millimetres_exits_2_and_keeps_the_tracks(tmp_path, camera, calib,
                                                                capsys, caplog):
    """--marker-size 60 for a 6 cm marker: a warning before tracking, then the markers
    come out 600 m away: exit 2 with one line, tracks.csv written, no model."""
    video = _video(tmp_path / "v.avi", camera)
    out = tmp_path / "out"
    rc = main(["process", str(video), "--calib", str(calib), "--marker-size", "60",
               "-o", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert "did you give millimetres?" in caplog.text      # the warning line
    (last,) = err                                          # and the error line

    assert "error:" in last and "beyond 20 m" in last and "tracks.csv is written" in last
    assert "Traceback" not in "".join(err)
    assert len(read_tracks(out / "tracks.csv")) > 0 and not (out / "model.json").exists()


# ------------------------------------------------------------------------ distances


def test_distance_problem():
    near = _tracks(np.tile([0.1, 0.0, 1.5], (10, 1)))
    assert checks.distance_problem(near) is None
    far = _tracks(np.tile([0.1, 0.0, 200.0], (10, 1)))
    assert "beyond 20 m" in checks.distance_problem(far) and "0 (200 m)" in \
        checks.distance_problem(far)
    behind = _tracks(np.tile([0.1, 0.0, -1.0], (10, 1)))
    assert "behind the camera" in checks.distance_problem(behind)


def test_far_markers_warned_by_track(tmp_path, camera, calib, capsys, caplog):
    video = _video(tmp_path / "v.avi", camera)
    rc = main(["track", str(video), "--calib", str(calib), "--marker-size", "2",
               "-o", str(tmp_path / "t.csv"), "--no-progress"])
    err = capsys.readouterr().err + caplog.text
    assert rc == 0  # the tracks are what was asked for: warned, written
    assert "did you give millimetres?" in err and "beyond 20 m" in err


# ------------------------------------------------------------------------ calibration size


def test_calibration_of_another_image_size(tmp_path, camera, capsys):
    video = _video(tmp_path / "v.avi", camera, n=3)
    cal = tmp_path / "big.yaml"
    write_calibration(cal, default_camera(640, 480).intrinsics)
    rc = main(["process", str(video), "--calib", str(cal), "--marker-size", "0.06",
               "-o", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert "320x180" in err[0] and "640x480" in err[0] and "calibration" in err[0]


# ------------------------------------------------------------------------ moving camera


def _handheld(n: int, rng: np.random.Generator) -> np.ndarray:
    """A hand-held camera's motion (n, 4, 4): smooth turns of about 12 degrees about
    changing axes and shifts of about 8 cm."""
    t = np.linspace(0, 1, n)
    f, ph = rng.uniform(0.5, 2.0, 6), rng.uniform(0, 2 * np.pi, 6)
    w = np.sin(2 * np.pi * f[None] * t[:, None] + ph[None])
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.from_rotvec(np.deg2rad(12) * w[:, :3]).as_matrix()
    T[:, :3, 3] = 0.08 * w[:, 3:]
    return T


def _moved(tracks: Tracks, cam: np.ndarray) -> Tracks:
    M = np.tile(np.eye(4), (len(tracks), 1, 1))
    M[:, :3, :3] = Rotation.from_quat(tracks.quat_xyzw).as_matrix()
    M[:, :3, 3] = tracks.position
    M = cam[tracks.frame] @ M
    return Tracks(frame=tracks.frame, time=tracks.time, marker=tracks.marker,
                  position=M[:, :3, 3], quat_xyzw=Rotation.from_matrix(M[:, :3, :3]).as_quat(),
                  source="moving.csv")


@pytest.mark.parametrize("seed", [0, 1])
def test_moving_camera_problem(seed):
    """A microwave's door seen from a tripod (its one marker, or both parts) passes,
    with noise up to 2.3 degrees; the same seen by a hand-held camera is flagged."""
    s = sim.simulate("microwave", n_frames=150, seed=seed, noise=(0.005, 0.04))
    door = PartTracks.from_tracks(s.tracks.of_marker(1)).with_static_camera()
    both = PartTracks.from_tracks(s.tracks).with_static_camera()
    assert checks.moving_camera_problem(door) is None
    assert checks.moving_camera_problem(both) is None
    moved = _moved(s.tracks, _handheld(int(s.tracks.frame.max()) + 1,
                                      np.random.default_rng(seed)))
    text = checks.moving_camera_problem(PartTracks.from_tracks(moved.of_marker(1))
                                        .with_static_camera())
    assert text is not None and "the camera, or the whole object, moved" in text
    assert checks.moving_camera_problem(PartTracks.from_tracks(moved).with_static_camera())
    # without --static-camera there is nothing to check
    assert checks.moving_camera_problem(PartTracks.from_tracks(moved)) is None


def test_static_camera_on_a_moving_camera_warned_by_learn(tmp_path, capsys, caplog):
    s = sim.simulate("microwave", n_frames=120, seed=0, noise=(0.002, 0.01))
    moved = _moved(s.tracks.of_marker(1), _handheld(int(s.tracks.frame.max()) + 1,
                                                   np.random.default_rng(0)))
    path = tmp_path / "moving.csv"
    write_tracks(path, moved)
    rc = main(["learn", str(path), "-o", str(tmp_path / "m.json"), "--static-camera",
               "--max-dof", "1", "--repeats", "1", "--no-progress"])
    capsys.readouterr()
    assert rc == 0 and "--static-camera: every part moves freely" in caplog.text


# ------------------------------------------------------------------------ millimetres


def test_millimetre_tracks_exit_2(tmp_path, capsys):
    s = sim.simulate("microwave", n_frames=60, seed=0, noise=(0.002, 0.01))
    t = s.tracks
    assert checks.millimetre_problem(t) is None
    mm = Tracks(frame=t.frame, time=t.time, marker=t.marker, position=t.position * 1000,
                quat_xyzw=t.quat_xyzw, source="mm.csv")
    assert "look like millimetres" in checks.millimetre_problem(mm)
    one = mm.of_marker(1)
    assert "look like millimetres" in checks.millimetre_problem(one)
    path = tmp_path / "mm.csv"
    write_tracks(path, mm)
    write_tracks(tmp_path / "m.csv", t)
    for argv in (["learn", str(path), "-o", str(tmp_path / "m.json")],):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "mm.csv" in err[0] and "millimetres" in err[0]
    assert main(["learn", str(tmp_path / "m.csv"), "-o", str(tmp_path / "m.json"),
                 "--max-dof", "1", "--repeats", "1", "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(tmp_path / "m.json"), str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "millimetres" in err[0]


@pytest.mark.parametrize("text", ["1=inf", "1=nan", "1=-0.05", "1=0"])
def test_marker_sizes_must_be_positive_and_finite(text):
    from vision_artic.errors import VisionArticError
    from vision_artic.io.marker_text import parse_marker_sizes

    with pytest.raises(VisionArticError, match="size of id 1 must be a positive number"):
        parse_marker_sizes(text)
    assert parse_marker_sizes("1=0.05,7=0.1") == {1: 0.05, 7: 0.1}
