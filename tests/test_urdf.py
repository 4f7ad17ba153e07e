"""URDF export: the forward kinematics of the exported URDF (read back with yourdfpy)
reproduce the model's part poses for every revolute, prismatic and fixed link (a chain:
the yard stick; a tree: the cabinet; a static camera on a real kitchen log); LLE/GP links
become planar (the table on the floor), revolute (a door learned as LLE/GP) or, when no
parametric joint explains them, fixed at the median configuration (the garage door),
each with an XML comment and a warning; loop links are left out; bad input exits 2."""

from __future__ import annotations

import dataclasses
import logging
import subprocess
import sys

import numpy as np
import pytest
import yourdfpy
from scipy.spatial.transform import Rotation
from urdf_fk import MAX_ORIENTATION_ERROR, MAX_POSITION_ERROR_M
from urdf_fk import export_urdf as _export
from urdf_fk import fk_errors as _fk_errors

from vision_artic import sim
from vision_artic.cli.main import main
from vision_artic.core.learn_config import LearnConfig
from vision_artic.core.part_tracks import PartTracks
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.export.urdf_model import urdf_model
from vision_artic.geometry import pose_errors, rot_about
from vision_artic.io.model_file import read_model, write_model
from vision_artic.io.tracks import write_tracks
from vision_artic.io.urdf import urdf_xml
from vision_artic.learning.learn import learn
from vision_artic.learning.models.rigid import RigidLink


def _learn(name: str, n_frames: int, max_dof: int = 1, **selection):
    s = sim.simulate(name, n_frames=n_frames, seed=0, noise=(0.002, 0.01))
    config = LearnConfig(selection=SelectionConfig(repeats=1, max_dof=max_dof, **selection),
                         progress=False)
    return s, learn(PartTracks.from_tracks(s.tracks), config)


def _joints(robot):
    return {j.name: j for j in robot.robot.joints}


@pytest.fixture(scope="module")
def yard_stick():
    return _learn("yard_stick", 60)


def test_yard_stick_is_a_chain_of_three_revolute_joints(yard_stick, tmp_path):
    _, model = yard_stick
    assert [lk.type for lk in model.links] == ["rotational"] * 3
    urdf, _, robot = _export(model, tmp_path)
    joints = _joints(robot)
    assert {n for n, j in joints.items() if j.type == "revolute"} == {
        "p0__p1", "p1__p2", "p2__p3"}
    assert {lk.name for lk in robot.robot.links} == {
        "p0", "p1", "p2", "p3", "p1_hinge", "p2_hinge", "p3_hinge"}
    for lk in model.links:
        j = joints[f"{lk.parent}__{lk.child}"]
        assert (j.parent, j.child) == (lk.parent, f"{lk.child}_hinge")
        np.testing.assert_allclose([j.limit.lower, j.limit.upper], lk.latent_range[0])
        # the hinge frame sits on the axis: z is the model's axis in the parent frame
        np.testing.assert_allclose(j.origin[:3, :3] @ j.axis, lk.model.axis_, atol=1e-12)
    assert urdf.notes == []
    pos, rot = _fk_errors(model, robot)
    assert pos < MAX_POSITION_ERROR_M and rot < MAX_ORIENTATION_ERROR, (pos, rot)


def test_cabinet_is_a_tree(tmp_path):
    _, model = _learn("cabinet", 60)
    types = sorted(lk.type for lk in model.links)
    assert types.count("prismatic") == 2, types
    _, path, robot = _export(model, tmp_path)
    joints = _joints(robot)
    prismatic = [j for j in joints.values() if j.type == "prismatic"]
    assert len(prismatic) == 2 and {j.parent for j in prismatic} == {model.root}
    for lk in model.links:
        j = joints[f"{lk.parent}__{lk.child}"]
        assert j.type == {"prismatic": "prismatic", "rigid": "fixed"}[lk.type]
        assert j.child == lk.child  # a prismatic joint needs no frame link
    pos, rot = _fk_errors(model, robot)
    assert pos < MAX_POSITION_ERROR_M and rot < MAX_ORIENTATION_ERROR, (pos, rot)
    text = path.read_text()
    assert "placeholders" in text and text.count("<box ") == len(model.parts)


