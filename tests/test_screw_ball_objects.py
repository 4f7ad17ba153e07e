"""The simulator's screw and ball objects come out as their families: the jar lid
(a few millimetres per turn) and the valve wheel (a coarse thread) helical, axis within
2 deg and pitch within 10%; the lamp head spherical, centre within 5 mm."""

from __future__ import annotations

import numpy as np
import pytest

from vision_artic import sim
from vision_artic.core.learn_config import LearnConfig
from vision_artic.core.part_tracks import PartTracks
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.learning.learn import learn

NOISE = (0.001, 0.005)  # metres, radians per marker pose


@pytest.mark.parametrize("name, sigma_position", [
    # a 4.6 mm advance, well under the default 10 mm noise: the lid and the hinge it
    # nests are judged at the noise the data show
    ("jar_lid", None), ("jar_lid", 0.002), ("valve", None), ("lamp_head", None)])
def test_learned_as_their_family(name, sigma_position):
    s = sim.simulate(name, n_frames=300, seed=0, noise=NOISE)
    gt = s.ground_truth()["links"][0]
    sel = SelectionConfig() if sigma_position is None else SelectionConfig(
        sigma_position=sigma_position)
    model = learn(PartTracks.from_tracks(s.tracks), LearnConfig(selection=sel, n_jobs=1,
                                                               progress=False))
    (lk,) = model.links
    assert lk.type == gt["type"], [(c.type, c.dof, c.cost, c.failed) for c in lk.candidates]
    m = lk.model
    if lk.type == "helical":
        cos = abs(float(m.axis_ @ np.array(gt["axis"])))
        assert np.degrees(np.arccos(min(cos, 1.0))) < 2.0
        assert m.pitch_ == pytest.approx(gt["pitch"], rel=0.1)
        d = m.center_ - np.array(gt["center"])
        assert np.linalg.norm(d - (d @ gt["axis"]) * np.array(gt["axis"])) < 0.005
    else:
        assert np.linalg.norm(m.center_ - np.array(gt["center"])) < 0.005
