"""The kinematic tree: the yard stick chain and the two-drawer cabinet give the right
trees; the learned model reproduces held-out poses of every part; MODEL.json round trip."""

from __future__ import annotations

import numpy as np
import pytest

from vision_artic import sim
from vision_artic.core.candidates import CandidateResult
from vision_artic.core.learn_config import LearnConfig
from vision_artic.core.model import KinematicModel, latent_grid
from vision_artic.core.part_tracks import PartTracks
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.geometry import pose_errors
from vision_artic.io.model_file import model_to_dict, read_model, read_model_dict, write_model
from vision_artic.learning.learn import learn

FAST = LearnConfig(selection=SelectionConfig(repeats=1, max_dof=1))


def _learn(name: str, n: int = 60, seed: int = 2):
    s = sim.simulate(name, n_frames=n, seed=seed, noise=(0.002, 0.01))
    pt = PartTracks.from_tracks(s.tracks)
    return s, pt, learn(pt, FAST)


def _edges(model: KinematicModel) -> dict[frozenset, str]:
    return {frozenset((lk.parent, lk.child)): lk.type for lk in model.links}


@pytest.fixture(scope="module")
def yard_stick():
    return _learn("yard_stick")


def test_yard_stick_chain(yard_stick):
    s, pt, model = yard_stick
    assert model.root == "p0" and model.parts == ["p0", "p1", "p2", "p3"]
    # markers 0..3 sit on segments 0..3: the chain p0-p1-p2-p3, every link rotational
    assert _edges(model) == {frozenset(("p0", "p1")): "rotational",
                             frozenset(("p1", "p2")): "rotational",
                             frozenset(("p2", "p3")): "rotational"}
    assert [(lk.parent, lk.child) for lk in model.links] == [("p0", "p1"), ("p1", "p2"),
                                                            ("p2", "p3")]
    truth = s.ground_truth()["links"]
    for lk, t in zip(model.links, truth, strict=True):
        p = lk.model.params_dict()
        assert abs(np.dot(p["axis"], t["axis"])) > np.cos(np.radians(2))
        # the true centre lies on the learned axis (parent frame)
        d = np.asarray(t["center"]) - np.asarray(p["center"])
        assert np.linalg.norm(d - np.dot(d, p["axis"]) * np.asarray(p["axis"])) < 0.01


def test_generative_model_reproduces_held_out_poses(yard_stick):
    s, pt, model = yard_stick
    # a new recording of the same object: project it, forward it, compare every part
    s2 = sim.simulate("yard_stick", n_frames=30, seed=9, noise=(0.0, 0.0))
    pt2 = PartTracks.from_tracks(s2.tracks)
    frames = set(pt2.frames["p0"])
    for p in pt2.ids:
        frames &= set(pt2.frames[p])
    frames = np.array(sorted(frames))
    poses = {p: pt2.poses[p][np.searchsorted(pt2.frames[p], frames)] for p in pt2.ids}
    q = model.project_part_poses(poses)
    pred = model.predict_part_poses(q)
    for p in pt2.ids[1:]:
        root_T_p = np.linalg.inv(poses["p0"]) @ poses[p]
        e_p, e_r = pose_errors(pred[p], root_T_p)
        assert np.mean(e_p) < 0.01 and np.mean(e_r) < np.radians(2), p  # errors add up
    # sampled configurations stay inside the ranges and give every part a pose
    q_s, T_s = model.sample_configurations(50, random_state=0)
    assert set(T_s) == set(model.parts) and all(v.shape == (50, 4, 4) for v in T_s.values())
    for lk in model.links:
        lo, hi = lk.latent_range[:, 0], lk.latent_range[:, 1]
        assert np.all((q_s[lk.child] >= lo) & (q_s[lk.child] <= hi))
    # a sampled p3 pose is reachable: segment lengths keep p3 within reach of p0
    assert np.all(np.linalg.norm(T_s["p3"][:, :3, 3], axis=1) < 1.5)


def test_model_file_round_trip(yard_stick, tmp_path):
    _, _, model = yard_stick
    path = tmp_path / "m.json"
    write_model(path, model)
    d = read_model_dict(path)
    assert path.stat().st_size < 200_000
    lk = d["links"][0]
    assert len(lk["samples"]["q"]) == 25 and len(lk["samples"]["poses"]) == 25
    assert lk["likelihood"] == "max" and lk["sigma_position"] == 0.01
    back = read_model(path)
    q, T = model.sample_configurations(20, random_state=1)
    T2 = back.predict_part_poses(q)
    for p in model.parts:
        e_p, e_r = pose_errors(T2[p], T[p])
        assert e_p.max() < 1e-5 and e_r.max() < 1e-5
    # the same model: candidates, pairs and their best candidates typed again, and
    # written back it gives the same file (the refitted models within rounding)
    assert all(isinstance(c, CandidateResult) for lk in back.links for c in lk.candidates)
    assert [(p.a, p.b, p.best.type, p.in_tree) for p in back.pairs] == \
        [(p.a, p.b, p.best.type, p.in_tree) for p in model.pairs]
    assert all(p.best in p.candidates for p in back.pairs)
    _assert_close(model_to_dict(back), d)


