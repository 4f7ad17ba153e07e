"""Marker detection and corner refinement, against analytic ground truth.

The helpers at the top render markers exactly (supersampled perspective warp of
``generateImageMarker`` with OpenCV's pixel-centre convention, optional lens
distortion); the other tracker tests import them from here.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.dictionaries import DEFAULT_DICTIONARY, dictionary_names, get_dictionary
from vision_artic.core.track_config import DetectorConfig
from vision_artic.errors import VisionArticError
from vision_artic.tracking.detect import detect_markers
from vision_artic.tracking.detector import Detections, make_detector

W720, H720 = 1280, 720


def camera_720p(dist: np.ndarray | None = None, width: int = W720, height: int = H720,
                fx: float | None = None) -> CameraIntrinsics:
    """A 720p pinhole camera (about 70 degrees horizontal field of view)."""
    f = fx if fx is not None else 0.7 * width
    K = np.array([[f, 0, (width - 1) / 2 + 3.2], [0, f, (height - 1) / 2 - 2.1], [0, 0, 1]])
    return CameraIntrinsics(K, np.zeros(5) if dist is None else dist, width, height)


def marker_corners_3d(size_m: float) -> np.ndarray:
    """The contract's marker corners (4, 3) in the marker frame: TL, TR, BR, BL."""
    h = size_m / 2
    return np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)


