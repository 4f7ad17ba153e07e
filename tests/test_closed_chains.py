"""Closed kinematic chains: simulated loops, mechanism DOF, whole-graph structure search."""

from __future__ import annotations

import numpy as np
import pytest

from vision_artic.core.mechanism import Mechanism
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.geometry import pose_errors, relative
from vision_artic.learning.learn import choose_tree
from vision_artic.learning.pairs import candidate_pairs, score_pairs
from vision_artic.learning.structure import select_structure
from vision_artic.parts.fusion import build_parts
from vision_artic.sim import simulate
from vision_artic.sim.catalog import make_object
from vision_artic.sim.linkages import lazy_tongs

NOISE = (0.002, 0.01)
#: Parametric candidates only: the pairs' selection takes a few seconds, and pairs that no
#: joint explains get a (poor) parametric best, which the search may try as a loop link.
PARAMETRIC = SelectionConfig(candidates=("rigid", "prismatic", "rotational"))


def _search(name: str, config: SelectionConfig, n_frames: int = 200, seed: int = 1):
    sim = simulate(name, n_frames=n_frames, seed=seed, noise=NOISE)
    _, pt = build_parts(sim.tracks)
    results = score_pairs(candidate_pairs(pt, 4), config, n_jobs=1)
    G, tree = choose_tree(list(pt.ids), results, config, root=pt.ids[0])
    return sim, pt, select_structure(pt, G, tree, config, pt.ids[0])


def _true_links(sim, pt) -> set[frozenset]:
    """The truth's links (tree and loop) as pairs of the learner's part ids."""
    by_markers = {tuple(sorted(ms)): pid for pid, ms in pt.markers.items()}
    part_of = {p["name"]: by_markers[tuple(sorted(p["markers"]))]
               for p in sim.ground_truth()["parts"]}
    return {frozenset((part_of[lk["parent"]], part_of[lk["child"]]))
            for lk in sim.ground_truth()["links"]}


@pytest.fixture(scope="module")
def four_bar():
    return _search("four_bar", PARAMETRIC)


# --------------------------------------------------------------------------- simulator


@pytest.mark.parametrize("name", ["lamp_arm", "four_bar", "scissor"])
def test_simulated_loops_close(name):
    sim = simulate(name, n_frames=120, seed=0)
    obj = sim.object
    assert obj.dof == 1 and len(obj.loops) >= 1
    assert obj.loop_closure_error(sim.q, sim.q_loops).max() < 1e-12
    gt = sim.ground_truth()
    assert gt["dof"] == 1
    assert sum(lk["loop"] for lk in gt["links"]) == len(obj.loops)
    assert len(gt["links"]) == len(obj.parts) - 1 + len(obj.loops)


def test_parallel_four_bar_coupler_translates():
    sim = simulate("lamp_arm", n_frames=120, seed=0)
    R = sim.world_T_part["coupler"][:, :3, :3]
    assert np.allclose(R, R[0], atol=1e-12)  # the lamp head keeps its orientation
    p = sim.world_T_part["coupler"][:, :3, 3]
    assert np.ptp(p[:, 2]) > 0.3  # while it moves 0.46 m up and down


def test_four_bar_closure_matches_link_lengths():
    obj = make_object("four_bar")
    u = np.linspace(*obj.mechanism.limits[0], 50)[:, None]
    q = obj.mechanism.joint_latents(u)
    w = obj.world_T_parts(q[:len(obj.joints)])
    # C, the coupler's tip, is the rocker's length from D in the plane (x, z)
    c = (w["coupler"] @ np.array([0.32, 0.0, 0.0, 1.0]))[:, [0, 2]]
    d = (w["rocker"] @ np.array([0.0, 0.0, 0.0, 1.0]))[:, [0, 2]]
    assert np.allclose(np.linalg.norm(c - d, axis=1), 0.22, atol=1e-12)
    assert np.allclose(d, [0.30, 0.0], atol=1e-12)


def test_lazy_tongs_has_one_dof_and_n_minus_one_loops():
    obj = lazy_tongs(5)
    assert len(obj.parts) == 10 and len(obj.loops) == 4 and obj.dof == 1
    sim = simulate(obj, n_frames=30, seed=0)
    assert obj.loop_closure_error(sim.q, sim.q_loops).max() < 1e-12


# --------------------------------------------------------------------------- structure


