"""Tests of the marker renderer: geometry against the camera model, visibility, seeds."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.ndimage import map_coordinates
from scipy.spatial.transform import Rotation

from vision_artic.errors import VisionArticError
from vision_artic.geometry import make_transforms, marker_corners
from vision_artic.render import default_camera, render_markers_image
from vision_artic.render.camera import Camera

FLIP = Rotation.from_euler("x", 180, degrees=True)  # marker facing the camera


def facing_pose(euler_deg, t) -> np.ndarray:
    """cam_T_marker: a marker turned by ``euler_deg`` from facing the camera, at ``t``."""
    rot = Rotation.from_euler("xyz", euler_deg, degrees=True) * FLIP
    return make_transforms(rot, np.array([t], dtype=float))[0]


def edge_corners(gray: np.ndarray, cam: Camera, cam_T_marker: np.ndarray, side: float,
                 half_width_px: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """Corners measured in the image, and where the camera model projects them.

    Each edge of the black square is located at 9 points by integrating the intensity
    across it (exact for an area-sampled step), a line is fitted through them, and
    neighbouring lines are intersected.
    """
    g = gray.astype(float) / 255.0
    c3 = marker_corners(side) @ cam_T_marker[:3, :3].T + cam_T_marker[:3, 3]
    lines = []
    s = np.linspace(-half_width_px, half_width_px, 401)
    for k in range(4):
        a, b = c3[k], c3[(k + 1) % 4]
        P = a[None] + np.linspace(0.25, 0.75, 9)[:, None] * (b - a)[None]
        uv = cam.project(P)
        tangent = cam.project(P + 1e-4 * (b - a)[None]) - uv
        tangent /= np.linalg.norm(tangent, axis=1)[:, None]
        normal = np.stack([-tangent[:, 1], tangent[:, 0]], 1)
        pts = []
        for p, nv in zip(uv, normal, strict=True):
            q = p[None] + s[:, None] * nv[None]
            w = map_coordinates(g, [q[:, 1], q[:, 0]], order=1)
            if w[0] > w[-1]:
                nv, w = -nv, w[::-1]
            pts.append(p + (half_width_px - np.trapezoid(w, s)) * nv)
        pts = np.array(pts)
        m = pts.mean(0)
        lines.append((m, np.linalg.svd(pts - m)[2][0]))
    est = []
    for k in range(4):
        (m1, d1), (m2, d2) = lines[(k - 1) % 4], lines[k]
        st = np.linalg.solve(np.stack([d1, -d2], 1), m2 - m1)
        est.append(m1 + st[0] * d1)
    return np.array(est), cam.project(c3)


@pytest.fixture(scope="module")
def small_cam() -> Camera:
    cam = default_camera(320, 180)
    assert cam.dist[0] == pytest.approx(-0.05)   # distortion is part of the test
    return cam


POSES = [facing_pose([20, -30, 10], [0.07, 0.02, 0.5]),
         facing_pose([0, 10, 0], [-0.12, -0.03, 0.45]),
         facing_pose([-35, 5, 60], [0.2, 0.1, 0.55])]      # near the corner: most distorted


def test_marker_corners_land_on_the_projection(small_cam):
    img = render_markers_image(small_cam, [(i, 0.08, T) for i, T in enumerate(POSES)],
                               background=255, supersample=4, quiet_modules=2)
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    for T in POSES:
        est, truth = edge_corners(gray, small_cam, T, 0.08)
        assert np.abs(est - truth).max() < 0.3
    # and OpenCV finds them, in the printed corner order, near the projection
    det = cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11))
    corners, ids, _ = det.detectMarkers(gray)
    assert sorted(ids.ravel().tolist()) == [0, 1, 2]
    for c, i in zip(corners, ids.ravel(), strict=True):
        T = POSES[int(i)]
        truth = small_cam.project(marker_corners(0.08) @ T[:3, :3].T + T[:3, 3])
        assert np.abs(c.reshape(4, 2) - truth).max() < 1.0


def test_marker_turned_away_is_not_drawn(small_cam):
    away = make_transforms(None, np.array([[0.0, 0.0, 0.5]]))[0]   # z along the view: back
    empty = render_markers_image(small_cam, [], seed=3)
    img = render_markers_image(small_cam, [(4, 0.08, away)], seed=3)
    assert np.array_equal(img, empty)
    front = render_markers_image(small_cam, [(4, 0.08, facing_pose([0, 0, 0], [0, 0, 0.5]))],
                                 seed=3)
    assert np.abs(front.astype(int) - empty).max() > 100


def test_occlusion_by_depth(small_cam):
    far = facing_pose([0, 0, 0], [0.0, 0.0, 0.8])
    near = facing_pose([0, 0, 0], [0.0, 0.0, 0.4])
    a = render_markers_image(small_cam, [(1, 0.1, far), (2, 0.1, near)], background=128)
    b = render_markers_image(small_cam, [(2, 0.1, near), (1, 0.1, far)], background=128)
    only_near = render_markers_image(small_cam, [(2, 0.1, near)], background=128)
    assert np.array_equal(a, b)                          # order-independent
    # the near marker hides the far one entirely: the centre region is the near one's
    assert np.array_equal(a[60:120, 120:200], only_near[60:120, 120:200])


def test_same_seed_same_image(small_cam):
    m = [(7, 0.08, facing_pose([10, 20, 0], [0.0, 0.0, 0.5]))]
    kw = dict(blur=0.8, noise=4.0, lighting=1.0)
    a = render_markers_image(small_cam, m, seed=11, **kw)
    b = render_markers_image(small_cam, m, seed=11, **kw)
    c = render_markers_image(small_cam, m, seed=12, **kw)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_bad_marker_inputs(small_cam):
    T = facing_pose([0, 0, 0], [0, 0, 0.5])
    with pytest.raises(VisionArticError, match="not in DICT_4X4_50"):
        render_markers_image(small_cam, [(50, 0.05, T)], dictionary="DICT_4X4_50")
    with pytest.raises(VisionArticError, match="unknown marker dictionary"):
        render_markers_image(small_cam, [(1, 0.05, T)], dictionary="DICT_NOPE")


# -- scenes, video, ground truth ---------------------------------------------------------

@pytest.fixture(scope="module")
def rendered_scene(tmp_path_factory):
    from vision_artic.cli.render import render_to_folder
    from vision_artic.render.settings import RenderSettings

    st = RenderSettings(width=320, height=180, seconds=1.0, seed=5)
    out = tmp_path_factory.mktemp("render") / "cabinet"
    return render_to_folder("cabinet", out, st, progress=False), st


@pytest.mark.slow
def test_ground_truth_tracks_match_the_simulator(rendered_scene):
    from vision_artic.geometry import pose_errors
    from vision_artic.io.calibration import read_calibration
    from vision_artic.io.tracks import read_tracks
    from vision_artic.render.scene import simulate_scene

    paths, st = rendered_scene
    tracks = read_tracks(paths["tracks"])
    sim = simulate_scene("cabinet", st)
    assert len(tracks) == sim.n_frames * len(sim.object.markers)   # every marker, every frame
    for mid, T in sim.cam_T_marker.items():
        frames, poses = tracks.marker_poses(mid)
        assert np.array_equal(frames, np.arange(sim.n_frames))
        dp, dr = pose_errors(poses, T)
        assert dp.max() < 1e-8 and dr.max() < 1e-7                 # 9 significant digits
    assert set(tracks.extra["visible"].tolist()) <= {0.0, 1.0}
    assert tracks.extra["visible"].mean() > 0.9
    calib = read_calibration(paths["calib"])
    assert (calib.width, calib.height) == (320, 180)
    gt = __import__("json").loads(paths["ground_truth"].read_text())
    assert gt["dictionary"] == "DICT_APRILTAG_36h11"
    assert {int(k): v for k, v in gt["marker_sizes"].items()} == {
        m.id: m.size_m for m in sim.object.markers}
    assert [lk["type"] for lk in gt["links"]] == ["prismatic", "prismatic"]
    # the corner columns are the projection of the pose with the calibration's camera
    from vision_artic.render.camera import Camera
    cam = Camera(calib)
    row = np.flatnonzero(tracks.marker == 2)[7]
    T = tracks.matrices()[row]
    uv = cam.project(marker_corners(0.06) @ T[:3, :3].T + T[:3, 3])
    got = np.array([[tracks.extra[f"c{i}{a}"][row] for a in "xy"] for i in range(4)])
    assert np.abs(uv - got).max() < 1e-4


@pytest.mark.slow
def test_video_reads_back_with_opencv_and_rerun(rendered_scene):
    import rerun as rr

    paths, st = rendered_scene
    cap = cv2.VideoCapture(str(paths["video"]))
    assert cap.get(cv2.CAP_PROP_FRAME_COUNT) == st.n_frames
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(30.0)
    n = 0
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        assert frame.shape == (180, 320, 3)
        n += 1
    assert n == st.n_frames
    ts = rr.AssetVideo(path=str(paths["video"])).read_frame_timestamps_nanos()
    assert len(ts) == st.n_frames
    assert np.allclose(np.diff(ts), 1e9 / 30, atol=1)


def test_scene_frames_are_seeded_and_match_a_full_render():
    from vision_artic.render.scene import RenderSettings, SceneRenderer, simulate_scene

    st = RenderSettings(width=320, height=180, seconds=1.0, seed=2)
    sim = simulate_scene("microwave", st)
    a = SceneRenderer(sim, st)
    b = SceneRenderer(simulate_scene("microwave", st), st)
    for f in (0, 17, 29):
        assert np.array_equal(a.render_frame(f)[0], b.render_frame(f)[0])
    # the partial redraw (moving parts only) equals drawing everything, sharp and noiseless
    sharp = RenderSettings(width=320, height=180, seconds=1.0, seed=2, blur=False, noise=0.0,
                           lighting=0.0)
    r = SceneRenderer(sim, sharp)
    img, fractions = r.render_frame(20)
    canvas = r.rast.new_canvas(r.background)
    r.rast.draw(canvas, r._quads(r._world_T_parts_at(20), set(sim.object.parts)))
    full = r.rast.finish(r.rast.resolve(canvas))
    assert np.array_equal(img, full)
    assert fractions.keys() == {0, 1}


def test_render_cli_bad_scene_lists_valid_ones(tmp_path, capsys):
    from vision_artic.cli.main import main

    assert main(["render", "sofa", "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "sofa" in err and "table_on_floor" in err and "microwave" in err
    assert main(["render", "cabinet", "-o", str(tmp_path), "--dict", "DICT_X"]) == 2
    assert "--dict must be a cv2.aruco dictionary name" in capsys.readouterr().err


@pytest.mark.parametrize("argv, line", [
    (["--seconds", "0"], "--seconds must be a number > 0, got 0.0"),
    (["--width", "321"], "--width must be an even integer >= 16, got 321"),
    (["--crf", "60"], "--crf must be an integer in [0, 51], got 60"),
])
def test_render_cli_names_the_flag(tmp_path, capsys, argv, line):
    from vision_artic.cli.main import main

    assert main(["render", "cabinet", "-o", str(tmp_path / "out"), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith(line) and len(err.splitlines()) == 1
    assert not (tmp_path / "out").exists()


def calibrate_from_views(images: list[np.ndarray], spec) -> tuple[float, np.ndarray]:
    """Plain OpenCV calibration from board views: (rms px, K (3, 3))."""
    board = spec.board()
    det = cv2.aruco.CharucoDetector(board)
    obj_pts, img_pts = [], []
    for img in images:
        cc, ci, _, _ = det.detectBoard(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))
        if ci is None or len(ci) < 6:
            continue
        o, p = board.matchImagePoints(cc, ci)
        obj_pts.append(o)
        img_pts.append(p)
    assert len(obj_pts) >= 3, f"only {len(obj_pts)} usable ChArUco views"
    h, w = images[0].shape[:2]
    rms, K, _, _, _ = cv2.calibrateCamera(obj_pts, img_pts, (w, h), None, None)
    return float(rms), K


def test_charuco_views_calibrate_the_camera():
    from vision_artic.render.charuco import CharucoSpec, render_charuco_views

    cam = default_camera(640, 360)
    imgs, _ = render_charuco_views(cam, n_views=10, seed=1, supersample=2)
    rms, K = calibrate_from_views(imgs, CharucoSpec())
    assert rms < 0.5
    assert K[0, 0] == pytest.approx(cam.K[0, 0], rel=0.03)
    assert K[1, 2] == pytest.approx(cam.K[1, 2], abs=6)


@pytest.mark.parametrize("settings, message", [
    (dict(width=321), "RenderSettings.width must be an even integer >= 16"),
    (dict(seconds=0.0), r"RenderSettings.seconds must be a number > 0, got 0.0"),
    (dict(noise=-1.0), r"RenderSettings.noise must be a number >= 0"),
    (dict(dictionary="DICT_NOPE"), "RenderSettings.dictionary must be a cv2.aruco dictionary"),
    (dict(lens="wide"), "RenderSettings.lens must be one of 'pinhole', 'fisheye'"),
    (dict(supersample=0), "RenderSettings.supersample must be an integer >= 1"),
])
def test_render_settings_validated(tmp_path, settings, message):
    from vision_artic.cli.render import render_to_folder
    from vision_artic.render.settings import RenderSettings

    with pytest.raises(VisionArticError, match=message):
        render_to_folder("cabinet", tmp_path / "out", RenderSettings(**settings), progress=False)
    assert not (tmp_path / "out" / "video.mp4").exists()


def test_render_cli_defaults_are_the_settings():
    from vision_artic.cli.main import build_parser
    from vision_artic.render.settings import RenderSettings

    args = build_parser().parse_args(["render", "cabinet", "-o", "out"])
    d = RenderSettings()
    assert (args.width, args.height, args.fps, args.seconds, args.noise, args.seed,
            args.dictionary, args.blur, args.supersample, args.crf, args.lens) == (
        d.width, d.height, d.fps, d.seconds, d.noise, d.seed, d.dictionary, d.blur,
        d.supersample, d.crf, d.lens)
    fish = build_parser().parse_args(["render", "cabinet", "-o", "out", "--fisheye"])
    assert fish.lens == "fisheye" != d.lens
