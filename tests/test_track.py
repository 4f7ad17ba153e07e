"""track_video and `vision-artic track` on rendered sequences with ground truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from test_detect import camera_720p, pose, render_markers

from vision_artic.cli.main import main
from vision_artic.core.params import ParameterError
from vision_artic.core.track_config import DetectorConfig, TrackConfig
from vision_artic.errors import VisionArticError
from vision_artic.geometry import pose_errors
from vision_artic.io.calibration import write_calibration
from vision_artic.io.tracks import read_tracks, write_tracks
from vision_artic.io.video import open_frames
from vision_artic.render import Rasterizer, default_camera, render_markers_image
from vision_artic.tracking.detect import detect_markers
from vision_artic.tracking.track import MarkerTracker, _CopyNumbering, track_video

N_FRAMES = 16
SIZE = 0.06


def _gt(i: int) -> list[tuple[int, float, np.ndarray]]:
    """Markers 1 and 2 at about 1 m, marker 3 at 2 m, 4 at 3 m; all swinging slowly."""
    a = 20 * np.sin(2 * np.pi * i / N_FRAMES)
    return [
        (1, SIZE, pose((-0.15, 0.02, 1.0), (15 + 0.5 * a, a, 10 + i))),
        (2, SIZE, pose((0.15, -0.05, 1.05), (-25, 0.7 * a, -30 + 2 * i))),
        (3, SIZE, pose((0.25, 0.15, 2.0), (a, 10, 5 * i))),
        (4, SIZE, pose((-0.6, -0.2, 3.0), (35, -0.5 * a, 90))),
    ]


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    """A 720p PNG sequence (16 frames) of four markers, its camera and ground truth."""
    cam = default_camera()
    d = tmp_path_factory.mktemp("seq")
    rast = Rasterizer(cam, 2)
    frames = []
    for i in range(N_FRAMES):
        img = render_markers_image(cam, _gt(i), supersample=2, noise=1.0, seed=i,
                                   rasterizer=rast)
        cv2.imwrite(str(d / f"frame_{i:04d}.png"), img)
        frames.append(img)
    calib = d / "calib.yaml"
    write_calibration(calib, cam.intrinsics)
    return cam, d, calib, frames


def _errors(tracks, marker):
    t = tracks.of_marker(marker)
    gt = np.array([dict((m, T) for m, _, T in _gt(f))[marker] for f in t.frame])
    dp, dr = pose_errors(t.matrices(), gt)
    return t.frame, dp, np.degrees(dr)


def test_track_accuracy_and_columns(sequence):
    cam, folder, _, _ = sequence
    tracks = track_video(open_frames(folder), cam.intrinsics, TrackConfig(marker_size_m=SIZE),
                         progress=False)
    # every visible marker in every frame
    for m in (1, 2, 3, 4):
        assert sorted(tracks.of_marker(m).frame.tolist()) == list(range(N_FRAMES)), m
    for m, pos_mm, rot_deg in [(1, 1.0, 0.3), (2, 1.0, 0.3), (3, 2.0, 0.6)]:
        _, dp, dr = _errors(tracks, m)
        assert np.median(dp) * 1e3 < pos_mm, (m, np.median(dp))
        assert np.median(dr) < rot_deg, (m, np.median(dr))
    # no flip left anywhere, also for the 3 m marker
    for m in (1, 2, 3, 4):
        assert np.max(_errors(tracks, m)[2]) < 5.0, m
    for col in ["c0x", "c3y", "reproj_err", "ambiguity"]:
        assert col in tracks.extra
    assert np.all((tracks.extra["ambiguity"] >= 0) & (tracks.extra["ambiguity"] <= 1))
    assert np.allclose(tracks.time, tracks.frame / 30.0)
    assert np.all(np.isfinite(tracks.quat_xyzw))


def test_allow_list_and_sizes(sequence):
    cam, folder, _, _ = sequence
    cfg = TrackConfig(marker_size_m=None, marker_sizes={1: SIZE, 3: SIZE, 9: 0.1})
    tracks = track_video(open_frames(str(folder / "frame_000[0-3].png")), cam.intrinsics, cfg,
                         progress=False)
    assert tracks.markers == [1, 3] and tracks.n_frames == 4
    # a wrong size scales the distance: 2x size reads 2x as far
    cfg2 = TrackConfig(marker_size_m=SIZE, marker_sizes={1: 2 * SIZE}, allowed_ids={1, 2})
    t2 = track_video(open_frames(str(folder / "frame_0000.png")),
                     cam.intrinsics, cfg2, progress=False)
    assert t2.markers == [1, 2]
    z1 = t2.of_marker(1).position[0, 2]
    assert abs(z1 - 2.0) < 0.01


def test_cli_track_writes_contract_csv(sequence, tmp_path):
    cam, folder, calib, _ = sequence
    out = tmp_path / "tracks.csv"
    rc = main(["track", str(folder), "--calib", str(calib), "--dict", "DICT_APRILTAG_36h11",
               "--marker-size", str(SIZE), "-o", str(out), "--ids", "1,2",
               "--no-progress"])
    assert rc == 0
    header = out.read_text().splitlines()[0].split(",")
    assert header[:10] == "frame,time,marker,tx,ty,tz,qx,qy,qz,qw".split(",")
    assert header[10:] == [f"c{i}{a}" for i in range(4) for a in "xy"] + ["reproj_err",
                                                                         "ambiguity"]
    t = read_tracks(out)
    assert t.markers == [1, 2] and t.n_frames == N_FRAMES


@pytest.mark.parametrize("args, message", [
    (["--marker-size", "0.06", "--dict", "DICT_NOPE"], "--dict must be a marker dictionary"),
    ([], "--marker-size must be given"),
    (["--marker-size", "0.06", "--marker-sizes", "3:0.05"], "marker-sizes"),
    (["--marker-size", "-1"], "--marker-size must be a number > 0"),
    (["--marker-size", "0.06", "--ids", "a,b"], "--ids"),
    # the settings' own constraints, named by the option whose dest is the field
    (["--marker-size", "0.06", "--fps", "-1"], "--fps must be a number > 0 or None, got -1"),
    (["--marker-size", "0.06", "--max-view-angle", "120"],
     "--max-view-angle must be a number in (0, 90], got 120"),
    (["--marker-size", "0.06", "--min-confidence", "2"], "--min-confidence must be a number"),
    (["--marker-size", "0.06", "--max-bit-error", "-0.5"], "--max-bit-error must be"),
])
def test_cli_bad_arguments(sequence, tmp_path, capsys, args, message):
    _, folder, calib, _ = sequence
    rc = main(["track", str(folder), "--calib", str(calib), "-o", str(tmp_path / "t.csv"),
               *args])
    assert rc == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_bad_inputs(sequence, tmp_path, capsys):
    cam, folder, calib, _ = sequence
    out = str(tmp_path / "t.csv")
    assert main(["track", str(tmp_path / "nope.mp4"), "--calib", str(calib),
                 "--marker-size", "0.06", "-o", out]) == 2
    assert "no such video" in capsys.readouterr().err
    assert main(["track", str(folder), "--calib", str(tmp_path / "no.yaml"),
                 "--marker-size", "0.06", "-o", out]) == 2
    assert "calibration file not found" in capsys.readouterr().err
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"\x00not a video" * 100)
    assert main(["track", str(bad), "--calib", str(calib), "--marker-size", "0.06",
                 "-o", out]) == 2
    assert "cannot open" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(VisionArticError, match="no image files"):
        open_frames(empty)
    # calibration of another image size
    small = cam.scaled(640, 360)
    with pytest.raises(VisionArticError, match="calibration is for 640x360"):
        track_video(open_frames(folder),
                    small.intrinsics, TrackConfig(marker_size_m=SIZE), progress=False)


def test_truncated_video_keeps_tracks(sequence, tmp_path):
    cam, _, _, frames = sequence
    video = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30, (cam.width,
                                                                         cam.height))
    for f in frames:
        w.write(f)
    w.release()
    data = video.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])
    out = tmp_path / "partial.csv"
    with pytest.raises(VisionArticError, match="truncated or corrupt"):
        track_video(open_frames(cut),
                    cam.intrinsics, TrackConfig(marker_size_m=SIZE), progress=False,
                    on_stop=lambda so_far: write_tracks(out, so_far))
    t = read_tracks(out)
    assert 2 <= t.n_frames < N_FRAMES and 1 in t.markers
    # the whole video tracks fine and gives the video's frame count
    full = track_video(open_frames(video),
                       cam.intrinsics, TrackConfig(marker_size_m=SIZE, allowed_ids={1}),
                       progress=False)
    assert full.n_frames == N_FRAMES


def test_interrupt_keeps_tracks(sequence, tmp_path):
    cam, folder, _, _ = sequence
    out = tmp_path / "int.csv"
    seen = []

    def on_frame(i, image, det):
        seen.append((i, len(det)))
        if i == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        track_video(open_frames(folder),
                    cam.intrinsics, TrackConfig(marker_size_m=SIZE, allowed_ids={1}),
                    progress=False, on_frame=on_frame,
                    on_stop=lambda so_far: write_tracks(out, so_far))
    t = read_tracks(out)
    assert t.frame.tolist() == [0, 1, 2, 3, 4]
    assert seen[0] == (0, 1)


def test_prefetched_frames_match_and_stop_cleanly():
    """The background decoder yields the same frames in order and stops on an early break."""
    import threading
    from pathlib import Path

    video = Path(__file__).resolve().parents[1] / "videos" / "cabinet" / "video.mp4"
    if not video.is_file():
        pytest.skip("shipped video absent")
    src = open_frames(video)
    direct = []
    src.prefetch = 0
    for i, _, img in src:
        direct.append(img)
        if i == 4:
            break
    src.prefetch = 2
    for i, _, img in src:
        assert np.array_equal(img, direct[i])
        if i == 4:
            break
    assert not any(t.name == "frame-reader" and t.is_alive() for t in threading.enumerate())


def test_grey_frames_from_the_reader(sequence):
    """``FrameSource.gray`` yields OpenCV's grey conversion of each frame (videos and
    images), and track_video's tracks (grey frames from the reader) equal those of the
    BGR frames it hands ``on_frame``."""
    from pathlib import Path

    cam, folder, _, frames = sequence
    video = Path(__file__).resolve().parents[1] / "videos" / "cabinet" / "video.mp4"
    for source in (folder, video):
        bgr, grey = open_frames(source), open_frames(source)
        grey.gray = True
        for (i, _, a), (j, _, b) in zip(bgr, grey, strict=False):
            assert i == j and b.shape == a.shape[:2] and b.dtype == np.uint8
            assert np.array_equal(b, cv2.cvtColor(a, cv2.COLOR_BGR2GRAY))
            if i == 3:
                break
    seen, given = [], []
    config = TrackConfig(marker_size_m=SIZE)
    add_frame = MarkerTracker.add_frame

    def spy(self, i, t, image):
        given.append(image.ndim)
        return add_frame(self, i, t, image)

    MarkerTracker.add_frame = spy
    try:
        fast = track_video(open_frames(folder), cam.intrinsics, config, progress=False)
    finally:
        MarkerTracker.add_frame = add_frame
    assert given == [2] * len(frames)  # the tracker is handed grey frames
    slow = track_video(open_frames(folder), cam.intrinsics, config, progress=False,
                       on_frame=lambda i, image, det: seen.append(image.shape))
    assert len(seen) == len(frames) and all(len(shape) == 3 for shape in seen)
    assert np.array_equal(fast.matrices(), slow.matrices()) and len(fast) > 0


@pytest.mark.parametrize("config, message", [
    (TrackConfig(marker_size_m=SIZE, detector=DetectorConfig(refinement="magic")),
     "DetectorConfig.refinement must be one of .*, got 'magic'"),
    (TrackConfig(marker_size_m=SIZE, detector=DetectorConfig(profile="slow")),
     "DetectorConfig.profile must be one of .*, got 'slow'"),
    (TrackConfig(marker_size_m=SIZE, detector=DetectorConfig(min_marker_perimeter_rate=0)),
     "min_marker_perimeter_rate must be a number in \\(0, 4\\)"),
    (TrackConfig(marker_size_m=SIZE, detector=DetectorConfig(min_confidence=1.5)),
     "min_confidence"),
    (TrackConfig(marker_size_m=SIZE, dictionary="DICT_NOPE"),
     "TrackConfig.dictionary must be a marker dictionary name, got 'DICT_NOPE'"),
    (TrackConfig(marker_size_m=SIZE, smoothing="kalman"),
     "TrackConfig.smoothing must be one of 'auto', 'none', 'cv', got 'kalman'"),
    # fields the tracker once took unchecked
    (TrackConfig(marker_size_m=SIZE, max_reproj_err_px=0.0),
     "TrackConfig.max_reproj_err_px must be a number > 0, got 0.0"),
    (TrackConfig(marker_size_m=SIZE, max_reproj_err_px=float("nan")), "max_reproj_err_px"),
    (TrackConfig(marker_size_m=SIZE, max_view_angle_deg=95.0),
     "TrackConfig.max_view_angle_deg must be a number in \\(0, 90\\], got 95.0"),
    (TrackConfig(marker_size_m=SIZE, max_view_angle_deg=-1), "max_view_angle_deg"),
    (TrackConfig(marker_size_m=SIZE, max_gap_frames=0),
     "TrackConfig.max_gap_frames must be an integer >= 1, got 0"),
    (TrackConfig(marker_size_m=SIZE, max_gap_frames=2.5), "max_gap_frames"),
    (TrackConfig(marker_size_m=SIZE, fps=0.0), "TrackConfig.fps must be a number > 0 or None"),
    (TrackConfig(marker_size_m=SIZE, fps=float("inf")), "TrackConfig.fps"),
    (TrackConfig(marker_size_m=SIZE, marker_sizes={3: -0.05}), "TrackConfig.marker_sizes"),
    (TrackConfig(marker_size_m=SIZE, allowed_ids={"a"}), "TrackConfig.allowed_ids"),
    (TrackConfig(marker_size_m=SIZE, sigma_rot_rad=0.0), "sigma_rot_rad"),
    (TrackConfig(marker_size_m=SIZE, detector="fast"), "TrackConfig.detector"),
    (TrackConfig(marker_size_m=SIZE, sigma_px=0.0), "sigma_px"),
    (TrackConfig(marker_size_m=SIZE, sigma_blur=-1.0), "sigma_blur"),
    (TrackConfig(), "no marker size"),
])
def test_library_validates_config(sequence, config, message):
    """track_video itself rejects bad settings, with one line, before reading a frame."""
    cam, folder, _, _ = sequence
    with pytest.raises(VisionArticError, match=message) as ei:
        track_video(open_frames(folder), cam.intrinsics, config, progress=False)
    assert "\n" not in str(ei.value) and "--" not in str(ei.value)  # no CLI flag
    assert isinstance(ei.value, ParameterError)


def test_cli_defaults_are_the_configs():
    from vision_artic.cli.main import build_parser
    from vision_artic.cli.track import config_from_args

    args = build_parser().parse_args(["track", "in.mp4", "--calib", "c.yaml", "-o", "t.csv",
                                      "--marker-size", str(SIZE)])
    assert config_from_args(args) == TrackConfig(marker_size_m=SIZE)


def _quads(*centres, side=20.0):
    h = side / 2
    return np.array([[[x - h, y - h], [x + h, y - h], [x + h, y + h], [x - h, y + h]]
                     for x, y in centres])


def test_copy_numbering_keeps_each_copy_on_its_track():
    """An id seen once is itself; when a second copy appears the first keeps its number,
    copies follow their image positions (not their order), a vanished copy's number is
    freed after max_gap_frames and a copy far from every known one takes a new number."""
    n = _CopyNumbering(n_ids=250, max_gap_frames=2)
    assert n.numbers(0, 7, _quads((100, 100))) == [7]
    assert n.numbers(1, 7, _quads((105, 100))) == [7]
    # a second copy to the left: the first keeps 7 though the new one comes first
    assert n.numbers(2, 7, _quads((40, 100), (110, 100))) == [257, 7]
    assert n.numbers(3, 7, _quads((115, 102), (45, 98))) == [7, 257]
    # only the left copy is seen: it keeps its number
    assert n.numbers(4, 7, _quads((50, 98))) == [257]
    # a copy 10 sides from both known ones is a third copy
    assert n.numbers(5, 7, _quads((300, 300), (55, 98))) == [507, 257]
    # copy 0 was last seen in frame 3: after 2 more frames its number is free again
    assert n.numbers(6, 7, _quads((60, 98), (300, 300), (600, 400))) == [257, 507, 7]
    # other ids are numbered on their own
    assert n.numbers(6, 8, _quads((100, 100))) == [8]


@pytest.mark.slow
def test_snapshot_resolves_to_the_same_tracks_while_tracking_goes_on():
    """A MarkerTracker's snapshot (what live hands its learning process) finishes into the
    tracks finish() gives at that moment, pickled or not, and later frames do not leak in."""
    import pickle

    from vision_artic.core.track_config import TrackConfig
    from vision_artic.render import default_camera, render_markers_image
    from vision_artic.tracking.track import MarkerTracker

    cam = default_camera()
    tracker = MarkerTracker(cam.intrinsics, TrackConfig(marker_size_m=0.06), kind="video")
    for i in range(12):
        T = pose((0.05 * np.sin(i / 3), 0.0, 1.0), (15 + i, 10, 5 * i))
        image = render_markers_image(cam, [(1, 0.06, T)], supersample=2, seed=i)
        tracker.add_frame(i, i / 30, image)
        if i == 7:
            snap, at_7 = tracker.snapshot(), tracker.finish()
    assert snap.last_frame == 7 and len(at_7) == 8
    for tracks in (snap.finish(), pickle.loads(pickle.dumps(snap)).finish()):
        assert np.array_equal(tracks.frame, at_7.frame)
        assert np.allclose(tracks.position, at_7.position)
        assert np.allclose(tracks.quat_xyzw, at_7.quat_xyzw)
    assert len(tracker.finish()) == 12


def test_lost_track_looked_for_where_it_was_last_seen():
    """A small marker seen in frame 0, hidden in frame 1 (another marker stays in view),
    too small for the whole image's pass in frame 2: read there around its frame-0 quad."""
    cam = camera_720p()
    big = (1, SIZE, pose((-0.3, 0.0, 1.0), (5, 5, 0)))
    small = [(3, SIZE, pose((0.1, 0.05, 3.0), (60, 10, 20 + 7 * k))) for k in (0, 1)]
    images = [render_markers(cam, [big, small[0]], noise=1.5, blur=0.5, seed=0),
              render_markers(cam, [big], noise=1.5, blur=0.5, seed=0),
              render_markers(cam, [big, small[1]], noise=1.5, blur=0.5, seed=1)]
    tracker = MarkerTracker(cam, TrackConfig(marker_size_m=SIZE), kind="video")
    seen = [tracker.add_frame(i, i / 30, img)[0].ids.tolist() for i, img in enumerate(images)]
    assert seen == [[1, 3], [1], [1, 3]]
    # around the last frame's quads alone it is missed
    frame1 = detect_markers(images[1], tracker.detector)
    assert 3 not in detect_markers(images[2], tracker.detector, hints=frame1.corners,
                                   search_rejected=False).ids