def test_four_bar_becomes_a_one_dof_loop(four_bar):
    sim, pt, res = four_bar
    assert res.dof == 1
    assert {e.key for e in res.edges} == _true_links(sim, pt)
    assert all(e.model.type_name == "rotational" for e in res.edges)
    assert res.score.cost < res.tree_score.cost
    assert res.tree_score.dof == 3


def test_four_bar_predicts_every_part_from_one_latent(four_bar):
    sim, pt, res = four_bar
    mech = Mechanism(pt.ids[0], res.edges, sigma=NOISE)
    train = {p: pt.poses[p] for p in pt.ids}
    theta_train = mech.initial_configurations(train)
    rank = mech.constraint_rank(theta_train)
    assert mech.n_latent - rank == 1
    assert len(mech.independent_latents(theta_train)) == 1
    # the crank's latent drives the simulator: the model's crank link drives the model
    crank = frozenset(("p0", "p1"))
    indep = np.array([mech.slices[crank].start])
    # fresh crank angles; true (noiseless) poses of the parts' frame markers
    obj = sim.object
    u = np.random.default_rng(5).uniform(*obj.mechanism.limits[0], 40)[:, None]
    q = obj.mechanism.joint_latents(u)
    w_T_part = obj.world_T_parts(q[:len(obj.joints)])
    frame_marker = {f"p{i}": obj.frame_marker(p) for i, p in enumerate(obj.parts)}
    w_T_m = {pid: w_T_part[obj.marker(m).part] @ obj.marker(m).part_T_marker
             for pid, m in frame_marker.items()}
    true = {pid: relative(w_T_m["p0"], T) for pid, T in w_T_m.items()}
    # the independent latent from its own link's true relative pose, the rest solved
    edge = next(e for e in res.edges if mech.slices[e.key].start == indep[0])
    start = np.tile(np.median(theta_train, axis=0), (len(u), 1))
    start[:, indep[0]] = edge.model.project(relative(true[edge.a], true[edge.b]))[:, 0]
    nearest = np.argmin(np.abs(theta_train[:, indep[0]][None] - start[:, indep[0]][:, None]),
                        axis=1)
    start[:, [k for k in range(mech.n_latent) if k != indep[0]]] = theta_train[
        nearest][:, [k for k in range(mech.n_latent) if k != indep[0]]]
    theta, left = mech.solve_closure(start, indep, rank)
    assert left.max() < 0.01  # noise units
    pred = mech.part_poses(theta)
    for pid in pt.ids[1:]:
        err = np.linalg.norm(pred[pid][:, :3, 3] - true[pid][:, :3, 3], axis=1)
        assert np.max(err) < 0.006, (pid, np.max(err))  # 3 sigma of the marker noise
    for e in mech.loops:  # the loop link's own prediction agrees with the tree's
        e_p, e_r = pose_errors(e.model.forward(theta[:, mech.slices[e.key]]),
                               relative(pred[e.a], pred[e.b]))
        assert e_p.max() < 0.003 and e_r.max() < 0.03


def test_four_bar_with_every_candidate_drops_the_curved_link():
    sim, pt, res = _search("four_bar", SelectionConfig(), n_frames=200, seed=0)
    assert res.dof == 1
    assert {e.key for e in res.edges} == _true_links(sim, pt)
    assert all(e.model.type_name == "rotational" for e in res.edges)


def test_scissor_closes_its_loop():
    sim, pt, res = _search("scissor", PARAMETRIC)
    assert res.dof == 1
    assert {e.key for e in res.edges} == _true_links(sim, pt)


def test_search_over_forked_workers_takes_the_same_steps(monkeypatch):
    """The search's rounds scored over two forked workers choose the same moves, costs
    and DOF as in one process."""
    from vision_artic.learning import forking, structure

    if not forking.fork_workers():
        pytest.skip("workers are not forked on this platform")
    sim = simulate("scissor", n_frames=200, seed=1, noise=NOISE)
    _, pt = build_parts(sim.tracks)
    results = score_pairs(candidate_pairs(pt, 4), PARAMETRIC, n_jobs=1)
    G, tree = choose_tree(list(pt.ids), results, PARAMETRIC, root=pt.ids[0])
    serial = select_structure(pt, G, tree, PARAMETRIC, pt.ids[0], n_jobs=1)
    spread = []
    real_map = structure.ForkedPool.map

    def map_(self, fn, items):
        if self.n > 1 and len(items) > 1:
            spread.append((fn.__name__, len(items)))
        return real_map(self, fn, items)

    monkeypatch.setattr(structure.ForkedPool, "map", map_)
    forked = select_structure(pt, G, tree, PARAMETRIC, pt.ids[0], n_jobs=2)
    assert any(name == "_score_task" for name, _ in spread)  # scored in the workers
    assert forked.steps == serial.steps and serial.steps
    assert forked.dof == serial.dof == 1
    assert forked.score.cost == pytest.approx(serial.score.cost, abs=1e-9)
    assert {e.key for e in forked.edges} == {e.key for e in serial.edges}


