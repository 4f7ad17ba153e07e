"""MODEL.json lists every candidate pair (the graph the tree was chosen from)."""

import json

import numpy as np
import pytest

from vision_artic import sim
from vision_artic.core.learn_config import LearnConfig
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.geometry import make_transforms
from vision_artic.io.model_file import candidate_to_dict, read_model_dict, write_model
from vision_artic.learning.learn import learn_tracks
from vision_artic.learning.models.prismatic import PrismaticLink


@pytest.mark.parametrize("seed", [2, 3, 4])
def test_pairs_cover_the_graph_and_mark_the_tree(tmp_path, seed):
    r = sim.simulate("cabinet", n_frames=120, seed=seed, noise=(0.001, 0.005))
    model = learn_tracks(r.tracks, LearnConfig(selection=SelectionConfig(repeats=1), n_jobs=1))
    write_model(tmp_path / "m.json", model)
    d = read_model_dict(tmp_path / "m.json")
    pairs = d["pairs"]
    n = len(d["parts"])
    assert len(pairs) == n * (n - 1) // 2
    tree = {frozenset((lk["parent"], lk["child"])) for lk in d["links"]}
    assert {frozenset((p["a"], p["b"])) for p in pairs if p["in_tree"]} == tree
    for p in pairs:
        costs = [c["cost"] for c in p["candidates"] if c["cost"] is not None]
        assert p["cost"] == min(costs)
    # the two drawers slide along parallel axes, so drawer-to-drawer is prismatic too and
    # fits as well as body-to-drawer, over a stroke twice as long: the Occam factor of
    # Eq. 2 in the tree's weights keeps both drawers on the body
    drawers = {q["id"] for q in d["parts"] if q["markers"][0] in (2, 3)}
    (dd,) = [p for p in pairs if {p["a"], p["b"]} == drawers]
    assert dd["best"] == "prismatic" and not dd["in_tree"]
    for lk in d["links"]:
        assert {lk["parent"], lk["child"]} != drawers
    json.dumps(d)  # JSON-ready


def test_occam_factor_is_the_laplace_term_of_eq2():
    # a slider over 0.3 m observed with sigma_position 1 cm (position only): the factor is
    # log(sqrt(2 pi) sigma / V) with V the padded range (1.1 x 0.3 m)
    q = np.linspace(0.0, 0.3, 50)
    T = make_transforms(None, np.stack([q, 0 * q, 0 * q], axis=1))
    m = PrismaticLink(sigma_position=0.01, position_only=True).fit(T)
    expect = np.log(np.sqrt(2 * np.pi) * 0.01 / (1.1 * 0.3))
    assert m.log_occam_factor() == pytest.approx(expect, rel=1e-3)
    # a range within the noise costs nothing (the factor is clipped at 0)
    tiny = make_transforms(None, np.stack([q * 1e-3, 0 * q, 0 * q], axis=1))
    assert PrismaticLink(position_only=True).fit(tiny).log_occam_factor() == 0.0


def test_pairs_in_worker_processes_score_as_in_this_one():
    from vision_artic.core.part_tracks import PartTracks
    from vision_artic.learning.pairs import candidate_pairs, score_pairs

    r = sim.simulate("cabinet", n_frames=60, seed=2, noise=(0.001, 0.005))
    pairs = candidate_pairs(PartTracks.from_tracks(r.tracks), 4)
    cfg = SelectionConfig(repeats=1)
    here = score_pairs(pairs, cfg, n_jobs=1)
    workers = score_pairs(pairs, cfg, n_jobs=2)
    assert list(workers) == [key for key, _ in pairs] == list(here)
    for key in here:
        assert [candidate_to_dict(c) for c in workers[key].candidates] == \
            [candidate_to_dict(c) for c in here[key].candidates]
        assert workers[key].model.params_dict() == here[key].model.params_dict()