def project(cam: CameraIntrinsics, cam_T_marker: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Pixels (n, 2) of marker-frame points (n, 3), with the camera's distortion."""
    rvec = cv2.Rodrigues(cam_T_marker[:3, :3])[0]
    return cv2.projectPoints(pts, rvec, cam_T_marker[:3, 3], cam.camera_matrix,
                             cam.dist_coeffs)[0].reshape(-1, 2)


def pose(t: tuple[float, float, float], euler_deg: tuple[float, float, float] = (0, 0, 0)
         ) -> np.ndarray:
    """cam_T_marker from a translation and xyz Euler angles (degrees) of the marker.

    Zero angles face the marker to the camera (marker z towards the camera, i.e. the
    marker frame is rotated 180 degrees about x from the camera frame).
    """
    R = Rotation.from_euler("x", 180, degrees=True) * Rotation.from_euler(
        "xyz", euler_deg, degrees=True)
    T = np.eye(4)
    T[:3, :3] = R.as_matrix()
    T[:3, 3] = t
    return T


def render_markers(cam: CameraIntrinsics, markers: list[tuple[int, float, np.ndarray]],
                   dictionary: str = DEFAULT_DICTIONARY, supersample: int = 4,
                   background: int = 110, noise: float = 0.0, blur: float = 0.0,
                   seed: int = 0, quiet_cells: float = 1.5) -> np.ndarray:
    """Render markers (id, size_m, cam_T_marker) into a grey image (h, w) uint8.

    Each marker carries a white quiet zone of ``quiet_cells`` cells. The image is drawn
    at ``supersample`` times the resolution and area-averaged down, so edges are exact
    to the pixel-area model; pixel (0, 0)'s centre is at (0, 0).
    """
    d = get_dictionary(dictionary)
    cells = d.markerSize + 2
    ppc = 24
    s = supersample
    hi = np.full((cam.height * s, cam.width * s), background, np.uint8)
    K = cam.camera_matrix
    S = np.array([[s, 0, (s - 1) / 2], [0, s, (s - 1) / 2], [0, 0, 1]])
    for mid, size, T in markers:
        img = cv2.aruco.generateImageMarker(d, int(mid), cells * ppc)
        q = int(round(quiet_cells * ppc))
        tex = cv2.copyMakeBorder(img, q, q, q, q, cv2.BORDER_CONSTANT, value=255)
        n_tex = tex.shape[0]
        px = size / (cells * ppc)  # metres per texture pixel
        half = n_tex * px / 2
        A = np.array([[px, 0, px / 2 - half], [0, -px, half - px / 2], [0, 0, 1]])
        H = S @ K @ np.c_[T[:3, 0], T[:3, 1], T[:3, 3]] @ A
        warped = cv2.warpPerspective(tex, H, (hi.shape[1], hi.shape[0]), flags=cv2.INTER_LINEAR,
                                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        mask = cv2.warpPerspective(np.full_like(tex, 255), H, (hi.shape[1], hi.shape[0]),
                                   flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                   borderValue=0)
        a = mask.astype(np.float32) / 255.0  # coverage; ``warped`` is already weighted by it
        hi = np.where(mask > 0, (hi * (1 - a) + warped).round(), hi).astype(np.uint8)
    lo = cv2.resize(hi.astype(np.float32), (cam.width, cam.height), interpolation=cv2.INTER_AREA)
    if np.any(cam.dist_coeffs != 0):
        # each distorted pixel looks up its undistorted position in the pinhole image
        xs, ys = np.meshgrid(np.arange(cam.width, dtype=np.float64),
                             np.arange(cam.height, dtype=np.float64))
        grid = np.stack([xs, ys], -1).reshape(-1, 1, 2)
        und = cv2.undistortPoints(grid, K, cam.dist_coeffs, None, None, K,
                                      (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40,
                                       1e-9)).reshape(cam.height, cam.width, 2)
        lo = cv2.remap(lo, und[..., 0].astype(np.float32), und[..., 1].astype(np.float32),
                       cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    if blur > 0:
        lo = cv2.GaussianBlur(lo, (0, 0), blur)
    if noise > 0:
        lo = lo + np.random.default_rng(seed).normal(0, noise, lo.shape)
    return np.clip(lo.round(), 0, 255).astype(np.uint8)


def true_corners(cam: CameraIntrinsics, size: float, T: np.ndarray) -> np.ndarray:
    return project(cam, T, marker_corners_3d(size))


def corner_errors(det: Detections, cam: CameraIntrinsics,
                  markers: list[tuple[int, float, np.ndarray]]) -> np.ndarray:
    """Signed corner errors (m, 4, 2) of the detected markers that are in ``markers``."""
    errs = []
    for mid, size, T in markers:
        k = np.flatnonzero(det.ids == mid)
        if len(k):
            errs.append(det.corners[k[0]] - true_corners(cam, size, T))
    return np.array(errs).reshape(-1, 4, 2)


def scene_grid(distance: float, size: float = 0.06, n: int = 6, seed: int = 0,
               max_tilt: float = 40.0) -> list[tuple[int, float, np.ndarray]]:
    """``n`` markers at ``distance`` m, spread over the view and randomly tilted."""
    rng = np.random.default_rng(seed)
    out = []
    cols = 3
    for i in range(n):
        x = (i % cols - (cols - 1) / 2) * 0.45 * distance
        y = (i // cols - 0.5) * 0.35 * distance
        eul = np.r_[rng.uniform(-max_tilt, max_tilt, 2), rng.uniform(-180, 180)]
        out.append((i + 1, size, pose((x, y, distance), tuple(eul))))
    return out


# ---------------------------------------------------------------------------------------


def test_dictionary_names_and_errors():
    names = dictionary_names()
    assert "DICT_APRILTAG_36h11" in names and "DICT_4X4_50" in names
    assert get_dictionary("DICT_6X6_250").markerSize == 6
    with pytest.raises(VisionArticError, match="unknown marker dictionary"):
        get_dictionary("DICT_NOPE")
    with pytest.raises(VisionArticError, match="refinement"):
        make_detector(config=DetectorConfig(refinement="magic"))


def test_empty_image_gives_empty_detections():
    det = detect_markers(np.full((240, 320, 3), 200, np.uint8), make_detector())
    assert len(det) == 0 and det.corners.shape == (0, 4, 2) and det.ids.dtype == np.int64


@pytest.mark.parametrize("distance", [1.0, 2.0])
def test_edge_refinement_unbiased(distance):
    """Corners within 0.1 px (mean bias well under), OpenCV's own sit inside the edge."""
    cam = camera_720p()
    markers = scene_grid(distance, n=6, seed=1)
    img = render_markers(cam, markers, noise=1.0)
    ours = detect_markers(img, make_detector())
    plain = detect_markers(img, make_detector(config=DetectorConfig(refinement="none")))
    assert set(ours.ids.tolist()) == {m[0] for m in markers}
    e = corner_errors(ours, cam, markers)
    e_plain = corner_errors(plain, cam, markers)
    # radial (outward) component of the error, positive outwards
    def outward(err, det):
        res = []
        for (_mid, size, T), ee in zip(markers, err, strict=False):
            tc = true_corners(cam, size, T)
            r = tc - tc.mean(axis=0)
            r /= np.linalg.norm(r, axis=1, keepdims=True)
            res.append(np.sum(ee * r, axis=1))
        return np.concatenate(res)
    bias_ours = np.mean(outward(e, ours))
    bias_plain = np.mean(outward(e_plain, plain))
    assert abs(bias_ours) < 0.05, bias_ours
    assert bias_plain < -0.15, bias_plain  # the documented inward bias of OpenCV's corners
    assert np.median(np.linalg.norm(e, axis=2)) < 0.1


def test_edge_refinement_with_distortion():
    dist = np.array([-0.28, 0.09, 0.0005, -0.0003, -0.012])
    cam = camera_720p(dist)
    markers = scene_grid(1.0, n=6, seed=2)
    img = render_markers(cam, markers)
    det_d = make_detector(intrinsics=cam)
    e = corner_errors(detect_markers(img, det_d), cam, markers)
    assert len(e) == 6
    assert np.median(np.linalg.norm(e, axis=2)) < 0.1


def test_allow_list_and_dictionary_filter():
    cam = camera_720p()
    markers = scene_grid(1.0, n=4)
    img = render_markers(cam, markers)
    det = detect_markers(img, make_detector(allowed_ids={2, 3, 99}))
    assert det.ids.tolist() == [2, 3]
    # markers of another dictionary are not reported
    assert len(detect_markers(img, make_detector("DICT_4X4_50"))) == 0


def test_other_dictionary():
    cam = camera_720p()
    markers = [(7, 0.08, pose((0.0, 0.0, 1.0), (20, -10, 30))),
               (42, 0.08, pose((0.3, 0.1, 1.2), (-25, 5, 0)))]
    img = render_markers(cam, markers, dictionary="DICT_6X6_250")
    det = detect_markers(img, make_detector("DICT_6X6_250"))
    assert det.ids.tolist() == [7, 42]
    assert np.max(np.abs(corner_errors(det, cam, markers))) < 0.25


def test_half_resolution_pass_in_image_pixels():
    """The first pass's large window runs at half resolution; its quads come back in the
    image's pixels (no shift: the signed mean error is small in x and y, though each
    corner is 1-2 px off), and the edge-line fit takes them to the true corners."""
    from vision_artic.tracking.detect import _half_resolution_pass
    from vision_artic.tracking.edges import refine_corners_edge

    cam = camera_720p()
    markers = scene_grid(1.0, n=6, seed=3)
    img = render_markers(cam, markers, noise=1.0)
    detector = make_detector()
    (c, ids, _), _ = _half_resolution_pass(img, detector.coarse)
    assert set(ids.tolist()) == {m[0] for m in markers}
    e = corner_errors(Detections(ids, c, np.ones(len(ids))), cam, markers)
    assert np.all(np.abs(e.reshape(-1, 2).mean(axis=0)) < 0.2), e.reshape(-1, 2).mean(axis=0)
    refined = refine_corners_edge(img, c, detector.modules)
    e = corner_errors(Detections(ids, refined, np.ones(len(ids))), cam, markers)
    assert np.median(np.linalg.norm(e, axis=2)) < 0.05


@pytest.mark.parametrize("seed, distance", [(1, 3.0), (2, 3.4)])
def test_small_marker_read_in_an_enlarged_crop(monkeypatch, seed, distance):
    """A 6 cm tag at 3-3.4 m seen 60 degrees off its line of sight (about 1.5 px a cell
    across its short sides): OpenCV reads it neither in the whole image nor in a crop
    around its last quad, but does in that crop enlarged."""
    import vision_artic.tracking.detect as detect

    cam = camera_720p()
    T = pose((0.1, 0.05, distance), (60, 10, 20 + 7 * seed))
    img = render_markers(cam, [(3, 0.06, T)], noise=1.5, blur=0.5, seed=seed)
    truth = true_corners(cam, 0.06, T)
    det = make_detector(kind="video")
    assert 3 not in detect_markers(img, det, search_rejected=False).ids
    found = detect_markers(img, det, hints=truth[None], search_rejected=False)
    assert found.ids.tolist() == [3]
    assert np.abs(found.corners[0] - truth).max() < 0.3
    monkeypatch.setattr(detect, "CROP_UPSCALE", 1)
    assert 3 not in detect_markers(img, det, hints=truth[None], search_rejected=False).ids


def test_refit_setting_kept_with_a_tiny_quad_in_the_batch():
    """A quad with a side under 3 px is left as it is, and the others are refined as if
    it were not there, with the caller's ``refit_px``: a batch holding it gives the same
    corners, and starts 1.5 px off give different corners with and without the refit."""
    from vision_artic.tracking.edges import refine_corners_edge

    cam = camera_720p()
    markers = scene_grid(1.0, n=4, seed=3)
    gray = render_markers(cam, markers, noise=1.0, blur=1.2)
    start = np.array([true_corners(cam, size, T) for _, size, T in markers])
    start = start + np.random.default_rng(0).normal(0, 1.5, start.shape)
    tiny = np.array([[[100, 100], [101, 100], [101, 101], [100, 101]]], np.float64)
    batch = np.concatenate([start, tiny])
    for refit in (np.inf, 1.0):
        alone = refine_corners_edge(gray, start, 8, refit_px=refit)
        together = refine_corners_edge(gray, batch, 8, refit_px=refit)
        assert np.array_equal(together[:-1], alone) and np.array_equal(together[-1], tiny[0])
    assert not np.array_equal(refine_corners_edge(gray, start, 8, refit_px=np.inf),
                              refine_corners_edge(gray, start, 8, refit_px=1.0))
