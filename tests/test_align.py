"""Dense pattern alignment of marker quads (vision_artic.tracking.align)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vision_artic.core.track_config import DetectorConfig, TrackConfig
from vision_artic.errors import VisionArticError
from vision_artic.geometry import (
    make_transforms,
    marker_corners,
    pose_errors,
    quad_side_lengths,
    transform_points,
    view_angles,
)
from vision_artic.io.calibration import read_calibration
from vision_artic.io.mp4 import VideoWriter, read_video_frames
from vision_artic.io.video import open_frames
from vision_artic.render import default_camera, render_markers_image
from vision_artic.render.camera import Camera, fisheye_camera
from vision_artic.render.raster import Rasterizer
from vision_artic.tracking.align import (
    MIN_CELL_PX,
    QUIET_MODULES,
    WEAK_SENSITIVITY_PX,
    _crop,
    marker_template,
    orientation_sensitivity,
    refine_corners_dense,
)
from vision_artic.tracking.detect import detect_markers, weak_orientation
from vision_artic.tracking.detector import make_detector
from vision_artic.tracking.poses import estimate_pose
from vision_artic.tracking.track import MarkerTracker, track_video

DICT = "DICT_APRILTAG_36h11"
SIZE = 0.06
FACING = Rotation.from_euler("x", 180, degrees=True)


def frontal_pose(i: int, distance: float = 1.8, x: float = 0.1) -> np.ndarray:
    """A marker within a few degrees of head-on, wobbling (frame ``i``)."""
    R = FACING * Rotation.from_euler("xyz", [3 * np.sin(0.3 * i), 2.5 * np.cos(0.4 * i),
                                             10 + 3 * i], degrees=True)
    return make_transforms(R, [[x, -0.05, distance]])[0]


def true_quad(cam, T: np.ndarray) -> np.ndarray:
    return cam.project(transform_points(T, marker_corners(SIZE)))


def shape_noise(quad: np.ndarray, sigma: float, rng) -> np.ndarray:
    """``quad`` with Gaussian corner noise that keeps its centroid and mean radius (the
    shape's noise alone)."""
    q = quad + rng.normal(0, sigma, quad.shape)
    c0, r0 = quad.mean(axis=0), np.linalg.norm(quad - quad.mean(axis=0), axis=1).mean()
    r = np.linalg.norm(q - q.mean(axis=0), axis=1).mean()
    return c0 + (q - q.mean(axis=0)) * r0 / r


def test_template_shape_mask_and_corners():
    tpl, mask, corners = marker_template(DICT, 7, 4)
    modules = 8 + 2 * QUIET_MODULES
    assert tpl.shape == mask.shape == (modules * 4, modules * 4)
    # the black square's corner pixels are black, the quiet zone white
    lo, hi = int(corners[0, 0] + 0.5), int(corners[2, 0] - 0.5)
    assert tpl[lo, lo] == 0 and tpl[hi, hi] == 0 and tpl[lo - 1, lo + 4] == 255
    # compared: the black square and the quiet zone's inner half, not its corners
    assert mask[lo, lo] == 255 and mask[lo - 1, lo + 4] == 255
    assert mask[0, lo + 4] == 0 and mask[lo - 1, lo - 1] == 0
    assert marker_template(DICT, 7, 4) is marker_template(DICT, 7, 4)  # cached


@pytest.mark.parametrize("camera", ["pinhole", "fisheye"])
def test_alignment_recovers_the_quads_shape(camera):
    """From outline corners with 0.15 px of shape noise, the alignment brings the quad
    within a third of that of the true one, with the lens's distortion (the default
    camera's barrel or a fisheye) handled in the undistorted crop."""
    cam = default_camera() if camera == "pinhole" else fisheye_camera()
    rast = Rasterizer(cam, 2)
    rng = np.random.default_rng(3)
    before, after = [], []
    for i in range(8):
        T = frontal_pose(i, distance=1.2 if camera == "fisheye" else 1.8, x=0.3)
        img = render_markers_image(cam, [(5, SIZE, T)], supersample=2, noise=1.0, seed=i,
                                   rasterizer=rast)
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        truth = true_quad(cam, T)
        noisy = shape_noise(truth, 0.15, rng)
        out, refined = refine_corners_dense(gray, noisy[None], np.array([5]), DICT,
                                            cam.intrinsics)
        assert refined[0]
        before.append(np.linalg.norm(noisy - truth, axis=1).mean())
        after.append(np.linalg.norm(out[0] - truth, axis=1).mean())
    assert np.median(after) < np.median(before) / 3, (np.median(before), np.median(after))


def test_not_kept_for_the_wrong_pattern_or_size():
    cam = default_camera()
    T = frontal_pose(0)
    img = render_markers_image(cam, [(5, SIZE, T)], supersample=2, noise=1.0, seed=0)
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    quad = true_quad(cam, T)[None]
    # another id's pattern does not correlate: the quad is returned as given
    out, refined = refine_corners_dense(gray, quad, np.array([6]), DICT, cam.intrinsics)
    assert not refined[0] and np.array_equal(out, quad)
    # cells below MIN_CELL_PX are left to the outline fit
    modules = 8
    centre = quad[0].mean(axis=0)
    r = np.linalg.norm(quad[0] - centre, axis=1).mean() / np.sqrt(2)
    scaled = centre + (quad - centre) * (0.9 * MIN_CELL_PX * modules / 2) / r
    _, refined = refine_corners_dense(gray, scaled, np.array([5]), DICT, cam.intrinsics)
    assert not refined[0]
    # nothing in, nothing out
    out, refined = refine_corners_dense(gray, np.zeros((0, 4, 2)), np.zeros(0), DICT)
    assert out.shape == (0, 4, 2) and refined.shape == (0,)


@pytest.mark.parametrize("tilt_deg,distance", [(0.0, 1.8), (3.0, 1.8), (8.0, 1.0),
                                               (35.0, 1.5), (60.0, 0.8)])
def test_orientation_sensitivity_against_the_geometry(tilt_deg, distance):
    """The sensitivity from the quad alone equals ``s/2 hypot(sin(theta), s/(2f))`` with
    the true view angle theta (within 2% or 0.05 px/rad)."""
    cam = default_camera()
    R = FACING * Rotation.from_euler("xy", [tilt_deg, 0.5 * tilt_deg], degrees=True)
    T = make_transforms(R, [[0.08, -0.04, distance]])[0]
    quad = cam.intrinsics.undistort_points(true_quad(cam, T))
    side = quad_side_lengths(quad).mean()
    theta = view_angles(T[None])[0]
    f = cam.intrinsics.camera_matrix[0, 0]
    want = side / 2 * np.hypot(np.sin(theta), side / (2 * f))
    got = orientation_sensitivity(quad[None], cam.intrinsics.camera_matrix)[0]
    assert got == pytest.approx(want, rel=0.02, abs=0.05)
    # degenerate and non-finite quads: 0, never an error
    bad = np.array([np.zeros((4, 2)), np.full((4, 2), np.nan)])
    assert orientation_sensitivity(bad, cam.intrinsics.camera_matrix).tolist() == [0.0, 0.0]


def test_auto_refinement_aligns_only_the_weak_quads():
    """``refinement="auto"`` (the default): the small marker near head-on at 1.8 m gets
    the pattern's corners, the large one at 0.6 m and the oblique one keep the outline's
    (identical to ``"edge"``)."""
    cam = default_camera()
    weak_T = frontal_pose(2)
    near = make_transforms(FACING * Rotation.from_euler("xy", [5, 3], degrees=True),
                           [[-0.2, 0.05, 0.6]])[0]
    oblique = make_transforms(FACING * Rotation.from_euler("y", 55, degrees=True),
                              [[0.35, 0.2, 1.8]])[0]
    img = render_markers_image(cam, [(5, SIZE, weak_T), (6, SIZE, near), (7, SIZE, oblique)],
                               supersample=2, noise=1.0, seed=2)
    assert DetectorConfig().refinement == "auto"
    found = {ref: detect_markers(img, make_detector(DICT, DetectorConfig(refinement=ref),
                                                    intrinsics=cam.intrinsics))
             for ref in ("auto", "edge", "pattern")}
    for d in found.values():
        assert d.ids.tolist() == [5, 6, 7]
    weak = weak_orientation(found["edge"].corners, cam.intrinsics)
    assert weak.tolist() == [True, False, False]
    # a quad without a sensitivity (degenerate, or no undistorted pixel) is not judged weak
    assert weak_orientation(np.array([np.full((4, 2), np.nan), np.zeros((4, 2))]),
                            cam.intrinsics).tolist() == [False, False]
    auto, edge, pattern = (found[r].corners for r in ("auto", "edge", "pattern"))
    np.testing.assert_array_equal(auto[0], pattern[0])
    np.testing.assert_array_equal(auto[1:], edge[1:])
    assert 0 < np.abs(auto[0] - edge[0]).max() < 0.3  # hundredths of a pixel
    assert np.abs(pattern[1:] - edge[1:]).max() > 0  # the pattern would have moved them
    # without the camera there is no sensitivity to judge by: auto is edge
    plain = {ref: detect_markers(img, make_detector(DICT, DetectorConfig(refinement=ref)))
             for ref in ("auto", "edge")}
    np.testing.assert_array_equal(plain["auto"].corners, plain["edge"].corners)


def test_auto_refinement_follows_the_tracks_last_weak_quad():
    """A quad that reads as well determined is still aligned where the hint of its track
    (the quad it had last) was weak: near head-on a noisy outline now and then reads as
    tilted exactly when it is worst (2 of 24 frames of the codec test below)."""
    cam = default_camera()
    T = make_transforms(FACING * Rotation.from_euler("xy", [20, 5], degrees=True),
                        [[-0.2, 0.05, 0.6]])[0]
    img = render_markers_image(cam, [(6, SIZE, T)], supersample=2, noise=1.0, seed=3)
    found = {}
    for ref in ("auto", "edge", "pattern"):
        found[ref] = detect_markers(img, make_detector(DICT, DetectorConfig(refinement=ref),
                                                       intrinsics=cam.intrinsics)).corners
    assert not weak_orientation(found["edge"], cam.intrinsics)[0]
    np.testing.assert_array_equal(found["auto"], found["edge"])
    # a weak hint (a small square, as if seen head-on from far) where the marker is
    centre = found["edge"][0].mean(axis=0)
    hint = centre + np.array([[-8.0, -8.0], [8, -8], [8, 8], [-8, 8]])
    assert weak_orientation(hint[None], cam.intrinsics)[0]
    auto = detect_markers(img, make_detector(DICT, DetectorConfig(refinement="auto"),
                                             intrinsics=cam.intrinsics), hints=hint[None])
    np.testing.assert_array_equal(auto.corners, found["pattern"])
    # a weak hint elsewhere does not count
    far = detect_markers(img, make_detector(DICT, DetectorConfig(refinement="auto"),
                                            intrinsics=cam.intrinsics), hints=hint[None] + 200)
    np.testing.assert_array_equal(far.corners, found["edge"])


def test_weak_sensitivity_covers_the_head_on_markers_of_the_benchmark():
    """The threshold puts a 6 cm marker at 1.8 m within about 13 degrees of head-on below
    it (12 below, 15 above), and at 0.6 m exactly head-on too (only perspective carries
    its tilt there: 2.25 px/rad), but the same marker 40 degrees off at 1.8 m, or 20
    degrees off at 0.6 m, above it."""
    cam = default_camera()
    K = cam.intrinsics.camera_matrix

    def g(tilt, distance):
        T = make_transforms(FACING * Rotation.from_euler("y", tilt, degrees=True),
                            [[0.0, 0.0, distance]])[0]
        quad = cam.intrinsics.undistort_points(true_quad(cam, T))
        return orientation_sensitivity(quad[None], K)[0]

    assert g(0, 1.8) < g(5, 1.8) < WEAK_SENSITIVITY_PX < g(40, 1.8)
    # the boundary the docstrings quote: about 13 degrees at 1.8 m
    assert g(12, 1.8) < WEAK_SENSITIVITY_PX < g(15, 1.8)
    assert g(0, 0.6) < WEAK_SENSITIVITY_PX < g(20, 0.6)


@pytest.mark.slow
def test_head_on_orientation_through_the_codec():
    """A marker nearly head-on at 1.8 m through H.264 (crf 26), tracks smoothed: the
    pattern's median orientation error is well below the outline fit's, no flips."""
    cam = default_camera()
    rast = Rasterizer(cam, 2)
    n = 24
    truth = [frontal_pose(i) for i in range(n)]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "frontal.mp4"
        w = VideoWriter(path, cam.width, cam.height, cam.fps, crf=26)
        for i, T in enumerate(truth):
            w.write(render_markers_image(cam, [(5, SIZE, T)], supersample=2, noise=1.5,
                                         seed=i, lighting=0.3, rasterizer=rast))
        w.close()
        frames = read_video_frames(path)
    err = {}
    for ref in ("edge", "pattern", "auto"):
        tracker = MarkerTracker(cam.intrinsics, TrackConfig(
            marker_size_m=SIZE, smoothing="cv", detector=DetectorConfig(refinement=ref)),
            kind="video")
        for i, img in enumerate(frames):
            tracker.add_frame(i, i / cam.fps, img)
        tracks = tracker.finish()
        assert len(tracks.frame) == n
        _, dr = pose_errors(tracks.matrices(), np.array([truth[f] for f in tracks.frame]))
        err[ref] = np.degrees(dr)
    assert np.all(err["pattern"] < 10.0)
    assert np.median(err["pattern"]) < 0.9 * np.median(err["edge"]), (
        np.median(err["edge"]), np.median(err["pattern"]))
    # the default refines this marker as "pattern" does: it is small and head-on (in 2
    # of the 24 frames only because its track's last quad was weak)
    np.testing.assert_array_equal(err["auto"], err["pattern"])


@pytest.mark.parametrize("camera", ["pinhole", "fisheye"])
def test_undistorted_crop_matches_per_pixel_resampling(camera):
    """The crop resampled through the distortion computed on a coarse grid equals the
    crop resampled through every pixel's own distortion (a texture of sharp detail, so a
    hundredth of a pixel shows): within 2 grey levels."""
    cam = default_camera() if camera == "pinhole" else fisheye_camera()
    intr = cam.intrinsics
    rng = np.random.default_rng(0)
    g = cv2.GaussianBlur((rng.random((720, 1280)) * 255).astype(np.uint8), (0, 0), 1.0)
    for lo in ([300.0, 200.0], [20.0, 30.0], [1100.0, 600.0]):
        q = np.array(lo) + np.array([[10, 10], [60, 12], [58, 50], [9, 48.0]])
        crop, valid, o = _crop(g, q, intr, 8.0)
        assert valid.shape == crop.shape and np.all(valid == 255)  # inside the image
        h, w = crop.shape
        grid = np.stack(np.meshgrid(np.arange(w) + o[0], np.arange(h) + o[1]), -1)
        src = intr.distort_points(grid).astype(np.float32)
        exact = cv2.remap(g, src[..., 0], src[..., 1], cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)
        assert np.abs(exact.astype(float) - crop).max() <= 2.0


@pytest.mark.parametrize("tilt_deg", [20.0, 50.0])
def test_still_oblique_views_unbiased(tilt_deg):
    """A still, clean render seen 20 and 50 degrees off its line of sight at 1.3 m (5 px
    cells): the pattern's orientation is within 0.1 degree of the truth (a sharp
    template against the blurred image, or the crop resampled through a coarse map,
    biased such views by 0.2-0.8 degrees)."""
    cam = default_camera()
    R = FACING * Rotation.from_euler("xy", [tilt_deg, 8.0], degrees=True)
    T = make_transforms(R, [[0.25, 0.1, 1.3]])[0]
    img = render_markers_image(cam, [(5, SIZE, T)], supersample=2, noise=0.0, seed=0)
    d = detect_markers(img, make_detector(DICT, intrinsics=cam.intrinsics))
    assert d.ids.tolist() == [5]
    quad, refined = refine_corners_dense(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), d.corners,
                                         d.ids, DICT, cam.intrinsics)
    assert refined[0]
    cand = estimate_pose(quad[0], SIZE, cam.intrinsics)
    errs = pose_errors(cand.cam_T_marker, np.broadcast_to(T, (2, 4, 4)))[1]
    assert np.degrees(errs.min()) < 0.1, np.degrees(errs)


