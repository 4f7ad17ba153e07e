"""Super-markers: grouping markers into rigid parts and fusing each part's pose.

Ground truth comes from the pose-level simulator (``vision_artic.sim``) and, for the
image-level fusion test, from true marker corners projected through a pinhole camera
with pixel noise.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vision_artic import sim
from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.grouping_config import GroupingConfig
from vision_artic.core.tracks import CORNER_COLUMNS, Tracks, empty_tracks
from vision_artic.errors import VisionArticError
from vision_artic.geometry import invert, make_transforms, marker_corners, pose_errors, relative
from vision_artic.io.calibration import read_calibration
from vision_artic.io.tracks import read_tracks
from vision_artic.parts import (
    RigidPartGrouping,
    build_parts,
    fuse_part_poses,
    group_markers,
)

NOISE = (0.001, np.deg2rad(0.5))  # 1 mm, 0.5 deg per marker and axis


def expected_groups(result) -> list[list[int]]:
    return sorted(sorted(p["markers"]) for p in result.ground_truth()["parts"])


# --------------------------------------------------------------------------- grouping


@pytest.mark.parametrize("name", sim.OBJECT_NAMES)
def test_grouping_finds_the_simulated_parts(name):
    for seed, kw in [(0, dict(noise=NOISE)),
                     (1, dict(noise=NOISE, missing=0.2, outliers=0.05)),
                     (2, dict(noise=(0.0, 0.0)))]:
        r = sim.simulate(name, n_frames=300, seed=seed, **kw)
        g = group_markers(r.tracks)
        assert g.groups_ == expected_groups(r), (name, kw)
        # the contract's numbering: groups ordered by lowest id, labels consistent
        assert [gr[0] for gr in g.groups_] == sorted(gr[0] for gr in g.groups_)
        assert all(g.labels_[m] == i for i, gr in enumerate(g.groups_) for m in gr)


def test_cabinet_body_is_one_super_marker_with_the_true_offset():
    r = sim.simulate("cabinet", n_frames=300, seed=3, noise=NOISE, missing=0.1)
    g = group_markers(r.tracks)
    assert g.groups_ == [[0, 1], [2], [3]]
    s = g.pair_tests_[(0, 1)]
    assert s.rigid and s.status == "rigid" and s.n_common >= 200
    # noise measured from the data: relative pose noise of two 1 mm / 0.5 deg markers
    assert 0.0087 < s.rot_noise_rad < 0.0160  # sqrt(2) * 0.0087 = 0.0123
    assert s.pos_spread_m < 3 * s.pos_noise_m
    assert all(t.passed for t in (s.pos_test, s.pos_block_test, s.rot_test,
                                   s.rot_block_test))
    for a, b in [(0, 2), (0, 3), (1, 2), (2, 3)]:
        assert g.pair_tests_[(a, b)].status == "moving"
        assert g.pair_tests_[(a, b)].rigid is False
    true = relative(r.cam_T_marker[0][:1], r.cam_T_marker[1][:1])
    dp, dr = pose_errors(g.part_T_marker_[1], true)
    assert dp[0] < 1e-3 and dr[0] < np.deg2rad(0.2)
    np.testing.assert_allclose(g.part_T_marker_[0], np.eye(4))


def _small_range(name: str, child: str, hi: float):
    obj = sim.make_object(name)
    for j in obj.joints:
        if j.child == child:
            j.limits = np.array([[0.0, hi]])
    return obj


@pytest.mark.parametrize("name,child,hi", [
    ("microwave", "door", np.deg2rad(3.0)),
    ("cabinet", "upper_drawer", 0.005),
    ("cabinet", "lower_drawer", 0.005),
])
def test_small_motions_are_never_merged(name, child, hi):
    obj = _small_range(name, child, hi)
    for seed in range(3):
        # (at 20 % missing and 5 % flips together the 5 mm lower drawer, far from
        # body marker 1, is below what 300 frames resolve: see the report)
        for kw in [dict(), dict(missing=0.1), dict(outliers=0.05)]:
            r = sim.simulate(obj, n_frames=300, seed=seed, noise=NOISE, **kw)
            g = group_markers(r.tracks)
            assert g.groups_ == expected_groups(r), (seed, kw, g.groups_)


def test_a_single_flip_does_not_break_a_group():
    r = sim.simulate("cabinet", n_frames=200, seed=4, noise=NOISE)
    tr = r.tracks
    row = np.flatnonzero((tr.marker == 1) & (tr.frame == 100))[0]
    q = tr.quat_xyzw.copy()
    q[row] = (Rotation.from_quat(q[row]) * Rotation.from_euler("x", 40, degrees=True)).as_quat()
    tr.quat_xyzw = q
    g = group_markers(tr)
    assert g.groups_ == [[0, 1], [2], [3]]
    assert 0 < g.pair_tests_[(0, 1)].outlier_fraction < 0.02


def test_brief_marker_is_unknown_and_chaining_is_guarded():
    """A marker seen only a few frames stays alone; a marker rigid with two parts only
    while they did not move (a bridge) must not merge the two parts."""
    r = sim.simulate("cabinet", n_frames=300, seed=5, noise=NOISE)
    tr = r.tracks
    # marker 9: a copy of marker 2 (upper drawer), seen only in 5 frames
    # marker 8: on the upper drawer, seen only while the drawer is almost closed
    q = r.q[0][:, 0]
    still = np.flatnonzero(q < 0.2 * q.max())
    rows = []
    for new, src, frames in [(9, 2, np.arange(40, 45)), (8, 2, still)]:
        sel = np.flatnonzero((tr.marker == src) & np.isin(tr.frame, frames))
        part = tr.select(sel)
        part.marker = np.full(len(part), new)
        T = part.matrices() @ make_transforms(None, np.array([[0.1, 0.0, 0.0]]))
        part.position = T[:, :3, 3]
        rows.append(part)
    tr2 = Tracks.concatenate([tr, *rows], source="bridge")
    g = group_markers(tr2)
    assert g.pair_tests_[(2, 9)].status == "unknown" and g.pair_tests_[(2, 9)].rigid is None
    assert [9] in g.groups_
    assert g.labels_[0] == g.labels_[1]
    assert len({g.labels_[0], g.labels_[2], g.labels_[3]}) == 3
    # every known pair inside a group is rigid
    for gr in g.groups_:
        for i, a in enumerate(gr):
            for b in gr[i + 1:]:
                test = g.pair_tests_.get((a, b))
                assert test is None or test.status != "moving"


def test_position_only_tracks_group_by_distance():
    r = sim.simulate("cabinet", n_frames=300, seed=6, noise=(0.001, 0.0))
    tr = r.tracks
    po = Tracks(tr.frame, tr.time, tr.marker, tr.position, None, source="po")
    g, parts = build_parts(po)
    assert g.groups_ == [[0, 1], [2], [3]]
    assert parts.position_only and parts.markers["p0"] == [0, 1]
    test = g.pair_tests_[(0, 1)]  # the distance is tested, not the orientation
    assert test.pos_noise_m > 0 and test.rot_noise_rad is None and test.rot_test is None


# --------------------------------------------------------------------------- fusion


def test_averaged_part_pose_beats_each_single_marker():
    r = sim.simulate("cabinet", n_frames=300, seed=7, noise=NOISE)
    g, parts = build_parts(r.tracks)
    assert parts.ids == ["p0", "p1", "p2"] and parts.markers["p0"] == [0, 1]
    frames = parts.frames["p0"]
    truth = r.cam_T_marker[0][frames]
    fused = pose_errors(parts.poses["p0"], truth)
    for m in (0, 1):
        f, T = r.tracks.marker_poses(m)
        common, i_f, i_m = np.intersect1d(frames, f, return_indices=True)
        single = pose_errors(T[i_m] @ invert(g.part_T_marker_[m]), truth[i_f])
        for k in (0, 1):
            assert np.median(fused[k][i_f]) < np.median(single[k]), (m, k)


K = np.array([[900.0, 0.0, 640.0], [0.0, 900.0, 360.0], [0.0, 0.0, 1.0]])


def corner_tracks(r, rng, px_noise=0.3):
    """Image corners of the true markers + noise; single-marker IPPE poses (best first)."""
    sizes = {m.id: m.size_m for m in r.object.markers}
    rows = {k: [] for k in ["frame", "marker", "T", "c", "err", "amb"]}
    for m, T in r.cam_T_marker.items():
        for i in range(len(T)):
            if T[i, 2, 3] <= 0 or T[i, 2, 2] > -0.1:  # behind, or not facing the camera
                continue
            rvec = cv2.Rodrigues(T[i, :3, :3])[0]
            c, _ = cv2.projectPoints(marker_corners(sizes[m]), rvec, T[i, :3, 3], K, None)
            c = c.reshape(4, 2) + rng.normal(0.0, px_noise, (4, 2))
            n, rv, tv, errs = cv2.solvePnPGeneric(marker_corners(sizes[m]), c, K, None,
                                                  flags=cv2.SOLVEPNP_IPPE_SQUARE)
            Tm = np.eye(4)
            Tm[:3, :3] = cv2.Rodrigues(rv[0])[0]
            Tm[:3, 3] = tv[0].ravel()
            rows["frame"].append(i)
            rows["marker"].append(m)
            rows["T"].append(Tm)
            rows["c"].append(c.ravel())
            rows["err"].append(float(errs[0, 0]))
            rows["amb"].append(float(errs[0, 0] / max(errs[1, 0], 1e-12)) if n > 1 else 0.0)
    T = np.array(rows["T"])
    c = np.array(rows["c"])
    extra = {name: c[:, k] for k, name in enumerate(CORNER_COLUMNS)}
    extra["reproj_err"] = np.array(rows["err"])
    extra["ambiguity"] = np.array(rows["amb"])
    fr = np.array(rows["frame"])
    tr = Tracks(fr, r.time[fr], rows["marker"], T[:, :3, 3],
                Rotation.from_matrix(T[:, :3, :3]).as_quat(), extra, source="corners")
    return tr.sorted(), sizes


def test_joint_pnp_part_pose_beats_best_single_marker(rng):
    r = sim.simulate("cabinet", n_frames=150, seed=8, noise=NOISE)
    tracks, sizes = corner_tracks(r, rng)
    cam = CameraIntrinsics(K, np.zeros(5), 1280, 720)
    # grouping and offsets from the pose-level tracks of the same scene (the IPPE poses
    # of these ~30 px markers flip too often to group on; see the report)
    g = group_markers(r.tracks)
    assert g.groups_ == [[0, 1], [2], [3]]
    parts = fuse_part_poses(tracks, g, cam, sizes)
    frames = parts.frames["p0"]
    truth = r.cam_T_marker[0][frames]
    fused = pose_errors(parts.poses["p0"], truth)
    best = [np.inf, np.inf]
    for m in (0, 1):
        f, T = tracks.marker_poses(m)
        common, i_f, i_m = np.intersect1d(frames, f, return_indices=True)
        true_offset = relative(r.cam_T_marker[0][:1], r.cam_T_marker[m][:1])[0]
        single = pose_errors(T[i_m] @ invert(true_offset), truth[i_f])
        best = [min(best[k], np.median(single[k])) for k in (0, 1)]
    med = [float(np.median(fused[k])) for k in (0, 1)]
    assert med[0] < best[0] and med[1] < best[1], (med, best)
    # single-marker drawers still come out (no corners lost), one pose per seen frame
    assert len(parts.frames["p1"]) == len(tracks.of_marker(2))


def test_joint_pnp_resolves_a_flipped_single_marker(rng):
    r = sim.simulate("cabinet", n_frames=60, seed=9, noise=NOISE)
    tracks, sizes = corner_tracks(r, rng)
    cam = CameraIntrinsics(K, np.zeros(5), 1280, 720)
    g = group_markers(r.tracks)
    # replace marker 1's pose in 10 frames by its second IPPE solution (the flip)
    rows = np.flatnonzero(tracks.marker == 1)[::6]
    q = tracks.quat_xyzw.copy()
    p = tracks.position.copy()
    for row in rows:
        c = np.stack([tracks.extra[k][row] for k in CORNER_COLUMNS]).reshape(4, 2)
        _, rv, tv, _ = cv2.solvePnPGeneric(marker_corners(sizes[1]), c, K, None,
                                           flags=cv2.SOLVEPNP_IPPE_SQUARE)
        q[row] = Rotation.from_rotvec(rv[-1].ravel()).as_quat()
        p[row] = tv[-1].ravel()
    clean = fuse_part_poses(tracks, g, cam, sizes)
    tracks.quat_xyzw, tracks.position = q, p
    parts = fuse_part_poses(tracks, g, cam, sizes)
    frames = parts.frames["p0"]
    flipped = np.isin(frames, tracks.frame[rows])
    _, dr = pose_errors(parts.poses["p0"], r.cam_T_marker[0][frames])
    _, dr_clean = pose_errors(clean.poses["p0"], r.cam_T_marker[0][frames])
    _, dr_flip = pose_errors(tracks.select(rows).matrices() @ invert(g.part_T_marker_[1]),
                             r.cam_T_marker[0][tracks.frame[rows]])
    assert np.median(dr_flip) > np.deg2rad(10.0)  # the injected poses are really flipped
    # the joint PnP ignores the flipped seeds: same poses as without the flips
    np.testing.assert_allclose(dr[flipped], dr_clean[flipped], atol=1e-6)
    assert np.max(dr) < np.deg2rad(6.0)


def test_a_single_visible_marker_keeps_its_tracked_pose(rng):
    # a part seen through one marker takes the tracker's pose unchanged: the tracker
    # chose between the two planar solutions over time, a 4-corner re-solve would not
    r = sim.simulate("microwave", n_frames=60, seed=3, noise=NOISE)
    tracks, sizes = corner_tracks(r, rng, px_noise=1.0)
    cam = CameraIntrinsics(K, np.zeros(5), 1280, 720)
    g = group_markers(r.tracks)
    assert g.groups_ == [[0], [1]]
    # give the tracks the true poses (as a temporally resolved tracker would)
    T_true = np.concatenate([r.cam_T_marker[int(m)][[f]] for f, m in
                             zip(tracks.frame, tracks.marker, strict=True)])
    tracks.position = T_true[:, :3, 3]
    tracks.quat_xyzw = Rotation.from_matrix(T_true[:, :3, :3]).as_quat()
    parts = fuse_part_poses(tracks, g, cam, sizes)
    for pid, m in (("p0", 0), ("p1", 1)):
        f, T = tracks.marker_poses(m)
        np.testing.assert_array_equal(parts.frames[pid], f)
        np.testing.assert_allclose(parts.poses[pid], T, atol=1e-12)


# --------------------------------------------------------------------------- errors


def test_bad_input_raises_one_line_errors():
    with pytest.raises(VisionArticError, match="no marker observations"):
        group_markers(empty_tracks(source="empty.csv"))
    r = sim.simulate("microwave", n_frames=40, seed=0)
    with pytest.raises(VisionArticError, match="min_common_frames"):
        group_markers(r.tracks, GroupingConfig(min_common_frames=1))
    with pytest.raises(VisionArticError, match="level"):
        group_markers(r.tracks, GroupingConfig(level=1.5))
    g = group_markers(r.tracks)
    other = sim.simulate("cabinet", n_frames=40, seed=0).tracks
    other.marker = other.marker + 50
    with pytest.raises(VisionArticError, match="not in the grouping"):
        fuse_part_poses(other, g)
    tracks, _ = corner_tracks(r, np.random.default_rng(0))
    cam = CameraIntrinsics(K, np.zeros(5), 1280, 720)
    with pytest.raises(VisionArticError, match="no marker size"):
        fuse_part_poses(tracks, g, cam, {})
    with pytest.raises(VisionArticError, match="not fitted"):
        fuse_part_poses(tracks, RigidPartGrouping())


# --------------------------------------------------------------------------- rendered video


@pytest.mark.slow
def test_rendered_cabinet_video_groups_with_a_coarser_resolution(shipped_tracks):
    """On the tracker's output for the rendered cabinet video the two body markers'
    relative pose drifts by about 1 mm / 0.3 deg (detector bias changing over time)
    while their frame-to-frame noise is about 0.03 mm: the default resolution keeps
    them apart (never a false merge); a resolution of 1.5 mm / 0.3 deg groups them."""
    d = Path(__file__).resolve().parents[1] / "videos" / "cabinet"
    tracks = shipped_tracks("cabinet")  # its ground truth's dictionary and marker sizes
    gt = json.loads((d / "ground_truth.json").read_text())
    sizes = {m["id"]: m["size_m"] for m in gt["markers"]}
    cam = read_calibration(d / "calib.yaml")
    parts_gt = sorted(sorted(p["markers"]) for p in gt["parts"])
    g = group_markers(tracks)
    for gr in g.groups_:  # default: possibly split, never merged across parts
        assert any(set(gr) <= set(p) for p in parts_gt)
    cfg = GroupingConfig(resolution_m=1.5e-3, resolution_rad=np.deg2rad(0.3))
    g, parts = build_parts(tracks, cam, sizes, cfg)
    assert g.groups_ == parts_gt
    ref = read_tracks(d / "tracks_gt.csv")
    f0, T0 = ref.marker_poses(0)
    fr = parts.frames["p0"]
    dp, dr = pose_errors(parts.poses["p0"], T0[np.searchsorted(f0, fr)])
    assert np.median(dp) < 3e-3 and np.median(dr) < np.deg2rad(0.5)


def test_smoothed_fusion_beats_per_frame_fusion(rng):
    """``smooth=True`` passes each part's fused poses through the tracker's two-sided
    smoother: on a moving body of ~30 px markers, lower median errors, no flip made."""
    r = sim.simulate("cabinet", n_frames=150, seed=8, noise=NOISE)
    tracks, sizes = corner_tracks(r, rng)
    cam = CameraIntrinsics(K, np.zeros(5), 1280, 720)
    g = group_markers(r.tracks)
    med = {}
    for smooth in (False, True):
        parts = fuse_part_poses(tracks, g, cam, sizes, smooth=smooth)
        dp, dr = pose_errors(parts.poses["p0"], r.cam_T_marker[0][parts.frames["p0"]])
        med[smooth] = (np.median(dp), np.median(dr), dr.max())
    assert med[True][0] < med[False][0] and med[True][1] < 0.8 * med[False][1], med
    assert med[True][2] <= med[False][2] + np.deg2rad(1.0), med
