"""``process`` groups and learns on a bounded sample of a long video's rows (whole
chunks of consecutive frames, spread over the video) while tracks.csv and the recording
get every row: memory stays flat in the video's length."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest

from vision_artic.core.tracks import Tracks
from vision_artic.tracking.frame_sample import FrameSample

ROOT = Path(__file__).resolve().parents[1]


def rows(frames: range, markers: int = 3) -> Tracks:
    f = np.repeat(np.arange(frames.start, frames.stop), markers)
    m = np.tile(np.arange(markers), len(frames))
    return Tracks(f, f / 30.0, m, np.c_[f, m, f * 0.0] * 1.0, None, source="s")


def test_every_row_while_the_video_fits():
    s = FrameSample(max_frames=1000, chunk_frames=100)
    for a in range(0, 1000, 37):
        s.add(rows(range(a, min(a + 37, 1000))))
    assert not s.thinned
    np.testing.assert_array_equal(s.tracks().frame, np.repeat(np.arange(1000), 3))


@pytest.mark.parametrize("n_frames", [1001, 4321, 20000])
def test_a_longer_video_keeps_whole_chunks_spread_over_it(n_frames):
    s = FrameSample(max_frames=1000, chunk_frames=100)
    for a in range(0, n_frames, 64):  # batches that straddle chunks
        s.add(rows(range(a, min(a + 64, n_frames))))
    t = s.tracks()
    assert s.thinned and s.n_frames == n_frames
    kept = np.unique(t.frame // 100)
    assert len(kept) <= 10 and s.n_frames_kept <= 1000  # bounded
    assert np.all(kept % s.stride == 0)
    for c in kept:  # each kept chunk whole: every frame, every marker
        want = np.arange(100 * c, min(100 * c + 100, n_frames))
        np.testing.assert_array_equal(np.unique(t.frame[t.frame // 100 == c]), want)
    assert np.sum(t.frame // 100 == kept[0]) == 300
    # spread: from the start to the last stride of the video
    assert kept[0] == 0 and (kept[-1] + s.stride) * 100 >= n_frames
    assert len(kept) > 5  # not thinned more than needed
    assert np.all(np.diff(t.frame) >= 0)


@pytest.mark.slow
def test_process_learns_on_a_sample_and_writes_every_row(tmp_path, monkeypatch, caplog):
    """The cabinet video with a sample of half its frames: no finished row is kept in
    memory, tracks.csv and the recording hold every row, the model is learned on the
    sample (whole chunks), and is right."""
    import vision_artic.tracking.frame_sample as fs
    from vision_artic.core.process_config import ProcessConfig
    from vision_artic.core.track_config import TrackConfig
    from vision_artic.io.calibration import read_calibration
    from vision_artic.io.tracks import read_tracks
    from vision_artic.pipeline import process_video
    from vision_artic.recording.reader import read_tracks_from_recording
    from vision_artic.sim.truth import compare_with_truth

    d = ROOT / "videos" / "cabinet"
    gt = json.loads((d / "ground_truth.json").read_text())
    n = int(gt["n_frames"])
    from vision_artic.tracking import online

    def kept(self, rows):
        raise AssertionError("a finished row was kept in memory")

    monkeypatch.setattr(online.RowStore, "add", kept)  # the code before kept every one
    monkeypatch.setattr(fs, "MAX_FRAMES", n // 2)
    monkeypatch.setattr(fs, "CHUNK_FRAMES", n // 12)
    sizes = {int(k): float(v) for k, v in gt["marker_sizes"].items()}
    config = ProcessConfig(track=TrackConfig(dictionary=gt["dictionary"],
                                             marker_sizes=sizes))
    config.learn.selection.repeats = 1
    config.learn.uncertainty.n_boot = 0
    with caplog.at_level(logging.WARNING):
        res = process_video(d / "video.mp4", read_calibration(ROOT / "calib" /
                                                               "camera_720p.yaml"),
                            tmp_path, config)
    assert "grouped and learned on" in caplog.text
    written = read_tracks(tmp_path / "tracks.csv")
    assert written.n_frames == n and len(np.unique(written.frame)) > 0.9 * n
    recorded = read_tracks_from_recording(tmp_path / "recording.rrd")
    np.testing.assert_array_equal(recorded.frame, written.frame)
    np.testing.assert_allclose(recorded.position, written.position, atol=1e-8)
    learned = np.unique(res.tracks.frame)
    assert len(learned) <= n // 2 and len(learned) < 0.6 * len(np.unique(written.frame))
    chunks = np.unique(learned // (n // 12))
    assert chunks[0] == 0 and np.all(chunks % 2 == 0)
    assert not compare_with_truth(res.model, gt)
