"""What the tracker keeps per frame of a long video: rows of a few numpy blocks.

A 2-hour video at 30 fps is 216,000 frames; the observations kept until the ambiguity is
resolved must cost their bytes, not a handful of Python objects each (how peak memory
grew with the video's length). Memory itself is measured in
``benchmarks/resource_limits.py``, not here.
"""

from __future__ import annotations

import pickle

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.core.track_config import TrackConfig
from vision_artic.tracking import track
from vision_artic.tracking.poses import PoseCandidates
from vision_artic.tracking.track import _Collector

#: Rows per block in these tests (small: the rows of a marker span several blocks).
BLOCK = 100


def _pose(t: np.ndarray, rotvec: tuple[float, float, float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


def _observations(n_frames: int) -> tuple[_Collector, np.ndarray]:
    """Two markers seen in every frame (marker 7 added before marker 3), each with its
    true pose and a mirrored one of larger error; the true positions (frame, marker)."""
    obs = _Collector()
    truth = np.empty((n_frames, 2, 3))
    corners = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    for i in range(n_frames):
        for k, m in enumerate((7, 3)):
            t = np.array([0.1 * k + 1e-4 * i, 0.0, 1.0])
            truth[i, 1 - k] = t  # sorted by marker: 3 first
            cand = PoseCandidates(np.stack([_pose(t, (np.pi - 0.3, 0.0, 0.0)),  # facing
                                            _pose(t, (np.pi + 0.3, 0.0, 0.0))]),
                                  np.array([0.1, 0.4]))
            obs.add(i, i / 30.0, m, cand, corners + i * 0.01 + 40 * k)
    return obs, truth


def test_observations_are_rows_of_compact_blocks(monkeypatch):
    """Past one block the observations sit in two blocks of fixed-dtype arrays, a few
    hundred bytes a row; a snapshot pickles as those bytes, not as objects per row."""
    monkeypatch.setattr(track, "COLLECTOR_BLOCK_ROWS", BLOCK)
    n_frames = 2 * BLOCK + 10  # two markers: four blocks and a bit
    obs, _ = _observations(n_frames)
    assert len(obs) == 2 * n_frames
    assert len(obs.blocks) == 5
    for block in obs.blocks:
        assert set(block) == set(_Collector.FIELDS)
        for name, (shape, dtype) in _Collector.FIELDS.items():
            assert isinstance(block[name], np.ndarray)
            assert block[name].dtype == dtype and block[name].shape[1:] == shape
    row_bytes = sum(b.itemsize * int(np.prod(shape, dtype=int)) for shape, b in
                    ((s, np.dtype(d)) for s, d in _Collector.FIELDS.values()))
    assert row_bytes <= 400
    pickled = len(pickle.dumps(obs.packed()))
    assert pickled < 2 * n_frames * row_bytes + 5_000  # the trimmed rows, not the block
    assert obs.last_frame == n_frames - 1


def test_blocks_finish_into_sorted_tracks_of_the_true_branch(monkeypatch):
    """Finishing the blocks gathers each marker's rows across them: every row comes
    back once, ordered by (frame, marker), on the lower-error branch, with its time and
    corners."""
    monkeypatch.setattr(track, "COLLECTOR_BLOCK_ROWS", BLOCK)
    n_frames = 2 * BLOCK + 10
    obs, truth = _observations(n_frames)
    tracks = obs.finish(TrackConfig(marker_size_m=0.05, smoothing="none"), "long", "video")
    assert len(tracks) == 2 * n_frames
    assert np.array_equal(tracks.frame, np.repeat(np.arange(n_frames), 2))
    assert np.array_equal(tracks.marker, np.tile([3, 7], n_frames))
    assert np.allclose(tracks.time, tracks.frame / 30.0)
    assert np.allclose(tracks.position, truth.reshape(-1, 3))
    R = tracks.matrices()[:, :3, :3]
    assert np.allclose(R, Rotation.from_rotvec((np.pi - 0.3, 0.0, 0.0)).as_matrix())
    assert np.allclose(tracks.extra["c0x"], tracks.frame * 0.01 + 40 * (tracks.marker == 3))
    assert np.allclose(tracks.extra["reproj_err"], 0.1)
    snap = pickle.loads(pickle.dumps(obs.packed()))
    again = snap.finish(TrackConfig(marker_size_m=0.05, smoothing="none"), "long", "video")
    assert np.array_equal(again.position, tracks.position)
