"""`--static-camera`: the frame the poses are in becomes the part ``camera`` (no markers,
the model's root), so one marker on a door seen from a tripod gives its hinge; without
the flag such a run exits 2 naming the flag. Simulated tracks, a rendered video and the
real articulation logs (one body each, in a fixed frame)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vision_artic import sim
from vision_artic.cli.main import main
from vision_artic.core.learn_config import LearnConfig
from vision_artic.core.part_tracks import CAMERA_PART, PartTracks
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.errors import VisionArticError
from vision_artic.io.model_file import read_model, read_model_dict, write_model
from vision_artic.io.tracks import read_tracks, write_tracks
from vision_artic.learning.evaluate import evaluate_tracks
from vision_artic.learning.learn import learn

FAST = LearnConfig(selection=SelectionConfig(repeats=1, max_dof=1), progress=False)
DOOR = 1  # the microwave's door marker (0 is on the body)


def _angle_deg(a, b) -> float:
    return float(np.degrees(np.arccos(min(1.0, abs(np.dot(a, b))))))


@pytest.fixture(scope="module")
def microwave():
    return sim.simulate("microwave", n_frames=80, seed=3, noise=(0.002, 0.01))


def _hinge_in_camera(s) -> tuple[np.ndarray, np.ndarray]:
    """The true hinge axis and a point on it in the camera frame (the body is fixed)."""
    gt = s.ground_truth()["links"][0]
    cam_T_body = s.cam_T_marker[gt["parent_marker"]][0]
    R, t = cam_T_body[:3, :3], cam_T_body[:3, 3]
    return R @ np.asarray(gt["axis"]), R @ np.asarray(gt["center"]) + t


def test_with_static_camera_adds_the_fixed_frame():
    frames = {1: np.arange(0, 10), 4: np.arange(5, 15)}
    fr = np.concatenate(list(frames.values()))
    mk = np.concatenate([np.full(len(f), m) for m, f in frames.items()])
    from vision_artic.core.tracks import Tracks

    t = Tracks(fr, fr / 30.0, mk, np.ones((len(fr), 3)), np.tile([0, 0, 0, 1.0], (len(fr), 1)),
               source="t.csv", names={4: "lid"})
    pt = PartTracks.from_tracks(t).with_static_camera()
    assert pt.ids == [CAMERA_PART, "p0", "p1"] and pt.markers[CAMERA_PART] == []
    assert pt.names == {"p1": "lid"}
    np.testing.assert_array_equal(pt.frames[CAMERA_PART], np.arange(15))
    np.testing.assert_array_equal(pt.poses[CAMERA_PART], np.broadcast_to(np.eye(4), (15, 4, 4)))
    frames_c, T = pt.pair(CAMERA_PART, "p1")  # camera_T_p1 is the tracks' pose of marker 4
    np.testing.assert_array_equal(frames_c, np.arange(5, 15))
    np.testing.assert_allclose(T[:, :3, 3], 1.0)
    cut = pt.truncated(6)
    assert cut.ids == [CAMERA_PART, "p0", "p1"] and len(cut.frames[CAMERA_PART]) == 7
    assert pt.with_static_camera() is pt
    with pytest.raises(VisionArticError, match="only one part.*static_camera"):
        PartTracks.from_tracks(t.select(t.marker == 1)).check_learnable()


def test_single_door_marker_gives_the_hinge(microwave, tmp_path):
    s = microwave
    door = s.tracks.select(s.tracks.marker == DOOR)
    model = learn(PartTracks.from_tracks(door).with_static_camera(), FAST)
    assert model.root == CAMERA_PART and model.parts == [CAMERA_PART, "p0"]
    (lk,) = model.links
    assert (lk.parent, lk.child, lk.type, lk.dof) == (CAMERA_PART, "p0", "rotational", 1)
    axis, center = _hinge_in_camera(s)
    p = lk.model.params_dict()
    assert _angle_deg(p["axis"], axis) < 1.0
    d = center - np.asarray(p["center"])
    assert np.linalg.norm(d - np.dot(d, axis) * axis) < 0.005  # the true hinge on the axis
    q = s.q[0][door.frame]  # the door's true opening angle in the observed frames
    assert np.ptp(lk.latent_range) == pytest.approx(np.ptp(q), abs=np.radians(2))
    # MODEL.json: the camera part has no markers and is the root; read back, evaluated
    path = tmp_path / "m.json"
    write_model(path, model)
    d = read_model_dict(path)
    assert d["root"] == CAMERA_PART and d["parts"][0] == {"id": CAMERA_PART, "markers": []}
    back = read_model(path)
    assert back.markers[CAMERA_PART] == [] and back.root == CAMERA_PART
    s2 = sim.simulate("microwave", n_frames=40, seed=8, noise=(0.002, 0.01))
    (row,) = evaluate_tracks(back, s2.tracks.select(s2.tracks.marker == DOOR))
    assert row.n == 40 and row.position_error < 0.004
    assert row.orientation_error < np.radians(1.5)


def test_static_camera_with_several_markers(microwave):
    s = microwave
    model = learn(PartTracks.from_tracks(s.tracks).with_static_camera(), FAST)
    assert model.root == CAMERA_PART and model.parts == [CAMERA_PART, "p0", "p1"]
    types = {frozenset((lk.parent, lk.child)): lk.type for lk in model.links}
    # the body stands still before the camera: rigid; the door turns on a hinge, hung
    # off the camera or off the body (the same motion: which one is the noise's choice)
    assert types.pop(frozenset((CAMERA_PART, "p0"))) == "rigid"
    ((edge, kind),) = types.items()
    assert "p1" in edge and kind == "rotational"
    # the tracks hold no camera marker: evaluate puts the camera at the identity
    rows = evaluate_tracks(model, s.tracks)
    assert all(r.n == 80 and r.position_error < 0.005 for r in rows)


def _door_csv(s, path: Path) -> Path:
    write_tracks(path, s.tracks.select(s.tracks.marker == DOOR))
    return path


def test_cli_learn_and_evaluate(microwave, tmp_path, capsys):
    tracks = _door_csv(microwave, tmp_path / "door.csv")
    out = tmp_path / "m.json"
    # without the flag: exit 2, one line that names the file and --static-camera
    assert main(["learn", str(tracks), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(tracks) in err[0] and "--static-camera" in err[0], err
    assert not out.exists()
    assert main(["learn", str(tracks), "-o", str(out), "--static-camera", "--max-dof", "1",
                 "--repeats", "1", "--no-progress"]) == 0
    assert "camera" in capsys.readouterr().out
    d = read_model_dict(out)
    assert d["root"] == "camera" and d["parts"] == [{"id": "camera", "markers": []},
                                                    {"id": "p0", "markers": [DOOR]}]
    assert d["links"][0]["type"] == "rotational"
    assert main(["evaluate", str(out), str(tracks), "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)["links"]
    assert row["parent"] == "camera" and row["n"] == 80 and row["position_error"] < 0.004


# --------------------------------------------------------------------------- video


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    d = tmp_path_factory.mktemp("microwave")
    assert main(["render", "microwave", "-o", str(d), "--seconds", "3", "--width", "640",
                 "--height", "360"]) == 0
    return d


def _process(d: Path, out: Path, *extra: str) -> list[str]:
    gt = json.loads((d / "ground_truth.json").read_text())
    return ["process", str(d / "video.mp4"), "--calib", str(d / "calib.yaml"),
            "--dict", gt["dictionary"], "--marker-size", str(gt["marker_sizes"][str(DOOR)]),
            "--ids", str(DOOR), "-o", str(out), "--no-progress", "--repeats", "1",
            "--uncertainty-boot", "0", *extra]


@pytest.mark.slow
def test_process_one_marker_needs_the_flag(rendered, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(_process(rendered, out)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "only one part" in err[0] and "--static-camera" in err[0], err
    assert read_tracks(out / "tracks.csv").markers == [DOOR]  # the tracks are kept
    assert not (out / "model.json").exists()


@pytest.mark.slow
def test_process_static_camera_finds_the_hinge(rendered, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(_process(rendered, out, "--static-camera")) == 0
    capsys.readouterr()
    model = read_model(out / "model.json")
    assert model.root == "camera" and model.markers == {"camera": [], "p0": [DOOR]}
    (lk,) = model.links
    assert (lk.parent, lk.type) == ("camera", "rotational")
    gt = json.loads((rendered / "ground_truth.json").read_text())
    cam_T_world = np.asarray(gt["cam_T_world"])
    # the hinge is vertical in the world: its axis in the camera frame is R @ (0, 0, +-1)
    axis = cam_T_world[:3, :3] @ np.array([0.0, 0.0, 1.0])
    assert _angle_deg(lk.model.params_dict()["axis"], axis) < 3.0
    assert np.degrees(np.ptp(lk.latent_range)) > 45
    assert lk.error["position"] < 0.005
    assert (out / "recording.rrd").stat().st_size > 0
    # evaluate the model on the video's own tracks (no camera marker in them)
    assert main(["evaluate", str(out / "model.json"), str(out / "tracks.csv"), "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)["links"]
    assert row["n"] == len(read_tracks(out / "tracks.csv")) and row["position_error"] < 0.005


# --------------------------------------------------------------------------- real logs


@pytest.mark.parametrize("name, label", [("M2U00394", "prismatic"), ("M2U00401", "rotational")])
@pytest.mark.real
def test_real_log_one_body_in_a_fixed_frame(data_dir, tmp_path, capsys, name, label):
    from vision_artic.io.articulation_logs import MOVING_MARKER, read_articulation_log

    path = data_dir / "articulation" / "kitchen" / f"{name}.log"
    if not path.is_file():
        pytest.skip(f"{path} not present")
    t = read_articulation_log(path)
    tracks = tmp_path / f"{name}.csv"
    write_tracks(tracks, t.select(t.marker == MOVING_MARKER))  # the body alone
    out = tmp_path / "m.json"
    assert main(["learn", str(tracks), "-o", str(out), "--static-camera", "--no-progress"]) == 0
    capsys.readouterr()
    d = read_model_dict(out)
    (lk,) = d["links"]
    assert (d["root"], lk["parent"], lk["type"]) == ("camera", "camera", label), \
        [(c["type"], c["dof"], c["cost"]) for c in lk["candidates"]]
    assert lk["error"]["position"] < 0.005