def _sheet_spread(tracks) -> tuple[float, float]:
    """Median spread (mm, degrees) of the relative poses of the sheet's marker pairs
    about each pair's own mean, over the frames that see both."""
    T = tracks.matrices()
    by: dict[int, dict[int, np.ndarray]] = {}
    for k, (f, m) in enumerate(zip(tracks.frame, tracks.marker, strict=True)):
        by.setdefault(int(f), {})[int(m)] = T[k]
    markers = sorted(set(tracks.marker.tolist()))
    dp, dr = [], []
    for i, a in enumerate(markers):
        for b in markers[i + 1:]:
            rel = np.array([np.linalg.inv(d[a]) @ d[b] for d in by.values()
                            if a in d and b in d])
            if len(rel) < 5:
                continue
            p, R = rel[:, :3, 3], Rotation.from_matrix(rel[:, :3, :3])
            dp.append(np.linalg.norm(p - np.median(p, axis=0), axis=1))
            dr.append((R * R.mean().inv()).magnitude())
    return (1e3 * float(np.median(np.concatenate(dp))),
            float(np.degrees(np.median(np.concatenate(dr)))))


@pytest.mark.real
@pytest.mark.slow
def test_real_sheet_video_relative_poses_steadier(data_dir):
    """The real hand-held sheet of six markers (tests/data/aruco_video; the paper bends
    a little): with the pattern, the markers' relative poses spread less than with the
    outline fit alone, and no pose is lost."""
    folder = data_dir / "aruco_video"
    cam = read_calibration(folder / "intrinsics.yml")
    out = {}
    for ref in ("edge", "pattern"):
        config = TrackConfig(dictionary="DICT_ARUCO_ORIGINAL", marker_size_m=0.05,
                             detector=DetectorConfig(refinement=ref))
        tracks = track_video(open_frames(folder / "sheet.avi"), cam, config, progress=False)
        out[ref] = (len(tracks), *_sheet_spread(tracks))
    assert out["pattern"][0] == out["edge"][0]
    assert out["pattern"][1] < 0.95 * out["edge"][1], out
    assert out["pattern"][2] < out["edge"][2], out