def test_read_model_restores_parametric_links_from_params(yard_stick, tmp_path, monkeypatch):
    """Every parametric link comes back from its ``params``, not refitted: its forward
    poses identical to 1e-12 and its latent values too; no fit runs."""
    from vision_artic.core.link_model import LinkModel

    _, _, model = yard_stick
    path = tmp_path / "m.json"
    write_model(path, model)
    assert all(not lk.model.nonparametric for lk in model.links)

    def no_fit(self, *a, **k):
        raise AssertionError(f"{type(self).__name__} refitted")

    monkeypatch.setattr(LinkModel, "fit", no_fit)
    back = read_model(path)
    for a, b in zip(model.links, back.links, strict=True):
        assert type(a.model) is type(b.model)
        q = a.sample_grid()[0]
        np.testing.assert_allclose(b.model.forward(q), a.model.forward(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.model.project(a.fit_poses), a.model.project(a.fit_poses),
                                   rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.latent_range, a.latent_range, rtol=1e-8)


def _assert_close(a, b, where="model"):
    """Equal JSON values, numbers within 1e-6."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            _assert_close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_close(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and not isinstance(b, bool):
        assert b == pytest.approx(a, abs=1e-6), where
    else:
        assert a == b, where


def test_cabinet_tree():
    _, _, model = _learn("cabinet")
    e = _edges(model)
    # markers 0 and 1 on the body (p0, p1: rigid), 2 and 3 on the two drawers
    assert e.pop(frozenset(("p0", "p1"))) == "rigid"
    assert len(e) == 2
    for drawer in ("p2", "p3"):
        (edge,) = [k for k in e if drawer in k]
        assert edge - {drawer} <= {"p0", "p1"} and e[edge] == "prismatic"


def test_latent_grid():
    assert latent_grid(np.zeros((0, 2))).shape == (1, 0)
    g = latent_grid(np.array([[0.0, 1.0]]))
    assert g.shape == (25, 1) and g[0, 0] == 0 and g[-1, 0] == 1
    assert latent_grid(np.array([[0.0, 1.0], [2.0, 3.0]])).shape == (49, 2)


def test_model_file_names_hyper_params_and_marker_less_part(yard_stick, tmp_path):
    import json

    from vision_artic.errors import VisionArticError

    _, _, model = yard_stick
    path = tmp_path / "m.json"
    write_model(path, model)
    d = read_model_dict(path)
    assert all("name" not in p for p in d["parts"])  # simulated markers have no names
    # each link keeps its model's constructor arguments; the rebuilt model has them
    for lk, ld in zip(model.links, d["links"], strict=True):
        params = lk.model.get_params()
        assert ld["hyper_params"] == {k: list(v) if isinstance(v, tuple) else v
                                      for k, v in params.items() if k not in (
                                          "sigma_position", "sigma_orientation",
                                          "outlier_ratio", "position_only")}
    d["parts"][1]["name"] = "segment 1"
    d["links"][0]["hyper_params"]["ransac_trials"] = 64
    path.write_text(json.dumps(d))
    back = read_model(path)
    assert back.names == {"p1": "segment 1"} and back.links[0].model.ransac_trials == 64
    assert [lk.model.get_params() for lk in back.links[1:]] == \
        [lk.model.get_params() for lk in model.links[1:]]
    assert model_to_dict(back)["parts"][1] == {"id": "p1", "markers": [1], "name": "segment 1"}

    def refused(change, match):
        bad = json.loads(json.dumps(d))
        change(bad)
        path.write_text(json.dumps(bad))
        with pytest.raises(VisionArticError, match=match):
            read_model_dict(path)

    refused(lambda m: m["links"][0]["hyper_params"].update(trials=3), "hyper_params")
    refused(lambda m: m["parts"][1].update(name=7), r"parts\[1\] \(p1\): 'name' must be")
    refused(lambda m: [p.update(markers=[]) for p in m["parts"][:2]],
            r"parts\[1\] \(p1\): no markers, like p0")
    refused(lambda m: m["parts"][0].update(markers=["a"]), "'markers' must be a list of ints")


def test_damaged_family_params_are_refused_by_the_family():
    """Every key a family's from_params reads is checked by its validate_params, so a
    damaged one is refused in one line naming the file (not a numpy or scipy error)."""
    from vision_artic.errors import VisionArticError
    from vision_artic.learning.models import LINK_MODELS

    pose = {"translation": [0.0, 0.0, 0.0], "quat_xyzw": [0.0, 0.0, 0.0, 1.0]}
    good = {
        "rigid": dict(pose),
        "prismatic": {"axis": [1.0, 0.0, 0.0], "origin": [0.0, 0.0, 0.0],
                      "quat_xyzw": [0.0, 0.0, 0.0, 1.0]},
        "rotational": {"axis": [0.0, 0.0, 1.0], "center": [0.0, 0.0, 0.0], "radius": 0.1,
                       "offset": dict(pose), "zero_pose": dict(pose), "latent_cut": 0.0},
    }
    for kind, params in good.items():
        LINK_MODELS[kind].validate_params(params)
        for key, value in params.items():
            for bad in (["junk"] * 3, "junk", [0.0, 0.0, 0.0, 0.0]):
                if key == "radius" or value == bad:
                    continue  # radius is derived on restore, not read
                damaged = {**params, key: bad}
                with pytest.raises(VisionArticError, match=f"params.*{key}|{key}.*params"):
                    LINK_MODELS[kind].validate_params(damaged)
    with pytest.raises(VisionArticError, match="rest_quat_xyzw must not be zero"):
        LINK_MODELS["spherical"].validate_params(
            {"center": [0.0] * 3, "center_child": [0.0] * 3, "rest_quat_xyzw": [0.0] * 4})
