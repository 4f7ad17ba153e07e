"""`vision-artic process` on every shipped video: the right parts, tree and joint types,
each stage's output on disk, and a recording that holds what it should (read back)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vision_artic.cli.main import main
from vision_artic.io.model_file import read_model, read_model_dict
from vision_artic.io.tracks import read_tracks
from vision_artic.recording.reader import read_recording_summary
from vision_artic.sim.truth import compare_with_truth

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
SCENES = ["table_on_floor", "cabinet", "microwave", "garage_door", "yard_stick", "four_bar",
          "valve", "lamp_head"]
#: Scenes processed with the default error bars, and the method each link's get (the
#: others run without: the error bars' own tests are in test_uncertainty.py).
DEFAULT_BARS = {"table_on_floor": "gp_predictive", "microwave":
               "block_bootstrap+tracker_bias+noise_bias"}


@pytest.fixture(scope="module", params=SCENES)
def processed(request, tmp_path_factory):
    scene = request.param
    d = ROOT / "videos" / scene
    if not (d / "video.mp4").is_file():
        pytest.skip(f"{d}/video.mp4 not shipped")
    gt = json.loads((d / "ground_truth.json").read_text())
    sizes = ",".join(f"{k}={v}" for k, v in gt["marker_sizes"].items())
    out = tmp_path_factory.mktemp(scene)
    argv = ["process", str(d / "video.mp4"), "--calib", str(ROOT / "calib" / "camera_720p.yaml"),
            "--dict", gt["dictionary"], "--marker-sizes", sizes, "-o", str(out),
            "--no-progress"]
    if scene == "table_on_floor":
        # the shipped defaults, as the demo runs: with one CV repeat the 1-D and 2-D
        # LLE/GP costs of this video are a near tie (-10.84 against -10.80 nats)
        argv += ["--growth", "0.1,0.3,0.6,1"]
    else:
        argv += ["--repeats", "1"]
    if scene not in DEFAULT_BARS:  # error bars: see test_structure_and_types_match_the_truth
        argv += ["--uncertainty-boot", "0"]
    assert main(argv) == 0
    return scene, gt, out


def test_structure_and_types_match_the_truth(processed):
    scene, gt, out = processed
    model = read_model(out / "model.json")
    assert compare_with_truth(model, gt) == [], scene
    if scene == "cabinet":  # the body's two markers form one super-marker
        assert sorted(model.markers.values())[0] == [0, 1]
    links = read_model_dict(out / "model.json")["links"]
    methods = [lk.get("uncertainty", {}).get("method") for lk in links]
    if scene in DEFAULT_BARS:  # the default error bars; a hinge's with the tracker's term
        assert methods == [DEFAULT_BARS[scene]] * len(links), methods
    else:
        assert methods == [None] * len(links), methods


def test_rotational_axes_near_the_truth(processed):
    scene, gt, out = processed
    model = read_model_dict(out / "model.json")
    by_markers = {p["id"]: p["markers"][0] for p in model["parts"]}
    for lk in model["links"]:
        if lk["type"] != "rotational":
            continue
        pair = (by_markers[lk["parent"]], by_markers[lk["child"]])
        truth = next((t for t in gt["links"]
                      if (t["parent_marker"], t["child_marker"]) == pair), None)
        if truth is None:
            # a closed chain may take the loop's other side as the tree link, reversed:
            # the truth's axis is in the other part's frame (the structure is checked
            # by compare_with_truth)
            assert scene == "four_bar" and any(
                (t["child_marker"], t["parent_marker"]) == pair for t in gt["links"])
            continue
        cos = abs(np.dot(lk["params"]["axis"], truth["axis"]))
        assert np.degrees(np.arccos(min(cos, 1.0))) < 3.0, (scene, lk["params"]["axis"])
        # the learned centre lies on the true axis (within 1.5 cm)
        c = np.subtract(lk["params"]["center"], truth["center"])
        off_axis = np.linalg.norm(c - np.dot(c, truth["axis"]) * np.asarray(truth["axis"]))
        assert off_axis < 0.015, (scene, off_axis)


def test_tracks_and_recording_written_and_readable(processed):
    scene, gt, out = processed
    tracks = read_tracks(out / "tracks.csv")
    assert set(tracks.markers) == {m["id"] for m in gt["markers"]}
    s = read_recording_summary(out / "recording.rrd")
    assert {"frame", "time"} <= set(s["timelines"])
    paths = {e["path"] for e in s["entities"]}
    assert any(p.startswith("/camera/markers/") for p in paths)
    assert any(p.startswith("/camera/parts/") for p in paths)
    assert any("graph" in p for p in paths)
    assert s["model"]["links"] == read_model_dict(out / "model.json")["links"]
    assert s["video"], "the video is referenced as a video asset"


#: The URDF joints each shipped video's model exports to (docs/formats.md, "URDF"): an
#: LLE/GP link becomes the joint explaining its observations within twice its own error
#: (the table's floor: planar) or fixed (the garage door's panel); a loop link is left out.
URDF_JOINTS = {"table_on_floor": ["planar"], "cabinet": ["prismatic", "prismatic"],
               "microwave": ["revolute"], "garage_door": ["fixed"],
               "yard_stick": ["revolute"] * 3, "four_bar": ["revolute"] * 3,
               # a screw: its turn (the joint <parent>__<child>); a ball: its first turn
               "valve": ["revolute"], "lamp_head": ["revolute"]}


def test_model_exports_to_a_urdf_with_the_models_kinematics(processed, tmp_path):
    """Every shipped video's model as URDF (read with yourdfpy): the expected joints, and
    where they are revolute or prismatic, the URDF's forward kinematics at sampled
    configurations are the model's part poses (0.1 mm, 0.01 deg)."""
    from urdf_fk import MAX_ORIENTATION_ERROR, MAX_POSITION_ERROR_M, export_urdf, fk_errors

    scene, _, out = processed
    model = read_model(out / "model.json")
    _, _, robot = export_urdf(model, tmp_path, scene)
    names = {f"{lk.parent}__{lk.child}" for lk in model.tree_links}
    kinds = sorted(j.type for j in robot.robot.joints if j.name in names)
    assert kinds == sorted(URDF_JOINTS[scene])
    if set(kinds) <= {"revolute", "prismatic"}:
        pos, rot = fk_errors(model, robot, n=10)
        assert pos < MAX_POSITION_ERROR_M and rot < MAX_ORIENTATION_ERROR, (scene, pos, rot)


