"""What the tracker keeps per frame of a long video: finished rows in numpy chunks.

A 2-hour video at 30 fps is 216,000 frames; the rows kept for the caller must cost their
bytes, not a handful of Python objects each, and the observations waiting for their
ambiguity to be resolved are a bounded number (``test_track_online.py``). Memory itself
is measured in ``benchmarks/resource_limits.py``, not here.
"""

from __future__ import annotations

import pickle

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.core.track_config import TrackConfig
from vision_artic.tracking import online
from vision_artic.tracking.online import ROW_FIELDS, Collector
from vision_artic.tracking.poses import PoseCandidates

#: Observations per block in these tests (small: a marker's rows span several blocks).
BLOCK = 100


def _pose(t: np.ndarray, rotvec: tuple[float, float, float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


def _observations(n_frames: int) -> tuple[Collector, np.ndarray]:
    """Two markers seen in every frame (marker 7 added before marker 3), each with its
    true pose and a mirrored one of larger error; the true positions (frame, marker)."""
    obs = Collector(TrackConfig(marker_size_m=0.05, smoothing="none"), "video", "long")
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
        obs.advance(i)
    return obs, truth


def test_kept_rows_are_compact_chunks(monkeypatch):
    """Past a few blocks the finished rows sit in chunks of fixed-dtype arrays, under 200
    bytes a row, and the observations still waiting are fewer than a few blocks; a
    snapshot pickles as those bytes, not as objects per row."""
    monkeypatch.setattr(online, "BLOCK", BLOCK)
    n_frames = 6 * BLOCK + 10
    obs, _ = _observations(n_frames)
    assert len(obs) == 2 * n_frames
    assert len(obs.kept) >= 2 * 4 * BLOCK
    assert obs.held <= 2 * (2 * BLOCK + online.KEEP_BEHIND)
    for chunk in obs.kept.chunks:
        assert set(chunk) == set(ROW_FIELDS)
        for name, (shape, dtype) in ROW_FIELDS.items():
            assert isinstance(chunk[name], np.ndarray)
            assert chunk[name].dtype == dtype and chunk[name].shape[1:] == shape
    row_bytes = sum(np.dtype(d).itemsize * int(np.prod(s, dtype=int))
                    for s, d in ROW_FIELDS.values())
    assert row_bytes <= 200
    obs_bytes = sum(np.dtype(d).itemsize * int(np.prod(s, dtype=int))
                    for s, d in online.OBS_FIELDS.values())
    pickled = len(pickle.dumps(obs.packed()))
    assert pickled < len(obs.kept) * row_bytes + 4 * obs.held * obs_bytes + 50_000
    assert obs.last_frame == n_frames - 1


def test_blocks_finish_into_sorted_tracks_of_the_true_branch(monkeypatch):
    """Every row comes back once, ordered by (frame, marker), on the lower-error branch,
    with its time and corners, from the tracker and from a pickled snapshot."""
    monkeypatch.setattr(online, "BLOCK", BLOCK)
    n_frames = 2 * BLOCK + 10
    obs, truth = _observations(n_frames)
    snap = pickle.loads(pickle.dumps(obs.packed()))
    tracks = obs.close()
    assert len(tracks) == 2 * n_frames
    assert np.array_equal(tracks.frame, np.repeat(np.arange(n_frames), 2))
    assert np.array_equal(tracks.marker, np.tile([3, 7], n_frames))
    assert np.allclose(tracks.time, tracks.frame / 30.0)
    assert np.allclose(tracks.position, truth.reshape(-1, 3))
    R = tracks.matrices()[:, :3, :3]
    assert np.allclose(R, Rotation.from_rotvec((np.pi - 0.3, 0.0, 0.0)).as_matrix())
    assert np.allclose(tracks.extra["c0x"], tracks.frame * 0.01 + 40 * (tracks.marker == 3))
    assert np.allclose(tracks.extra["reproj_err"], 0.1)
    again = snap.close()
    assert np.array_equal(again.position, tracks.position)