@pytest.mark.parametrize("name", ["yard_stick", "cabinet"])
def test_open_chains_stay_open(name):
    sim, pt, res = _search(name, PARAMETRIC)
    assert len(res.edges) == len(pt.ids) - 1
    assert res.steps == []
    assert {e.key for e in res.edges} == _true_links(sim, pt)
    assert res.dof == sum(lk["dof"] for lk in sim.ground_truth()["links"])


def test_mechanism_without_loops_has_the_links_dof(four_bar):
    _, pt, res = four_bar
    tree_only = [e for e in res.edges if e.key != frozenset(("p2", "p3"))]
    mech = Mechanism(pt.ids[0], tree_only)
    theta = mech.initial_configurations({p: pt.poses[p] for p in pt.ids})
    assert not mech.loops and mech.dof_at(theta) == 3


# --------------------------------------------------------------------------- the model


@pytest.fixture(scope="module")
def four_bar_model():
    from vision_artic.core.learn_config import LearnConfig
    from vision_artic.learning.learn import learn

    sim = simulate("four_bar", n_frames=200, seed=1, noise=NOISE)
    _, pt = build_parts(sim.tracks)
    return sim, pt, learn(pt, LearnConfig(selection=PARAMETRIC, n_jobs=1))


def test_learn_finds_the_loop(four_bar_model):
    from vision_artic.sim.truth import compare_with_truth

    sim, pt, model = four_bar_model
    assert model.dof == 1
    assert len(model.loop_links) == 1 and len(model.tree_links) == 3
    assert compare_with_truth(model, sim.ground_truth()) == []
    assert model.settings["structure"] == "graph"


def test_sampled_configurations_close_the_loop(four_bar_model):
    _, _, model = four_bar_model
    q, root_T = model.sample_configurations(60, random_state=3)
    assert set(root_T) == set(model.parts)
    for lk in model.loop_links:  # 0.05 noise units: 0.5 mm, 0.14 deg
        e_p, e_r = pose_errors(lk.model.forward(q[lk.name]),
                               relative(root_T[lk.parent], root_T[lk.child]))
        assert e_p.max() < 0.001 and e_r.max() < 0.005
    for lk in model.links:  # inside the observed ranges (widened by 5%)
        key = lk.name if lk.loop else lk.child
        (lo, hi), = lk.latent_range
        assert np.all(q[key] >= lo - 0.06 * (hi - lo)) and np.all(q[key] <= hi + 0.06 * (hi - lo))
    # one latent value fixes the others: the crank's range is covered, the rest follows
    crank = next(lk for lk in model.tree_links if {lk.parent, lk.child} == {"p0", "p1"})
    assert np.ptp(q[crank.child]) > 0.8 * np.ptp(crank.latent_range)
    # the tree's prediction of the sampled latents is the returned poses
    tree_q = {lk.child: q[lk.child] for lk in model.tree_links}
    again = model.predict_part_poses(tree_q)
    assert all(np.allclose(again[p], root_T[p]) for p in model.parts)


def test_projected_configurations_explain_the_observations(four_bar_model):
    _, pt, model = four_bar_model
    sim = four_bar_model[0]
    frames = pt.frames["p0"][:50]
    poses = {p: pt.poses[p][np.searchsorted(pt.frames[p], frames)] for p in pt.ids}
    q = model.project_part_poses(poses)
    pred = model.predict_part_poses({lk.child: q[lk.child] for lk in model.tree_links})
    true = {p: sim.cam_T_marker[pt.markers[p][0]][frames] for p in pt.ids}
    for p in pt.ids[1:]:  # against the noiseless poses: within the marker noise
        e_p, _ = pose_errors(pred[p], relative(true["p0"], true[p]))
        assert np.mean(e_p) < 0.003, (p, np.mean(e_p))


