"""learn(): the table on the floor grows rigid -> prismatic -> 1-DOF -> 2-DOF as its
observations grow (the paper's Fig. 9); real logs give their labelled model; input errors."""

from __future__ import annotations

import numpy as np
import pytest

from vision_artic import sim
from vision_artic.core.learn_config import LearnConfig
from vision_artic.core.part_tracks import PartTracks
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError
from vision_artic.learning.learn import learn, learn_tracks
from vision_artic.report import links_table


def _config(**selection) -> LearnConfig:
    return LearnConfig(selection=SelectionConfig(**selection))


def test_table_on_floor_grows_like_fig9():
    s = sim.simulate("table_on_floor", n_frames=120, seed=0, noise=(0.002, 0.01))
    pt = PartTracks.from_tracks(s.tracks)
    last = int(s.tracks.frame.max())
    got = []
    for frac in (0.1, 0.3, 0.6, 1.0):
        model = learn(pt.truncated(int(round(frac * last))), _config(repeats=1))
        (lk,) = model.links
        got.append((lk.type, lk.dof))
    assert got == [("rigid", 0), ("prismatic", 1), ("lle_gp", 1), ("lle_gp", 2)]


def test_learn_tracks_microwave_and_summary():
    s = sim.simulate("microwave", n_frames=60, seed=3, noise=(0.002, 0.01))
    model = learn_tracks(s.tracks, _config(repeats=1, max_dof=1))
    (lk,) = model.links
    assert (lk.parent, lk.child, lk.type) == ("p0", "p1", "rotational")
    truth = s.ground_truth()["links"][0]
    assert abs(np.dot(lk.model.params_dict()["axis"], truth["axis"])) > np.cos(np.radians(2))
    assert lk.error["position"] < 0.01 and lk.n == 60
    assert {c.type for c in lk.candidates} == {"rigid", "prismatic", "rotational", "helical",
                                               "lle_gp"}
    text = links_table(model)
    assert "rotational" in text and "p0" in text and len(text.splitlines()) == 2
    assert model.settings["folds"] == 2 and model.settings["repeats"] == 1


def _tracks(frames_by_marker: dict[int, np.ndarray]) -> Tracks:
    fr = np.concatenate(list(frames_by_marker.values()))
    mk = np.concatenate([np.full(len(f), m) for m, f in frames_by_marker.items()])
    pos = np.random.default_rng(0).normal(0, 0.001, (len(fr), 3))
    return Tracks(fr, fr / 30.0, mk, pos, np.tile([0, 0, 0, 1.0], (len(fr), 1)),
                  source="t.csv")


def test_disconnected_parts_are_named():
    # markers 1, 2 seen together; 3 and 4 only together, never with 1 or 2
    t = _tracks({1: np.arange(20), 2: np.arange(20), 3: np.arange(20, 40),
                 4: np.arange(20, 40)})
    with pytest.raises(VisionArticError, match=r"t.csv: parts p2, p3 are not connected to p0"):
        learn_tracks(t, _config(repeats=1, max_dof=0))
    with pytest.raises(VisionArticError, match="only one part"):
        learn_tracks(_tracks({5: np.arange(10)}))
    with pytest.raises(VisionArticError, match="only 2 frames where p0 and p1"):
        learn_tracks(_tracks({1: np.arange(10), 2: np.arange(8, 12)}))


def test_learn_validates_its_config():
    t = _tracks({1: np.arange(20), 2: np.arange(20)})
    with pytest.raises(VisionArticError, match="folds must be an integer >= 2"):
        learn_tracks(t, _config(folds=1))
    with pytest.raises(VisionArticError, match="min_common_frames must be"):
        learn_tracks(t, LearnConfig(min_common_frames=-1))
    with pytest.raises(VisionArticError, match="n_jobs must be"):
        learn_tracks(t, LearnConfig(n_jobs=0))


@pytest.mark.parametrize("rel, label", [
    ("kitchen/M2U00394.log", "prismatic"),
    ("kitchen/M2U00389.log", "rotational"),
    ("drawer_one/001.log", "prismatic"),
    ("mechanisms_iros_2010/left_door/001.log", "rotational"),
])
@pytest.mark.real
def test_real_logs_give_their_label(data_dir, rel, label):
    from vision_artic.io.articulation_logs import read_articulation_log
    path = data_dir / "articulation" / rel
    if not path.is_file():
        pytest.skip(f"{path} not present")
    t = read_articulation_log(path)
    frames = np.unique(t.frame)
    keep = frames[np.linspace(0, len(frames) - 1, min(len(frames), 60)).astype(int)]
    t = t.select(np.isin(t.frame, keep))
    assert t.position_only == ("kitchen" not in rel)
    model = learn_tracks(t, _config(repeats=1))
    (lk,) = model.links
    assert lk.type == label, [(c.type, c.dof, round(c.cost, 3)) for c in lk.candidates]
    assert lk.error["position"] < 0.01
