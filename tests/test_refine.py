"""Joint-constrained refinement (vision_artic.refine): a far, near-frontal door whose
per-marker poses are poor, re-estimated from the corners under its hinge."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.grouping_config import video_grouping_config
from vision_artic.core.learn_config import LearnConfig
from vision_artic.core.track_config import TrackConfig
from vision_artic.core.tracks import CORNER_COLUMNS, Tracks
from vision_artic.geometry import make_transforms, marker_corners, pose_errors, rot_about
from vision_artic.learning.learn import learn
from vision_artic.pipeline import build_learnable_parts
from vision_artic.refine import refine_model
from vision_artic.refine.joints import joint_params
from vision_artic.tracking.poses import estimate_pose

SIDE = 0.06
#: Hinge of the door in the body marker's frame (the validation cupboard's geometry).
AXIS, CENTRE = np.array([0.0, 1.0, 0.0]), np.array([0.05, 0.05, 0.02])


def _camera() -> CameraIntrinsics:
    K = np.array([[1000.0, 0, 640], [0, 1000.0, 360], [0, 0, 1]])
    return CameraIntrinsics(K, np.zeros(5), 1280, 720)


def _door_scene(seed: int, n: int = 60, noise_px: float = 0.1):
    """Tracks of a body marker (71) 2.2 m in front of the camera, head-on, and a door
    marker (72) 0.32 m from a vertical hinge, opening 0-80 degrees and back; each
    marker's corners with Gaussian noise (``noise_px``), its pose the IPPE solution
    nearer the truth (a tracker that resolved the ambiguity)."""
    rng = np.random.default_rng(seed)
    cam = _camera()
    cam_T_body = make_transforms(Rotation.from_euler("xy", [180, 4], degrees=True),
                                 np.array([[0.02, -0.01, 2.2]]))[0]
    body_T_door0 = make_transforms(None, (CENTRE + [0.32, 0.0, -0.02])[None])[0]
    q = np.radians(80) * np.sin(np.linspace(0, np.pi, n)) ** 2
    A = make_transforms(rot_about(AXIS, q), CENTRE - rot_about(AXIS, q) @ CENTRE)
    truth = {71: np.broadcast_to(cam_T_body, (n, 4, 4)), 72: cam_T_body @ A @ body_T_door0}
    rows = []
    for f in range(n):
        for m in (71, 72):
            T = truth[m][f]
            uv = cam.project_points(marker_corners(SIDE) @ T[:3, :3].T + T[:3, 3])
            uv = uv + rng.normal(0.0, noise_px, uv.shape)
            c = estimate_pose(uv, SIDE, cam)
            best = int(np.argmin([pose_errors(Tc[None], T[None])[1][0]
                                  for Tc in c.cam_T_marker]))
            rows.append((f, m, c.cam_T_marker[best], uv.reshape(8), c.reproj_err[best]))
    Tm = np.stack([r[2] for r in rows])
    extra = {col: np.array([r[3][i] for r in rows]) for i, col in enumerate(CORNER_COLUMNS)}
    extra["reproj_err"] = np.array([r[4] for r in rows])
    tracks = Tracks(frame=np.array([r[0] for r in rows]), time=np.array([r[0] / 30 for r in rows]),
                    marker=np.array([r[1] for r in rows]), position=Tm[:, :3, 3],
                    quat_xyzw=Rotation.from_matrix(Tm[:, :3, :3]).as_quat(), extra=extra)
    return tracks, cam


def _hinge_errors(model) -> tuple[float, float]:
    """Axis error (deg) and hinge line distance (mm, in the plane normal to the axis at
    the true centre) of the model's one link against the truth."""
    dev = model.links[0].model.uncertainty_deviations({"axis": AXIS, "center": CENTRE})
    return float(np.linalg.norm(dev["axis_deg"])), float(np.linalg.norm(dev["center_mm"]))


@pytest.fixture(scope="module")
def learned():
    tracks, cam = _door_scene(seed=3)
    grouping, parts = build_learnable_parts(tracks, cam, TrackConfig(marker_size_m=SIDE),
                                            video_grouping_config())
    model = learn(parts, LearnConfig(progress=False))
    return tracks, cam, grouping, parts, model


@pytest.fixture(scope="module")
def refined(learned):
    tracks, cam, grouping, parts, model = learned
    return refine_model(model, tracks, parts, grouping.part_T_marker_, {71: SIDE, 72: SIDE},
                        cam)


def test_refined_hinge_is_closer_to_the_truth(learned, refined):
    model, out = learned[-1], refined
    assert [lk.type for lk in model.links] == ["rotational"]
    assert out.accepted == ["p0-p1"]
    assert out.model.links[0].type == "rotational"
    axis0, line0 = _hinge_errors(model)
    axis1, line1 = _hinge_errors(out.model)
    assert line1 < 0.6 * line0, (line0, line1)
    assert axis1 < axis0 + 0.05, (axis0, axis1)
    assert model.links[0].model is not out.model.links[0].model  # the learner's kept


def test_a_joint_that_does_not_explain_the_corners_is_not_kept(learned):
    """The door's hinge forced to be a slide: the refined slide leaves corner errors far
    above the tracker's, so the learner's (wrong) model is left as it was."""
    from vision_artic.learning.models.prismatic import PrismaticLink

    tracks, cam, grouping, parts, model = learned
    _, rel = parts.pair("p0", "p1")
    slide = PrismaticLink().fit(rel)
    wrong = dataclasses.replace(model, links=[dataclasses.replace(model.links[0],
                                                                  model=slide)])
    out = refine_model(wrong, tracks, parts, grouping.part_T_marker_, {71: SIDE, 72: SIDE},
                       cam)
    assert out.accepted == []
    assert out.model.links[0].model is slide
    assert out.links["p0-p1"].rms_after > 3 * np.median(tracks.extra["reproj_err"])


def test_joint_params_round_trip_the_learned_model(learned):
    """x = 0 gives the learner's poses, and to_model(0) restores the same joint."""
    _, _, _, parts, model = learned
    lk = model.links[0]
    jp = joint_params(lk.model)
    _, rel = parts.pair("p0", "p1")
    q = jp.project(rel)
    np.testing.assert_allclose(jp.forward(np.zeros(jp.n_params), q), lk.model.forward(q[:, None]),
                               atol=1e-9)
    back = jp.to_model(np.zeros(jp.n_params), q)
    np.testing.assert_allclose(back.forward(q[:, None]), lk.model.forward(q[:, None]),
                               atol=1e-9)


def test_a_refined_model_survives_its_model_file(refined, tmp_path):
    from vision_artic.io.model_file import read_model, write_model

    out = refined
    write_model(tmp_path / "model.json", out.model)
    back = read_model(tmp_path / "model.json").links[0].model
    refined = out.model.links[0].model
    np.testing.assert_allclose(back.axis_, refined.axis_, atol=1e-9)
    np.testing.assert_allclose(back.center_, refined.center_, atol=1e-9)
    q = refined.latent_range_.T
    np.testing.assert_allclose(back.forward(q), refined.forward(q), atol=1e-9)
