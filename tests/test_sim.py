"""The pose-level simulator: joints, ground truth, noise, dropping, outliers, camera."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from vision_artic.errors import VisionArticError
from vision_artic.geometry import invert, relative
from vision_artic.io.tracks import read_tracks, write_tracks
from vision_artic.io.truth import read_ground_truth, write_ground_truth
from vision_artic.sim import (
    OBJECT_NAMES,
    ArticulatedObject,
    Box,
    Joint,
    Marker,
    make_object,
    simulate,
)
from vision_artic.sim.build import R_FRONT
from vision_artic.sim.objects import pose
from vision_artic.sim.simulate import MIN_FLIP_ANGLE


def _rms_line(p: np.ndarray) -> float:
    """RMS distance of points (n, 3) to their best-fitting line."""
    c = p - p.mean(axis=0)
    s = np.linalg.svd(c, compute_uv=False)
    return float(np.sqrt((s[1:] ** 2).sum() / len(p)))


def _rms_circle(p: np.ndarray) -> float:
    """RMS distance of points (n, 3) to their best-fitting circle (plane + centre + radius)."""
    c0 = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - c0)
    normal0 = vt[2]

    def resid(x: np.ndarray) -> np.ndarray:
        n = x[:3] / np.linalg.norm(x[:3])
        centre, r = x[3:6], x[6]
        d = p - centre
        h = d @ n
        radial = np.linalg.norm(d - h[:, None] * n, axis=1)
        return np.concatenate([h, radial - r])

    best = np.inf
    for sign in (1.0, -1.0):  # start from a centre on either side, offset in the plane
        start_c = c0 + sign * 0.5 * vt[1]
        r0 = np.linalg.norm(p - start_c, axis=1).mean()
        x = least_squares(resid, np.concatenate([normal0, start_c, [r0]])).x
        best = min(best, float(np.sqrt(np.mean(resid(x) ** 2) * 2)))
    return best


# --------------------------------------------------------------------------- joints


def test_rotational_joint_keeps_axis_distance_and_angle(rng):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    center = rng.normal(size=3)
    j = Joint("a", "b", "rotational", 1, [[-1.0, 2.0]], origin=np.eye(4), axis=axis,
              center=center)
    q = rng.uniform(-1.0, 2.0, (50, 1))
    point = rng.normal(size=3)
    T = j.parent_T_child(q)
    p = T[:, :3, :3] @ point + T[:, :3, 3]
    d = p - center
    radial = d - np.outer(d @ axis, axis)
    # distance to the axis and height along it stay constant
    assert np.allclose(np.linalg.norm(radial, axis=1), np.linalg.norm(radial[0]), atol=1e-12)
    assert np.allclose(d @ axis, (point - center) @ axis, atol=1e-12)
    # the signed angle from the q = 0 position equals q
    r0 = (point - center) - ((point - center) @ axis) * axis
    ang = np.arctan2(np.cross(r0, radial) @ axis, radial @ r0)
    assert np.allclose(ang, q[:, 0], atol=1e-9)
    # the orientation is the rotation by q about the axis
    rv = Rotation.from_matrix(T[:, :3, :3]).as_rotvec()
    assert np.allclose(rv, q * axis, atol=1e-9)


def test_prismatic_joint_keeps_orientation(rng):
    origin = np.eye(4)
    origin[:3, :3] = Rotation.random(random_state=1).as_matrix()
    origin[:3, 3] = [0.1, 0.2, 0.3]
    j = Joint("a", "b", "prismatic", 1, [[0.0, 0.4]], origin=origin, axis=[1.0, 2.0, 2.0])
    q = rng.uniform(0.0, 0.4, (30, 1))
    T = j.parent_T_child(q)
    assert np.allclose(T[:, :3, :3], origin[:3, :3], atol=1e-12)
    assert np.allclose(T[:, :3, 3] - origin[:3, 3], q * np.array([1, 2, 2]) / 3.0, atol=1e-12)


def test_sim_rotational_and_prismatic_links_follow_q():
    sim = simulate("microwave", n_frames=120, seed=3)
    j = sim.object.joints[0]
    door = sim.world_T_part["door"]
    body = sim.world_T_part["body"]
    rel = relative(body, door)
    assert np.allclose(Rotation.from_matrix(rel[:, :3, :3]).as_rotvec(), sim.q[0] * j.axis,
                       atol=1e-9)
    assert sim.q[0].min() < 0.05 and sim.q[0].max() > np.deg2rad(95)  # opens ~0..100 deg
    cab = simulate("cabinet", n_frames=200, seed=3)
    for k, name in enumerate(("upper_drawer", "lower_drawer")):
        rel = relative(cab.world_T_part["body"], cab.world_T_part[name])
        assert np.allclose(rel[:, :3, :3], np.eye(3), atol=1e-12)
        disp = rel[:, :3, 3] - rel[0, :3, 3]
        assert np.allclose(disp, (cab.q[k] - cab.q[k][0]) * [0.0, -1.0, 0.0], atol=1e-12)
        assert cab.q[k].max() > 0.33


def test_cabinet_drawers_move_independently():
    sim = simulate("cabinet", n_frames=300, seed=0)
    a, b = sim.q[0][:, 0], sim.q[1][:, 0]
    assert abs(np.corrcoef(a, b)[0, 1]) < 0.8
    va, vb = np.abs(np.diff(a)), np.abs(np.diff(b))
    both = (va > 1e-3) & (vb > 1e-3)
    assert both.mean() > 0.2  # overlapping periods of motion
    # the drawer-drawer relative motion spans 2 dimensions: (a, b) fills the square
    hist, _, _ = np.histogram2d(a, b, bins=3, range=[[0, 0.35], [0, 0.35]])
    assert (hist > 0).sum() >= 7


def test_garage_door_is_neither_prismatic_nor_rotational():
    sim = simulate("garage_door", n_frames=300, seed=0)
    T = relative(sim.cam_T_marker[0], sim.cam_T_marker[1])  # panel marker in the frame marker
    p = T[:, :3, 3]
    line, circle = _rms_line(p), _rms_circle(p)
    # sanity: the circle fit explains the microwave door exactly
    mw = simulate("microwave", n_frames=300, seed=0)
    p_mw = relative(mw.cam_T_marker[0], mw.cam_T_marker[1])[:, :3, 3]
    assert _rms_circle(p_mw) < 1e-4
    assert line > 0.02 and circle > 0.01, (line, circle)
    # and the orientation changes (not a translation) by ~58 deg
    ang = np.linalg.norm(Rotation.from_matrix(T[:, :3, :3]).as_rotvec() -
                         Rotation.from_matrix(T[0, :3, :3]).as_rotvec(), axis=1)
    assert ang.max() > np.deg2rad(50)
    # the bottom edge stays on its vertical rail, the top edge on the curved rail
    panel = sim.world_T_part["panel"]
    assert np.allclose(panel[:, 1, 3], 0.0, atol=1e-12)
    top = panel[:, :3, :3] @ [0.0, 0.0, 1.0] + panel[:, :3, 3]
    assert top[:, 2].max() <= 1.0 + 0.1 + 0.25 + 1e-9


def test_yard_stick_chain_and_ranges():
    sim = simulate("yard_stick", n_frames=300, seed=0)
    obj = sim.object
    assert [(j.parent, j.child) for j in obj.joints] == [
        ("segment0", "segment1"), ("segment1", "segment2"), ("segment2", "segment3")]
    for j, q in zip(obj.joints, sim.q, strict=True):
        assert j.type == "rotational"
        span = np.rad2deg(q.max() - q.min())
        assert 60 <= span <= 90
        assert np.allclose(j.axis, obj.joints[0].axis)
    # not synchronous
    assert abs(np.corrcoef(sim.q[0][:, 0], sim.q[2][:, 0])[0, 1]) < 0.9


def test_table_phases():
    n = 400
    sim = simulate("table_on_floor", n_frames=n, seed=0)
    q = sim.q[0]
    rest = q[: int(0.1 * n)]
    assert np.ptp(rest, axis=0).max() == 0.0
    push = q[int(0.1 * n): int(0.35 * n)]
    assert np.ptp(push[:, 1]) < 1e-12 and 0.35 < np.ptp(push[:, 0]) < 0.45
    arc = q[int(0.35 * n): int(0.55 * n)]
    assert np.ptp(arc[:, 1]) > 0.3 and np.ptp(arc[:, 0]) > 0.3
    assert np.ptp(q[:, 0]) > 0.75 and np.ptp(q[:, 1]) > 0.55
    rel = relative(sim.world_T_part["floor"], sim.world_T_part["table"])
    assert np.allclose(rel[:, :3, :3], np.eye(3), atol=1e-12)  # never turned
    assert np.allclose(rel[:, 2, 3], rel[0, 2, 3], atol=1e-12)  # never lifted


# --------------------------------------------------------------------------- ground truth


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_ground_truth_axes_in_parent_marker_frame(name):
    sim = simulate(name, n_frames=150, seed=1)
    gt = sim.ground_truth()
    json.dumps(gt)  # JSON-ready
    assert gt["object"] == name
    assert {p["name"] for p in gt["parts"]} == set(sim.object.parts)
    for p in gt["parts"]:
        assert p["frame_marker"] == min(p["markers"])
    for link, q in zip(gt["links"], sim.q + sim.q_loops, strict=True):
        pm, cm = link["parent_marker"], link["child_marker"]
        rel = relative(sim.cam_T_marker[pm], sim.cam_T_marker[cm])  # from the camera's view
        i, k = int(np.argmin(q[:, 0])), int(np.argmax(q[:, 0]))
        dq = q[k, 0] - q[i, 0]
        if link["type"] == "rotational":
            R = rel[k, :3, :3] @ rel[i, :3, :3].T
            rv = Rotation.from_matrix(R).as_rotvec()
            assert np.allclose(rv, dq * np.array(link["axis"]), atol=1e-9)
            c = np.array(link["center"])
            moved = (rel[k] @ invert(rel[i])[0]) @ np.append(c, 1.0)
            assert np.allclose(moved[:3], c, atol=1e-9)
            assert np.allclose(link["range"], [[q.min(), q.max()]])
        elif link["type"] == "prismatic":
            assert np.allclose(rel[k, :3, 3] - rel[i, :3, 3], dq * np.array(link["axis"]),
                               atol=1e-9)
        elif link["type"] == "helical":  # turned by dq about the axis, advanced pitch dq
            from vision_artic.geometry import rot_about

            a, c = np.array(link["axis"]), np.array(link["center"])
            R = rel[k, :3, :3] @ rel[i, :3, :3].T
            assert np.allclose(R, rot_about(a, np.array(dq)), atol=1e-9)
            moved = (rel[k] @ invert(rel[i])[0]) @ np.append(c, 1.0)
            assert np.allclose(moved[:3], c + link["pitch"] * dq * a, atol=1e-9)
        elif link["type"] == "spherical":  # the ball's centre stays put
            c = np.array(link["center"])
            moved = np.einsum("nij,j->ni", rel @ invert(rel[0])[0], np.append(c, 1.0))
            assert np.allclose(moved[:, :3], c, atol=1e-9) and link["dof"] == 3
            assert np.ptp(q, axis=0).min() > 0.5  # turns about every axis
        elif link["joint"] == "planar":
            assert link["dof"] == 2
            d = rel[:, :3, 3] - rel[0, :3, 3]
            assert np.allclose(d @ np.array(link["plane_normal"]), 0.0, atol=1e-9)
        else:
            assert link["type"] == "lle_gp" and link["dof"] == 1


def test_tracks_and_ground_truth_round_trip(tmp_path):
    sim = simulate("cabinet", n_frames=40, seed=0, noise=(0.001, 0.01), missing=0.1)
    path = write_ground_truth(tmp_path / "out" / "ground_truth.json", sim.ground_truth())
    assert read_ground_truth(path) == json.loads(json.dumps(sim.ground_truth()))
    write_tracks(tmp_path / "out" / "tracks.csv", sim.tracks)
    t = read_tracks(tmp_path / "out" / "tracks.csv")
    assert len(t) == len(sim.tracks)


# --------------------------------------------------------------------------- observations


def test_noise_has_requested_std():
    sp, sr = 0.01, 0.02
    sim = simulate("microwave", n_frames=3000, seed=2, noise=(sp, sr))
    errs_p, errs_r = [], []
    for mid, T in sim.cam_T_marker.items():
        frames, obs = sim.tracks.marker_poses(mid)
        errs_p.append(obs[:, :3, 3] - T[frames, :3, 3])
        R_err = np.swapaxes(T[frames, :3, :3], 1, 2) @ obs[:, :3, :3]
        errs_r.append(Rotation.from_matrix(R_err).as_rotvec())
    ep, er = np.concatenate(errs_p), np.concatenate(errs_r)
    assert np.allclose(ep.std(axis=0), sp, rtol=0.05)
    assert np.allclose(er.std(axis=0), sr, rtol=0.05)
    assert np.allclose(ep.mean(axis=0), 0.0, atol=3 * sp / np.sqrt(len(ep)) * 1.5)


def test_missing_and_outlier_fractions():
    n = 3000
    sim = simulate("yard_stick", n_frames=n, seed=4, missing=0.2, outliers=0.1)
    n_markers = len(sim.object.markers)
    kept = len(sim.tracks) / (n * n_markers)
    assert abs(kept - 0.8) < 0.015
    n_out = sum(int(m.sum()) for m in sim.outlier_mask.values())
    assert abs(n_out / len(sim.tracks) - 0.1) < 0.01
    for mid, T in sim.cam_T_marker.items():
        frames, obs = sim.tracks.marker_poses(mid)
        mask = sim.outlier_mask[mid][frames]
        assert sim.outlier_mask[mid].sum() == mask.sum()  # outliers only where observed
        R_err = np.swapaxes(T[frames, :3, :3], 1, 2) @ obs[:, :3, :3]
        ang = np.linalg.norm(Rotation.from_matrix(R_err).as_rotvec(), axis=1)
        assert np.all(ang[mask] >= MIN_FLIP_ANGLE - 1e-9)
        assert np.allclose(ang[~mask], 0.0, atol=1e-6)  # noiseless inliers are exact
        shift = np.linalg.norm(obs[:, :3, 3] - T[frames, :3, 3], axis=1)
        assert np.all((shift[mask] > 0.019) & (shift[mask] < 0.051))


def test_outlier_mirrors_the_normal_about_the_line_of_sight():
    sim = simulate("garage_door", n_frames=400, seed=0, outliers=0.5)
    T = sim.cam_T_marker[1]
    frames, obs = sim.tracks.marker_poses(1)
    mask = sim.outlier_mask[1][frames]
    z, t = T[frames, :3, 2], T[frames, :3, 3]
    v = -t / np.linalg.norm(t, axis=1, keepdims=True)
    cos = np.einsum("ni,ni->n", z, v)
    big = mask & (2 * np.arccos(cos) > MIN_FLIP_ANGLE)
    assert big.sum() > 20
    mirrored = 2 * cos[:, None] * v - z
    assert np.allclose(obs[big, :3, 2], mirrored[big], atol=1e-9)


def test_tracks_round_trip(tmp_path):
    sim = simulate("table_on_floor", n_frames=60, seed=0, noise=(0.002, 0.01), missing=0.2,
                   outliers=0.05)
    write_tracks(tmp_path / "t.csv", sim.tracks)
    back = read_tracks(tmp_path / "t.csv")
    t = sim.tracks
    assert np.array_equal(back.frame, t.frame) and np.array_equal(back.marker, t.marker)
    assert np.allclose(back.time, t.frame / 30.0, atol=1e-6)
    assert np.allclose(back.position, t.position, atol=1e-8)
    assert np.allclose(np.abs(np.einsum("ni,ni->n", back.quat_xyzw, t.quat_xyzw)), 1.0,
                       atol=1e-8)
    assert np.array_equal(back.extra["visible"], t.extra["visible"])


def test_same_seed_same_data():
    kw = dict(n_frames=80, noise=(0.003, 0.02), missing=0.1, outliers=0.05)
    a, b = simulate("cabinet", seed=7, **kw), simulate("cabinet", seed=7, **kw)
    assert np.array_equal(a.tracks.position, b.tracks.position)
    assert np.array_equal(a.tracks.quat_xyzw, b.tracks.quat_xyzw)
    assert all(np.array_equal(x, y) for x, y in zip(a.q, b.q, strict=True))
    c = simulate("cabinet", seed=8, **kw)
    assert not np.allclose(a.q[0], c.q[0])
    # the motion does not depend on the noise options
    d = simulate("cabinet", seed=7, n_frames=80)
    assert all(np.array_equal(x, y) for x, y in zip(a.q, d.q, strict=True))


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_markers_in_view_and_facing_the_camera(name):
    sim = simulate(name, n_frames=300, seed=0)
    half_h, half_v = np.deg2rad(25.0), np.deg2rad(15.0)
    for mid, T in sim.cam_T_marker.items():
        h = sim.object.marker(mid).size_m / 2
        corners = np.array([[-h, h, 0, 1], [h, h, 0, 1], [h, -h, 0, 1], [-h, -h, 0, 1]])
        p = np.einsum("nij,kj->nki", T, corners)[..., :3]
        assert np.all(p[..., 2] > 0)
        assert np.all(np.abs(np.arctan2(p[..., 0], p[..., 2])) < half_h), mid
        assert np.all(np.abs(np.arctan2(p[..., 1], p[..., 2])) < half_v), mid
        d = np.linalg.norm(T[:, :3, 3], axis=1)
        assert np.all((d > 1.0) & (d < 2.5)), (mid, d.min(), d.max())
    vis = sim.tracks.extra["visible"]
    assert vis.mean() == 1.0


def _occluded(sim, step: int = 3) -> dict[int, float]:
    """Fraction of frames in which a box blocks the line of sight from the camera to the
    centre or a corner of each marker (ray-box slab test)."""
    eye = invert(sim.cam_T_world)[0][:3, 3]
    w_T_m = sim.world_T_marker()
    frames = range(0, sim.n_frames, step)
    out = {}
    for m in sim.object.markers:
        h = m.size_m / 2
        pts = np.array([[0, 0, 1e-3], [-h, h, 1e-3], [h, h, 1e-3], [h, -h, 1e-3], [-h, -h, 1e-3]])
        hits = 0
        for f in frames:
            P = pts @ w_T_m[m.id][f, :3, :3].T + w_T_m[m.id][f, :3, 3]
            for b in sim.object.boxes:
                b_T_w = invert(sim.world_T_part[b.part][f] @ b.part_T_box)[0]
                o = P @ b_T_w[:3, :3].T + b_T_w[:3, 3]
                d = b_T_w[:3, :3] @ eye + b_T_w[:3, 3] - o
                with np.errstate(divide="ignore", invalid="ignore"):
                    t1, t2 = (-b.size_m / 2 - o) / d, (b.size_m / 2 - o) / d
                t_in = np.nanmax(np.minimum(t1, t2), axis=1)
                t_out = np.nanmin(np.maximum(t1, t2), axis=1)
                if np.any((t_in <= t_out) & (t_in < 1) & (t_out > 0)):
                    hits += 1
                    break
        out[m.id] = hits / len(frames)
    return out


@pytest.mark.parametrize("name", OBJECT_NAMES)
def test_markers_sit_on_box_faces_and_are_not_occluded(name):
    sim = simulate(name, n_frames=90, seed=0)
    for m in sim.object.markers:
        on_face = False
        for b in (b for b in sim.object.boxes if b.part == m.part):
            b_T_m = invert(b.part_T_box)[0] @ m.part_T_marker
            c, z = b_T_m[:3, 3], b_T_m[:3, 2]
            k = int(np.argmax(np.abs(z)))
            others = [i for i in range(3) if i != k]
            if (abs(abs(z[k]) - 1) < 1e-9 and 0 < z[k] * c[k] - b.size_m[k] / 2 < 2e-3
                    and np.all(np.abs(c[others]) + m.size_m / 2 <= b.size_m[others] / 2)):
                on_face = True
        assert on_face, f"marker {m.id} is not on a face of a box of {m.part}"
    assert max(_occluded(sim).values()) == 0.0


def test_custom_object_with_a_rigid_link():
    obj = ArticulatedObject(
        "two_boxes", ["a", "b"],
        [Joint("a", "b", "rigid", 0, np.zeros((0, 2)), origin=pose((0.3, 0.0, 0.0)))],
        [Marker(5, "a", pose((0.0, -0.05, 0.0), R_FRONT), 0.06),
         Marker(2, "b", pose((0.0, -0.05, 0.0), R_FRONT), 0.06)],
        [Box("a", np.eye(4), np.array([0.1, 0.1, 0.1]), (0, 0, 255))], world_T_root=np.eye(4))
    sim = simulate(obj, n_frames=20, seed=0)
    rel = relative(sim.cam_T_marker[5], sim.cam_T_marker[2])
    assert np.allclose(rel[:, :3, 3], [0.3, 0.0, 0.0], atol=1e-12)
    gt = sim.ground_truth()
    assert gt["links"][0]["type"] == "rigid" and gt["links"][0]["dof"] == 0
    assert sim.tracks.extra["visible"].all()  # the default view looks at the markers
    with pytest.raises(VisionArticError, match="tree"):
        ArticulatedObject("bad", ["a", "b"], [], [], [], np.eye(4))


def test_bad_input():
    with pytest.raises(VisionArticError, match="unknown object 'toaster'.*microwave"):
        make_object("toaster")
    with pytest.raises(VisionArticError, match="missing"):
        simulate("microwave", missing=1.5)
    with pytest.raises(VisionArticError, match="n_frames"):
        simulate("microwave", n_frames=0)
    with pytest.raises(VisionArticError, match="noise"):
        simulate("microwave", noise=(-1.0, 0.0))


def test_closed_chain_input_checks():
    from vision_artic.sim.linkages import lazy_tongs

    with pytest.raises(VisionArticError, match="n_cells"):
        lazy_tongs(0)
    obj = make_object("four_bar")
    with pytest.raises(VisionArticError, match="loop joints need a mechanism"):
        ArticulatedObject("bad", obj.parts, obj.joints, obj.markers, obj.boxes,
                          np.eye(4), loops=obj.loops)
    # a closed chain's mid configuration closes its loop
    q = obj.q_mid()
    q_loops = obj.mechanism.joint_latents(obj.mechanism.limits.mean(axis=1)[None])[3:]
    assert obj.loop_closure_error(q, q_loops)[0] < 1e-12