def test_model_file_round_trip_keeps_loops_and_dof(four_bar_model, tmp_path):
    from vision_artic.io.model_file import model_to_dict, read_model, write_model

    _, _, model = four_bar_model
    path = tmp_path / "model.json"
    write_model(path, model)
    d = model_to_dict(model)
    assert d["dof"] == 1
    assert [lk.get("loop", False) for lk in d["links"]] == [lk.loop for lk in model.links]
    back = read_model(path)
    assert back.dof == 1
    assert [(lk.parent, lk.child, lk.loop) for lk in back.links] == [
        (lk.parent, lk.child, lk.loop) for lk in model.links]
    q, root_T = back.sample_configurations(10, random_state=0)
    assert len(root_T["p3"]) == 10


def test_model_file_refuses_a_loop_model_without_dof(four_bar_model):
    from vision_artic.errors import VisionArticError
    from vision_artic.io.model_file import model_to_dict, validate_model_dict

    d = model_to_dict(four_bar_model[2])
    del d["dof"]
    with pytest.raises(VisionArticError, match="'dof'"):
        validate_model_dict(d, "m.json")
    d = model_to_dict(four_bar_model[2])
    for lk in d["links"]:
        lk.pop("loop", None)
    with pytest.raises(VisionArticError, match="spanning tree"):
        validate_model_dict(d, "m.json")


def test_report_and_export_state_the_loop(four_bar_model):
    from vision_artic.export.urdf_model import urdf_model
    from vision_artic.report import links_table, model_markdown

    model = four_bar_model[2]
    assert "mechanism DOF 1" in model_markdown(model)
    assert "(loop)" in links_table(model) and "mechanism DOF 1" in links_table(model)
    urdf = urdf_model(model, "four_bar")
    loop = model.loop_links[0]
    assert any(n.startswith(f"{loop.parent}-{loop.child}") and "loop" in n for n in urdf.notes)
    assert len([j for j in urdf.joints if j.type == "revolute"]) == 3


def test_evaluate_takes_the_mechanism_configuration(four_bar_model):
    """evaluate judges a closed chain at its jointly fitted configuration: on a new
    recording of the four-bar every link, the loop link too, is within 1.5x its own
    held-out error from learning (the constrained configuration costs a little: 4.4 ->
    5.5 mm on the loop link against each link alone), and each link's error is the one at
    the configuration the whole mechanism implies."""
    from vision_artic.learning.evaluate import evaluate, evaluate_tracks, model_part_tracks

    model = four_bar_model[2]
    other = simulate("four_bar", n_frames=120, seed=7, noise=NOISE)
    rows = evaluate_tracks(model, other.tracks)
    assert [r.loop for r in rows] == [lk.loop for lk in model.links]
    for r, lk in zip(rows, model.links, strict=True):
        assert r.n > 50 and r.position_error < 1.5 * lk.error["position"], r
    pt = model_part_tracks(model, other.tracks)
    frames = pt.frames["p0"]
    for p in model.parts:
        frames = np.intersect1d(frames, pt.frames[p])
    poses = {p: pt.poses[p][np.searchsorted(pt.frames[p], frames)] for p in model.parts}
    q = model.project_part_poses(poses)
    loop = model.loop_links[0]
    _, T = pt.pair(loop.parent, loop.child)
    assert len(frames) == len(T) == 120  # every part seen in every frame
    e_p, _ = pose_errors(loop.model.forward(q[loop.name]), T)
    row = next(r for r in evaluate(model, pt) if r.loop)
    assert row.position_error == pytest.approx(float(np.mean(e_p)))


def test_cli_learn_structure_option(tmp_path):
    """`learn` closes the four-bar's loop by default; --structure tree keeps the MST."""
    import json

    from vision_artic.cli.main import main
    from vision_artic.io.tracks import write_tracks

    sim = simulate("four_bar", n_frames=120, seed=1, noise=NOISE)
    tracks = tmp_path / "tracks.csv"
    write_tracks(tracks, sim.tracks)
    out = {}
    for structure in ("graph", "tree"):
        path = tmp_path / f"{structure}.json"
        assert main(["learn", str(tracks), "-o", str(path), "--structure", structure,
                     "--no-progress"]) == 0
        out[structure] = json.loads(path.read_text())
    assert out["graph"]["dof"] == 1 and sum(lk.get("loop", False)
                                            for lk in out["graph"]["links"]) == 1
    assert out["tree"]["dof"] == 3 and not any(lk.get("loop") for lk in out["tree"]["links"])
    assert out["tree"]["settings"]["structure"] == "tree"
    assert main(["learn", str(tracks), "-o", str(tmp_path / "x.json"),
                 "--structure", "loops"]) == 2
