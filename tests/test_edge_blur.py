"""The edge centroids' bias under blur, and the border model that corrects it."""

import cv2
import numpy as np
import pytest

from vision_artic.tracking.edges import refine_corners_edge

TEXEL = 24  # texture pixels per cell
SUPER = 4  # the image is rendered at this many times its resolution, then area-averaged


def _render(cell_px: float, sigma: float, quiet_cells: int, background: int,
            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """An AprilTag 36h11 marker (8 cells across, ``cell_px`` pixels a cell) at a random
    roll and sub-pixel position, its white quiet zone ``quiet_cells`` wide on a grey
    ``background``, antialiased, blurred by a Gaussian of ``sigma`` pixels, noise 2 grey
    levels. Returns the image (uint8) and the black square's corners (4, 2), pixels."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    q = quiet_cells * TEXEL
    tex = cv2.copyMakeBorder(cv2.aruco.generateImageMarker(d, 7, 8 * TEXEL, borderBits=1),
                             q, q, q, q, cv2.BORDER_CONSTANT, value=255)
    lo, hi = q - 0.5, q + 8 * TEXEL - 0.5
    tc = np.float32([[lo, lo], [hi, lo], [hi, hi], [lo, hi]])
    ang = rng.uniform(0, 2 * np.pi)
    u = np.array([np.cos(ang), np.sin(ang)])
    v = np.array([-u[1], u[0]])
    h = 4 * cell_px
    c0 = np.array([40.0, 40.0]) + rng.uniform(0, 1, 2)
    gt = np.array([c0 - h * u - h * v, c0 + h * u - h * v, c0 + h * u + h * v,
                   c0 - h * u + h * v])
    size = 80
    H = cv2.getPerspectiveTransform(tc, (gt * SUPER + (SUPER - 1) / 2).astype(np.float32))
    big = cv2.warpPerspective(tex, H, (size * SUPER, size * SUPER), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=background)
    img = cv2.resize(big, (size, size), interpolation=cv2.INTER_AREA).astype(np.float32)
    img = cv2.GaussianBlur(img, (0, 0), sigma) + rng.normal(0, 2.0, img.shape)
    return np.clip(img * 0.8 + 25, 0, 255).round().astype(np.uint8), gt


def _radial_bias(cell_px, sigma, quiet_cells, background, blur_model, n=6):
    """Mean outward corner error (pixels) of the edge fit over ``n`` renders."""
    rng = np.random.default_rng(3)
    out = []
    for _ in range(n):
        img, gt = _render(cell_px, sigma, quiet_cells, background, rng)
        start = gt + rng.normal(0, 0.3, gt.shape)
        c = refine_corners_edge(img, start[None], 8, blur_model=blur_model)[0]
        r = gt - gt.mean(axis=0)
        r /= np.linalg.norm(r, axis=1, keepdims=True)
        out.append(((c - gt) * r).sum(axis=1).mean())
    return float(np.mean(out))


def test_blur_pushes_centroids_out_and_the_border_model_takes_it_off():
    # 3.4 px a cell, blur 1.2 px, a wide quiet zone: a white bit's edge a cell inside
    # cuts the inner tail of the outer edge's gradient
    plain = _radial_bias(3.4, 1.2, 2, 140, blur_model=False)
    corrected = _radial_bias(3.4, 1.2, 2, 140, blur_model=True)
    assert plain > 0.06
    assert abs(corrected) < 0.03


def test_a_darker_ground_a_cell_out_pulls_in_and_the_model_takes_that_off_too():
    # a one-cell quiet zone: the background's edge pulls the other way (here more than
    # the bits do)
    plain = _radial_bias(3.4, 1.2, 1, 140, blur_model=False)
    corrected = _radial_bias(3.4, 1.2, 1, 140, blur_model=True)
    assert plain < -0.06
    assert abs(corrected) < 0.03


@pytest.mark.parametrize("blur_model", [False, True])
def test_sharp_large_markers_unbiased_either_way(blur_model):
    assert abs(_radial_bias(8.0, 0.6, 2, 140, blur_model, n=3)) < 0.02
