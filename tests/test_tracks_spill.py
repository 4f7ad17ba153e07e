"""Tracks kept on disk and read back a block at a time (``track --rrd`` and ``process``
hold no long video's rows in memory): the rows come back exact, whole frames per block,
and a recording written from them holds what one written from the tracks in memory
holds."""

from __future__ import annotations

import errno

import numpy as np
import pytest
from test_recording import INTRINSICS, Rec, make_tracks

from vision_artic.core.track_blocks import TrackSummary, frame_blocks, tracks_in_blocks
from vision_artic.core.tracks import Tracks
from vision_artic.io.atomic import OutputWriteError
from vision_artic.io.tracks_spill import TracksSpill
from vision_artic.recording.writer import write_track_recording


def batches(t: Tracks, cuts: list[int]) -> list[Tracks]:
    """``t`` cut at the row indices ``cuts`` (a frame may be split between two)."""
    edges = [0, *cuts, len(t)]
    return [t.select(slice(a, b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def same(a: Tracks, b: Tracks) -> None:
    for k in ("frame", "time", "marker", "position", "quat_xyzw"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert a.extra.keys() == b.extra.keys()
    for k in a.extra:
        np.testing.assert_array_equal(a.extra[k], b.extra[k], err_msg=k)


@pytest.mark.parametrize("block_rows", [1, 3, 7, 50, 10_000])
def test_spilled_rows_come_back_exact_in_whole_frames(block_rows):
    t = make_tracks()  # 5 markers, 40 frames, one marker unseen in frames 10-14
    rng = np.random.default_rng(block_rows)
    cuts = sorted(rng.choice(np.arange(1, len(t)), 6, replace=False).tolist())
    with TracksSpill(block_rows=block_rows) as spill:
        for b in batches(t, cuts):
            spill.append(b)
        assert len(spill) == len(t)
        got = list(spill.blocks())
        for a, b in zip(got[:-1], got[1:], strict=True):
            assert a.frame[-1] < b.frame[0]  # no frame split between blocks
        assert all(len(g) < block_rows + 5 for g in got)  # and a frame carried over
        same(Tracks.concatenate(got), t)
        same(Tracks.concatenate(list(spill.blocks())), t)  # read again: the same


def test_summary_of_batches_is_that_of_the_whole():
    t = make_tracks()
    s = TrackSummary()
    for b in batches(t, [3, 4, 101, 150]):  # frame 0's rows over two batches
        s.add(b)
    frames, first = np.unique(t.frame, return_index=True)
    np.testing.assert_array_equal(s.frames, frames)
    np.testing.assert_array_equal(s.times, t.time[first])
    assert s.markers == set(t.markers) and s.n_rows == len(t)
    assert s.n_frames == t.n_frames and s.extra_columns == list(t.extra)
    assert len(s.scene_points) == len(t)  # fewer than the sample's size: all of them


def test_scene_sample_is_bounded_and_spread(monkeypatch):
    import vision_artic.core.track_blocks as tb
    monkeypatch.setattr(tb, "SCENE_SAMPLE", 16)
    t = make_tracks()
    s = TrackSummary()
    for b in batches(t, list(range(10, len(t), 10))):
        s.add(b)
    assert 8 <= len(s.scene_points) <= 16
    # evenly thinned: rows spread over the whole recording
    rows = [int(np.flatnonzero((t.position == p).all(axis=1))[0]) for p in s.scene_points]
    assert rows[0] == 0 and rows[-1] > 0.8 * len(t)


def test_frame_blocks_cut_only_between_frames():
    frame = np.array([0, 0, 0, 1, 2, 2, 5, 5, 5, 5, 6])
    blocks = frame_blocks(frame, 2)
    assert blocks[0] == slice(0, 3)  # frame 0 whole
    assert [frame[b][0] for b in blocks] == [0, 1, 5, 6]
    for b in blocks[:-1]:  # at least the rows asked, then to the end of the frame
        assert b.stop - b.start >= 2 and frame[b.stop - 1] != frame[b.stop]
    assert sum(b.stop - b.start for b in blocks) == len(frame)


def test_recording_from_spill_equals_recording_from_memory(tmp_path):
    t = make_tracks()
    with TracksSpill(block_rows=9) as spill:
        for b in batches(t, [17, 60, 61, 120]):
            spill.append(b)
        write_track_recording(tmp_path / "spill.rrd", None, INTRINSICS, spill,
                              recording_id="r")
    write_track_recording(tmp_path / "mem.rrd", None, INTRINSICS, t, recording_id="r")

    def content(path):
        rec = Rec(path)
        out = {}
        for ent, bs in rec.batches.items():
            if ent == "/__properties":
                continue
            for name in {n for b in bs for n in b.schema.names}:
                if name not in ("frame", "time", "rerun.controls.RowId"):
                    frames, values = rec.rows(ent, name)
                    out[ent, name] = sorted(zip(frames, map(repr, values), strict=True))
        return out

    a, b = content(tmp_path / "spill.rrd"), content(tmp_path / "mem.rrd")
    assert a.keys() == b.keys() and a == b
    # and the blocks of tracks in memory are what the spill gives back
    same(Tracks.concatenate(list(tracks_in_blocks(t, 9).blocks())), t)


def test_a_full_disk_while_spilling_is_an_output_error(monkeypatch):
    """The spill stops at the refused write; reading it back says why, one line."""
    import tempfile

    class Full:
        def write(self, data):
            raise OSError(errno.ENOSPC, "No space left on device")

        def close(self):
            pass

    monkeypatch.setattr(tempfile, "TemporaryFile", lambda **kw: Full())
    spill = TracksSpill()
    spill.append(make_tracks())  # the caller goes on (its tracks file may still be written)
    spill.append(make_tracks())
    with pytest.raises(OutputWriteError, match="No space left on device"):
        list(spill.blocks())
    spill.close()


def test_track_rrd_with_a_full_temporary_disk_keeps_the_tracks(tmp_path, camera, calib,
                                                               monkeypatch, capsys):
    """``track --rrd`` whose rows find no room for the recording: tracks.csv is written
    whole, the recording is not, one line and exit 2."""
    import tempfile

    from vision_artic.cli.main import main
    from vision_artic.io.tracks import read_tracks

    def full(**kw):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(tempfile, "TemporaryFile", full)
    video = _small_video(tmp_path, camera)
    assert main(["track", str(video), "--calib", str(calib), "--marker-size", "0.06",
                 "-o", str(tmp_path / "t.csv"), "--rrd", str(tmp_path / "t.rrd"),
                 "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0] and "Traceback" not in err[0]
    assert len(read_tracks(tmp_path / "t.csv")) == 10
    assert not (tmp_path / "t.rrd").exists()


def _small_video(tmp_path, camera):
    """Ten frames of marker 3 facing the camera, moving sideways (MJPG)."""
    import cv2
    from scipy.spatial.transform import Rotation

    from vision_artic.geometry import make_transforms
    from vision_artic.render.marker_images import render_markers_image

    facing = Rotation.from_euler("x", 180, degrees=True)
    video = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30,
                        (camera.intrinsics.width, camera.intrinsics.height))
    for i in range(10):
        T = make_transforms(facing, np.array([[0.01 * i, 0.0, 0.6]]))[0]
        w.write(render_markers_image(camera, [(3, 0.06, T)], supersample=2, noise=2.0,
                                     seed=i))
    w.release()
    return video


def test_track_rrd_keeps_no_row_in_memory(tmp_path, camera, calib, monkeypatch):
    """``track --rrd``: the tracker keeps no finished row (the code before kept every
    one for the recording); the recording still holds every row of the tracks file."""
    from vision_artic.cli.main import main
    from vision_artic.io.tracks import read_tracks
    from vision_artic.recording.reader import read_tracks_from_recording
    from vision_artic.tracking import online

    def kept(self, rows):
        raise AssertionError("a finished row was kept in memory")

    monkeypatch.setattr(online.RowStore, "add", kept)
    video = _small_video(tmp_path, camera)
    assert main(["track", str(video), "--calib", str(calib), "--marker-size", "0.06",
                 "-o", str(tmp_path / "t.csv"), "--rrd", str(tmp_path / "t.rrd"),
                 "--no-progress"]) == 0
    written = read_tracks(tmp_path / "t.csv")
    recorded = read_tracks_from_recording(tmp_path / "t.rrd")
    assert len(written) == 10
    np.testing.assert_array_equal(recorded.frame, written.frame)
    np.testing.assert_allclose(recorded.position, written.position, atol=1e-8)