def test_template_is_read_only_and_ids_checked():
    tpl, mask, corners = marker_template(DICT, 3)
    for arr in (tpl, mask, corners):
        assert not arr.flags.writeable
    with pytest.raises(VisionArticError, match="not in"):
        marker_template(DICT, 10_000)
    # refine_corners_dense leaves an id outside the dictionary alone
    quad = np.array([[[100.0, 100], [140, 100], [140, 140], [100, 140]]])
    gray = np.full((300, 300), 200, np.uint8)
    out, refined = refine_corners_dense(gray, quad, np.array([10_000]), DICT)
    assert not refined[0] and np.array_equal(out, quad)


def test_degenerate_and_grazing_quads_left_alone():
    """A collinear quad, a thin rhombus and a quad stretched 4 times more one way than
    the other are returned as given, without raising."""
    gray = np.full((720, 1280), 128, np.uint8)
    quads = np.array([
        [[400, 400], [500, 400], [600, 400], [500, 400.5]],
        [[400, 400], [500, 405], [600, 410], [500, 405.5]],
        [[400, 400], [560, 400], [560, 440], [400, 440]],
    ], dtype=float)
    for cam in (None, default_camera().intrinsics):
        out, refined = refine_corners_dense(gray, quads, np.array([1, 2, 3]), DICT, cam)
        assert not refined.any() and np.array_equal(out, quads)