@pytest.mark.real
def test_static_camera_on_a_real_log(data_dir, tmp_path, capsys):
    from vision_artic.io.articulation_logs import MOVING_MARKER, read_articulation_log

    t = read_articulation_log(data_dir / "articulation" / "kitchen" / "M2U00401.log")
    tracks = tmp_path / "door.csv"
    write_tracks(tracks, t.select(t.marker == MOVING_MARKER))
    model_path, urdf_path = tmp_path / "m.json", tmp_path / "door.urdf"
    assert main(["learn", str(tracks), "-o", str(model_path), "--static-camera",
                 "--no-progress", "--max-dof", "1"]) == 0
    assert main(["export", str(model_path), "-o", str(urdf_path)]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == (
        f"wrote {urdf_path}: 3 links, joints fixed 1, revolute 1")
    model = read_model(model_path)
    robot = yourdfpy.URDF.load(str(urdf_path), load_meshes=False)
    assert robot.base_link == "camera" and robot.robot.name == "door"
    assert _joints(robot)["camera__p0"].type == "revolute"
    pos, rot = _fk_errors(model, robot)
    assert pos < MAX_POSITION_ERROR_M and rot < MAX_ORIENTATION_ERROR, (pos, rot)


def test_table_on_floor_is_planar(tmp_path, caplog):
    s, model = _learn("table_on_floor", 120, max_dof=2)
    (lk,) = model.links
    assert (lk.type, lk.dof) == ("lle_gp", 2)
    with caplog.at_level(logging.WARNING, logger="vision_artic.export.urdf_model"):
        urdf, path, robot = _export(model, tmp_path)
    (joint,) = urdf.joints
    assert joint.type == "planar" and "exported as planar" in joint.note
    assert [r.getMessage() for r in caplog.records] == [joint.note]
    assert f"<!-- {joint.note} -->" in path.read_text()
    # yourdfpy reads the planar joint but does not move it (its forward kinematics keep
    # the origin): the frame and the axis are checked here by hand
    (read,) = robot.robot.joints
    np.testing.assert_allclose(read.origin, joint.origin, atol=1e-12)
    np.testing.assert_allclose(read.axis, joint.axis, atol=1e-12)
    # the axis is the floor's normal (the true plane of the motion), in the joint frame
    floor = next(m for m in s.object.markers if m.id == 0)
    world_T_floor = s.world_T_part["floor"][0] @ floor.part_T_marker
    normal = joint.origin[:3, :3].T @ world_T_floor[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    assert np.degrees(np.arccos(abs(normal @ joint.axis))) < 1.0
    # configurations (x, y, theta) reproduce the model's poses over its latent range:
    # J @ [rot(axis, theta), x u + y v] with u, v spanning the plane normal to the axis
    planar = joint.source
    assert abs(planar.u @ joint.axis) < 1e-12 and abs(planar.v @ joint.axis) < 1e-12
    _, T = lk.sample_grid()
    x, y, theta = planar.project(T).T
    T_hat = np.tile(np.eye(4), (len(T), 1, 1))
    T_hat[:, :3, :3] = rot_about(joint.axis, theta)
    T_hat[:, :3, 3] = x[:, None] * planar.u + y[:, None] * planar.v
    e_p, e_r = pose_errors(joint.origin @ T_hat, T)
    assert np.mean(e_p) < 2 * lk.error["position"], (np.mean(e_p), lk.error)
    assert np.mean(e_r) < 2 * lk.error["orientation"], (np.mean(e_r), lk.error)
    assert np.ptp(x) > 0.3 and np.ptp(y) > 0.2  # the table's range, not a point


def test_lle_gp_door_becomes_revolute(tmp_path):
    _, model = _learn("microwave", 60, candidates=("rigid", "lle_gp"))
    (lk,) = model.links
    assert (lk.type, lk.dof) == ("lle_gp", 1)
    urdf, _, robot = _export(model, tmp_path)
    joint = urdf.joints[0]
    assert joint.type == "revolute" and "exported as revolute" in joint.note
    # the URDF at the revolute's value for each model pose: within twice the link's error
    q, poses = model.sample_configurations(20, random_state=2)
    values = joint.source.project(poses["p1"])[:, 0]
    lo, hi = joint.limits
    assert np.all((values > lo - 0.05) & (values < hi + 0.05))
    e_p, e_r = [], []
    for v, T in zip(values, poses["p1"], strict=True):
        robot.update_cfg({"p0__p1": float(v)})
        err = pose_errors(robot.get_transform(frame_to="p1", frame_from="p0")[None], T[None])
        e_p.append(err[0][0])
        e_r.append(err[1][0])
    assert np.mean(e_p) < 2 * lk.error["position"], (np.mean(e_p), lk.error)
    assert np.mean(e_r) < 2 * lk.error["orientation"], (np.mean(e_r), lk.error)


def test_unexplained_lle_gp_is_fixed_with_a_comment_and_a_warning(tmp_path):
    _, model = _learn("garage_door", 80)
    (lk,) = model.links
    assert (lk.type, lk.dof) == ("lle_gp", 1)
    model_path, urdf_path = tmp_path / "m.json", tmp_path / "garage.urdf"
    write_model(model_path, model)
    run = subprocess.run([sys.executable, "-m", "vision_artic", "export", str(model_path),
                          "-o", str(urdf_path)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    (warning,) = run.stderr.splitlines()
    assert warning.startswith("WARNING") and "p0-p1: lle_gp link (1-DOF)" in warning
    assert "exported as fixed at the median configuration" in warning
    text = urdf_path.read_text()
    assert warning.split(": ", 1)[1] in text and "<!-- p0-p1: lle_gp" in text
    robot = yourdfpy.URDF.load(str(urdf_path), load_meshes=False)
    assert _joints(robot)["p0__p1"].type == "fixed"
    back = read_model(model_path).links[0]
    q = np.median(back.model.project(back.fit_poses), axis=0)
    pos, rot = pose_errors(robot.get_transform(frame_to="p1", frame_from="p0")[None],
                           back.model.forward(q[None]))
    assert pos[0] < MAX_POSITION_ERROR_M and rot[0] < MAX_ORIENTATION_ERROR


def test_a_loop_closing_link_is_left_out(yard_stick):
    _, model = yard_stick
    extra = dataclasses.replace(model.links[1], parent="p0", loop=True)  # p0-p1-p2 closed
    loop = dataclasses.replace(model, links=[*model.links, extra], dof=model.dof - 1)
    urdf = urdf_model(loop, "loop")
    assert urdf.notes == ["p0-p2: rotational link closes a loop; a URDF is a tree: left out"]
    assert [j.name for j in urdf.joints] == [j.name for j in urdf_model(model, "x").joints]
    assert "<!-- p0-p2: rotational link closes a loop" in urdf_xml(urdf)


def test_a_fixed_joint_at_pitch_90_degrees_keeps_its_pose(yard_stick, tmp_path, recwarn):
    # rpy at gimbal lock: the angles are not unique but still give the rotation
    _, model = yard_stick
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [0.3, np.pi / 2, 0.2]).as_matrix()
    T[:3, 3] = [0.1, -0.2, 0.3]
    rigid = RigidLink().fit(np.stack([T, T]))
    lk = dataclasses.replace(model.links[0], model=rigid, fit_poses=np.stack([T, T]))
    two = dataclasses.replace(model, parts=["p0", "p1"], links=[lk])
    _, _, robot = _export(two, tmp_path)
    pos, rot = pose_errors(robot.get_transform(frame_to="p1", frame_from="p0")[None], T[None])
    assert pos[0] < 1e-12 and rot[0] < 1e-6
    assert not [w for w in recwarn if "Gimbal" in str(w.message)]


def test_bad_input_exits_2_with_one_line(tmp_path, capsys):
    out = tmp_path / "x.urdf"
    missing = tmp_path / "missing.json"
    assert main(["export", str(missing), "-o", str(out)]) == 2
    corrupt = tmp_path / "corrupt.json"
    corrupt.write_text('{"format": "vision-artic/model", "version": 1, "parts": [')
    assert main(["export", str(corrupt), "-o", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and str(missing) in err[0] and "not found" in err[0]
    assert str(corrupt) in err[1] and "not valid JSON" in err[1]
    assert not out.exists()


def _one_link_model(link_model, T):
    from vision_artic.core.model import KinematicModel, Link

    link = Link(parent="p0", child="p1", model=link_model, cost=float("nan"), error={},
                candidates=[], n=len(T), fit_poses=T)
    return KinematicModel(parts=["p0", "p1"], markers={"p0": [0], "p1": [1]}, root="p0",
                          links=[link])


def test_a_helical_link_is_a_revolute_and_a_mimic_prismatic_joint(tmp_path):
    """The screw's advance rides on the turn: yourdfpy's forward kinematics (the mimic
    joint following its revolute one) reproduce the model's poses."""
    from vision_artic.learning.models.helical import HelicalLink

    q = np.linspace(0.0, 4.0, 60)
    axis = np.array([0.2, 0.1, 0.97]) / np.linalg.norm([0.2, 0.1, 0.97])
    T0 = np.eye(4)
    T0[:3, 3] = [0.1, 0.05, 0.02]
    T = HelicalLink.sim_motion(q[:, None], axis, np.array([0.02, 0.0, 0.1]),
                               {"pitch": 0.004}) @ T0
    m = HelicalLink(sigma_position=0.001, sigma_orientation=0.01).fit(T)
    model = _one_link_model(m, T)
    urdf, path, robot = _export(model, tmp_path)
    joints = _joints(robot)
    slide = joints["p1_screw_turn__p1_screw"]
    assert slide.type == "prismatic" and slide.mimic.joint == "p0__p1"
    assert slide.mimic.multiplier == pytest.approx(m.pitch_) and m.pitch_ == pytest.approx(0.004)
    assert "<mimic" in path.read_text()
    pos, rot = _fk_errors(model, robot)
    assert pos < 1e-9 and rot < 1e-9, (pos, rot)
