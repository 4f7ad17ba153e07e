"""The tracker's online resolution against the former whole-sequence one, and what it
holds on a long sequence (rows counted, not memory: that is
``benchmarks/resource_limits.py``'s)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_detect import camera_720p, marker_corners_3d, pose, project
from whole_sequence import Recorder, online_tracks, whole_sequence_tracks

from vision_artic.core.track_config import TrackConfig
from vision_artic.core.tracks import Tracks
from vision_artic.io.tracks import write_tracks
from vision_artic.tracking import online
from vision_artic.tracking.online import Collector
from vision_artic.tracking.poses import PoseCandidates, estimate_pose

VIDEOS = __import__("pathlib").Path(__file__).resolve().parents[1] / "videos"


def _csv(tmp_path, tracks: Tracks, name: str) -> bytes:
    write_tracks(tmp_path / name, tracks)
    return (tmp_path / name).read_bytes()


def _ambiguous_observations(n: int, seed: int) -> list[tuple]:
    """Seeded views of two markers: marker 4 tilts through head-on and back (the two
    solutions swap and nearly tie there), marker 9 drifts at a grazing 50 degrees;
    noisy corners, a gap of 40 frames in marker 4's track."""
    rng = np.random.default_rng(seed)
    cam = camera_720p()
    rec = Recorder()
    for i in range(n):
        tilt = 25.0 * np.sin(2 * np.pi * i / 300)
        for m, T in ((4, pose((0.1 * np.sin(i / 90), 0.02, 1.6), (tilt, 4.0, 3.0))),
                     (9, pose((-0.25, 0.1 * np.cos(i / 70), 2.0), (50.0, 10.0 + i / 50, 0.0)))):
            if m == 4 and 200 <= i < 240:
                continue
            uv = project(cam, T, marker_corners_3d(0.06)) + rng.normal(0, 0.15, (4, 2))
            rec.add(i, i / 30, m, estimate_pose(uv, 0.06, cam), uv)
    return rec.rows


@pytest.mark.parametrize("smoothing", ["none", "cv"])
def test_ambiguous_render_gives_the_whole_sequence_csv(tmp_path, smoothing):
    """Tracks shorter than a block come out byte for byte as resolved over the whole
    sequence, with and without smoothing."""
    rows = _ambiguous_observations(600, seed=1)
    config = TrackConfig(marker_size_m=0.06, smoothing=smoothing)
    ref = whole_sequence_tracks(rows, config, "seq")
    got = online_tracks(rows, config)
    assert len(got) > 1000
    assert np.unique(ref.extra["ambiguity"] > 0.9).size == 2  # near-ties in there
    assert _csv(tmp_path, got, "online.csv") == _csv(tmp_path, ref, "whole.csv")


@pytest.mark.parametrize("smoothing", ["none", "cv"])
def test_blocks_resolve_as_the_whole_sequence_viterbi(monkeypatch, smoothing):
    """Over many blocks the ambiguity is the whole-sequence Viterbi's (the noise level and
    the smoothing window per block): the same poses."""
    monkeypatch.setattr(online, "BLOCK", 150)
    rows = _ambiguous_observations(700, seed=2)
    config = TrackConfig(marker_size_m=0.06, smoothing=smoothing)
    ref = whole_sequence_tracks(rows, config, "seq", noise_block=150)
    got = online_tracks(rows, config)
    assert np.array_equal(got.frame, ref.frame) and np.array_equal(got.marker, ref.marker)
    assert np.allclose(got.position, ref.position, rtol=0, atol=1e-9)
    assert np.allclose(np.abs(np.sum(got.quat_xyzw * ref.quat_xyzw, axis=1)), 1.0, atol=1e-9)


def test_shipped_video_tracks_are_the_whole_sequence_ones(tmp_path, monkeypatch):
    """`vision-artic track` on a shipped video (smoothing "cv", rows written as they are
    finished): the CSV byte for byte as resolved over the whole sequence from the same
    observations and written at once."""
    from vision_artic.cli.main import main

    d = VIDEOS / "cabinet"
    if not (d / "video.mp4").is_file():
        pytest.skip("videos/cabinet not shipped")
    rec = Recorder()
    add = Collector.add

    def spy(self, frame, t, marker, cand, corners):
        rec.add(frame, t, marker, cand, corners)
        add(self, frame, t, marker, cand, corners)

    monkeypatch.setattr(Collector, "add", spy)
    info = json.loads((d / "ground_truth.json").read_text())
    sizes = ",".join(f"{k}={v}" for k, v in info["marker_sizes"].items())
    out = tmp_path / "online.csv"
    assert main(["track", str(d / "video.mp4"), "--calib", str(d / "calib.yaml"), "--dict",
                 info["dictionary"], "--marker-sizes", sizes, "-o", str(out),
                 "--no-progress"]) == 0
    config = TrackConfig(dictionary=info["dictionary"], smoothing="cv",
                         marker_sizes={int(k): float(v) for k, v in info["marker_sizes"].items()})
    ref = whole_sequence_tracks(rec.rows, config, str(d / "video.mp4"))
    assert len(ref) > 500
    assert out.read_bytes() == _csv(tmp_path, ref, "whole.csv")


def _facing(t: np.ndarray, sign: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec((np.pi + sign * 0.3, 0.0, 0.0)).as_matrix()
    T[:3, 3] = t
    return T


def test_collector_holds_a_bounded_number_of_rows(monkeypatch):
    """On a sequence of thirty blocks (two markers in every frame, a third seen briefly
    at the start, a fourth now and then, one of them hidden for a while) the collector
    holds at most a few blocks of observations per marker at any time, and every row
    comes out once, in (frame, marker) order, to the sink alone (nothing kept)."""
    block = 50
    monkeypatch.setattr(online, "BLOCK", block)
    monkeypatch.setattr(online, "CLOSE_AFTER_FRAMES", block)
    monkeypatch.setattr(online, "MAX_LAG", 2 * block)
    monkeypatch.setattr(online, "SPAN_FRAMES", 2 * block)
    out: list[Tracks] = []
    c = Collector(TrackConfig(marker_size_m=0.05, smoothing="cv"), "video", "long",
                  sink=out.append, keep=False)
    corners = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    n_frames, held, added = 30 * block, [], 0
    for i in range(n_frames):
        for m in (3, 7, 12, 20):
            if (m == 12 and i > 30) or (m == 7 and 500 <= i < 750) or \
                    (m == 20 and i % 40 > 2):
                continue
            t = np.array([0.1 * m + 1e-4 * i, 0.0, 1.0])
            cand = PoseCandidates(np.stack([_facing(t, -1), _facing(t, 1)]),
                                  np.array([0.1, 0.4]))
            c.add(i, i / 30, m, cand, corners + 0.01 * i + 20 * m)
            added += 1
        c.advance(i)
        held.append(c.held)
    bound = 4 * (3 * block + online.KEEP_BEHIND)  # markers x (blocks + look-back)
    assert max(held) <= bound < added / 4
    assert len(c.close()) == 0  # nothing kept
    rows = Tracks.concatenate(out)
    assert len(rows) == added
    order = np.lexsort((rows.marker, rows.frame))
    assert np.array_equal(order, np.arange(len(rows)))
    assert np.allclose(rows.extra["reproj_err"], 0.1)  # the true branch throughout