@pytest.mark.parametrize("distorted", [False, True])
def test_quad_at_the_image_border(distorted):
    """A marker running 1-2 px past the image's left border: the part past it is not
    compared (ECC would read black there, or the lens's resampling the border's copies),
    so the quad still comes out about as accurate as inside the image."""
    cam = default_camera()
    intr = cam.intrinsics if distorted else cam.intrinsics.ideal()
    cam = Camera(intr, cam.fps, cam.world_T_cam)
    rng = np.random.default_rng(5)
    errs = []
    for i in range(4):
        R = FACING * Rotation.from_euler("xyz", [5 * i, -4, 7 * i], degrees=True)
        T = make_transforms(R, [[0.0, 0.0, 1.6]])[0]
        # slide the marker so that its black square's left edge is 1-2 px outside
        for _ in range(6):
            truth = true_quad(cam, T)
            T[0, 3] += (-1.0 - 0.3 * i - truth[:, 0].min()) * 1.6 / intr.fx
        truth = true_quad(cam, T)
        assert -2.5 < truth[:, 0].min() < -0.5
        img = render_markers_image(cam, [(5, SIZE, T)], supersample=2, noise=0.5, seed=i)
        noisy = shape_noise(truth, 0.15, rng)
        out, refined = refine_corners_dense(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY),
                                            noisy[None], np.array([5]), DICT, intr)
        assert refined[0]
        errs.append(np.linalg.norm(out[0] - truth, axis=1).mean())
    assert np.median(errs) < 0.03, errs


def test_position_and_size_unbiased():
    """Starting from corners with 0.15 px of noise in every direction (centroid and size
    included), the aligned quad's centroid and size are right: distance bias within
    1e-3 of the truth over a few head-on views."""
    cam = default_camera()
    rast = Rasterizer(cam, 2)
    rng = np.random.default_rng(11)
    scale = []
    for i in range(6):
        T = frontal_pose(i, distance=1.5)
        img = render_markers_image(cam, [(5, SIZE, T)], supersample=2, noise=1.0, seed=i,
                                   rasterizer=rast)
        truth = true_quad(cam, T)
        noisy = truth + rng.normal(0, 0.15, truth.shape)
        out, refined = refine_corners_dense(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY),
                                            noisy[None], np.array([5]), DICT, cam.intrinsics)
        assert refined[0]
        assert np.linalg.norm(out[0].mean(axis=0) - truth.mean(axis=0)) < 0.03
        r = lambda q: np.linalg.norm(q - q.mean(axis=0), axis=1).mean()  # noqa: E731
        scale.append(r(out[0]) / r(truth) - 1.0)
    assert abs(np.median(scale)) < 1e-3, scale
