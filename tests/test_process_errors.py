"""`vision-artic process` on bad input: exit 2, one line, and what was computed is kept."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vision_artic.cli.main import main
from vision_artic.geometry import make_transforms
from vision_artic.io.tracks import read_tracks
from vision_artic.render.marker_images import render_markers_image

W, H = 320, 180


def _video(path, frames):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (W, H))
    assert w.isOpened()
    for f in frames:
        w.write(f)
    w.release()
    return path


def _facing(t):
    # a marker facing the camera: its z axis points back at it
    return make_transforms(Rotation.from_euler("x", 180, degrees=True), np.array([t]))[0]


def _args(video, calib, out):
    return ["process", str(video), "--calib", str(calib), "--marker-size", "0.06",
            "-o", str(out), "--no-progress", "--uncertainty-boot", "0"]


def test_missing_video(tmp_path, calib, capsys):
    assert main(_args(tmp_path / "nope.mp4", calib, tmp_path / "out")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope.mp4" in err[0]


def test_corrupt_video(tmp_path, calib, capsys):
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(np.random.default_rng(0).bytes(5000))
    assert main(_args(bad, calib, tmp_path / "out")) == 2
    err = capsys.readouterr().err
    assert "bad.mp4" in err and "Traceback" not in err


def test_unreadable_calibration(tmp_path, camera, capsys):
    video = _video(tmp_path / "v.avi", [np.full((H, W, 3), 128, np.uint8)] * 3)
    cal = tmp_path / "calib.yaml"
    cal.write_text("this: is: not: [opencv yaml")
    assert main(_args(video, cal, tmp_path / "out")) == 2
    assert "calib.yaml" in capsys.readouterr().err


def test_no_markers_in_view_keeps_the_tracks(tmp_path, calib, capsys):
    video = _video(tmp_path / "empty.avi", [np.full((H, W, 3), 128, np.uint8)] * 5)
    out = tmp_path / "out"
    assert main(_args(video, calib, out)) == 2
    assert "no markers" in capsys.readouterr().err
    assert len(read_tracks(out / "tracks.csv")) == 0  # written, with its header


def test_single_part_keeps_the_tracks(tmp_path, camera, calib, capsys):
    frames = [render_markers_image(camera, [(3, 0.06, _facing([0.01 * i, 0, 0.6]))],
                                   supersample=2, seed=i) for i in range(12)]
    out = tmp_path / "out"
    assert main(_args(_video(tmp_path / "one.avi", frames), calib, out)) == 2
    err = capsys.readouterr().err
    assert "only one part" in err and "--static-camera" in err and "Traceback" not in err
    t = read_tracks(out / "tracks.csv")
    assert t.markers == [3] and len(t) == 12
    assert not (out / "model.json").exists()


@pytest.mark.parametrize("command", ["process", "track"])
def test_truncated_video_keeps_the_tracks_so_far(tmp_path, camera, calib, capsys, caplog,
                                                  command):
    """The command, not the tracker, writes the tracks: on a video cut short it still
    writes those of the frames before the cut, then exits 2 naming the video."""
    frames = [render_markers_image(camera, [(3, 0.06, _facing([0.01 * i, 0, 0.6]))],
                                   supersample=2, seed=i) for i in range(12)]
    video = _video(tmp_path / "whole.avi", frames)
    data = video.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])
    out = tmp_path / "out"
    args = _args(cut, calib, out) if command == "process" else [
        "track", str(cut), "--calib", str(calib), "--marker-size", "0.06",
        "-o", str(out / "tracks.csv"), "--no-progress"]
    out.mkdir()
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "cut.avi" in err[-1] and "truncated or corrupt" in err[-1]
    t = read_tracks(out / "tracks.csv")
    assert t.markers == [3] and 2 <= t.n_frames < 12
    assert f"stopped early; {len(t)} observations so far written" in caplog.text


def test_tracks_written_once_smoothed(tmp_path, camera, calib, capsys, monkeypatch):
    """With smoothing, process writes tracks.csv once, the smoothed tracks (the markers
    are grouped on the raw ones), even when it stops at the grouping."""
    import vision_artic.io.tracks as tracks_io
    from vision_artic.tracking.smoothing import smooth_tracks

    frames = [render_markers_image(camera, [(3, 0.06, _facing([0.03 * np.sin(i / 3), 0, 0.6]))],
                                   supersample=2, noise=2.0, seed=i) for i in range(12)]
    video = _video(tmp_path / "one.avi", frames)
    written = []
    real = tracks_io.TracksWriter.__init__

    def counted(self, path, *args, **kwargs):
        written.append(path)
        real(self, path, *args, **kwargs)

    monkeypatch.setattr(tracks_io.TracksWriter, "__init__", counted)
    out = tmp_path / "out"
    assert main(_args(video, calib, out)) == 2
    assert "only one part" in capsys.readouterr().err
    assert written == [out / "tracks.csv"]
    smoothed = read_tracks(out / "tracks.csv")
    assert main([*_args(video, calib, tmp_path / "raw"), "--smoothing", "none"]) == 2
    raw = read_tracks(tmp_path / "raw" / "tracks.csv")
    assert len(raw) == len(smoothed) == 12
    assert not np.allclose(raw.matrices(), smoothed.matrices(), atol=1e-6, rtol=0)
    np.testing.assert_allclose(smoothed.matrices(), smooth_tracks(raw).matrices(), atol=1e-6)