def test_smoothing_groups_on_raw_tracks_and_smooths_parts_and_tracks(tmp_path):
    """``process --smoothing cv`` on the shipped cabinet: the markers are grouped on the raw
    tracks (on smoothed ones the rigidity test misjudges their noise: the rendered cabinet
    of benchmarks/track_accuracy.py lost its body's pair), the learner gets the fused part
    poses smoothed, and the written tracks are the smoothed raw ones, nearer the truth."""
    from vision_artic.core.process_config import ProcessConfig
    from vision_artic.core.track_config import TrackConfig
    from vision_artic.geometry import pose_errors
    from vision_artic.io.calibration import read_calibration
    from vision_artic.io.video import open_frames
    from vision_artic.pipeline import build_learnable_parts, process_video
    from vision_artic.tracking.smoothing import smooth_tracks
    from vision_artic.tracking.track import track_video

    d = ROOT / "videos" / "cabinet"
    gt = json.loads((d / "ground_truth.json").read_text())
    sizes = {int(k): float(v) for k, v in gt["marker_sizes"].items()}
    cam = read_calibration(d / "calib.yaml")
    config = ProcessConfig(track=TrackConfig(marker_sizes=sizes, smoothing="cv"))
    config.learn.selection.repeats = 1
    config.learn.uncertainty.n_boot = 0
    res = process_video(d / "video.mp4", cam, tmp_path, config, write_recording=False)
    raw = track_video(open_frames(d / "video.mp4"),
                      cam, TrackConfig(marker_sizes=sizes, smoothing="none"),
                      progress=False)
    grouping, want = build_learnable_parts(raw, cam, config.track, config.grouping,
                                           source=str(d / "video.mp4"), smooth=True)
    assert sorted(sorted(g) for g in grouping.groups_) == [[0, 1], [2], [3]]
    _, unsmoothed = build_learnable_parts(raw, cam, config.track, config.grouping)
    for pid in want.ids:
        np.testing.assert_allclose(res.parts.poses[pid], want.poses[pid], atol=1e-9)
        assert np.abs(res.parts.poses[pid] - unsmoothed.poses[pid]).max() > 1e-4
    written = read_tracks(tmp_path / "tracks.csv")
    np.testing.assert_allclose(written.matrices(), smooth_tracks(raw).matrices(), atol=1e-6)
    truth = read_tracks(d / "tracks_gt.csv")
    key = {(f, m): k for k, (f, m) in enumerate(zip(truth.frame, truth.marker, strict=True))}
    T_true = truth.matrices()[[key[(f, m)] for f, m in zip(raw.frame, raw.marker,
                                                             strict=True)]]
    raw_rot = np.median(pose_errors(raw.matrices(), T_true)[1])
    smooth_rot = np.median(pose_errors(written.matrices(), T_true)[1])
    assert smooth_rot < 0.9 * raw_rot, (np.degrees(raw_rot), np.degrees(smooth_rot))


def test_demo_growth_is_what_the_readme_shows(processed):
    """The table demo's growth sequence (pipelines/table_on_floor.py: DEFAULT_GROWTH on
    the video's tracks, the default learner) is the one the README's first run shows."""
    scene, gt, out = processed
    if scene != "table_on_floor":
        pytest.skip("the demo is the table on the floor")
    from vision_artic.core.grouping_config import video_grouping_config
    from vision_artic.core.learn_config import LearnConfig
    from vision_artic.core.process_config import DEFAULT_GROWTH
    from vision_artic.core.track_config import TrackConfig
    from vision_artic.io.calibration import read_calibration
    from vision_artic.pipeline import build_learnable_parts, learn_growth
    from vision_artic.report import growth_text

    sizes = {int(k): float(v) for k, v in gt["marker_sizes"].items()}
    track = TrackConfig(dictionary=gt["dictionary"], marker_size_m=next(iter(sizes.values())),
                        marker_sizes=sizes)
    _, parts = build_learnable_parts(read_tracks(out / "tracks.csv"),
                                     read_calibration(ROOT / "calib" / "camera_720p.yaml"),
                                     track, video_grouping_config())
    text = growth_text(learn_growth(parts, LearnConfig(progress=False), DEFAULT_GROWTH))
    readme = (ROOT / "README.md").read_text()
    assert f"    growth: {text}\n" in readme, text
