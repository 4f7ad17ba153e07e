"""Dense refinement of marker quads: the marker's whole pattern aligned to the image.

Seen nearly head-on, a marker's orientation rests on the perspective shape of its quad,
a few hundredths of a pixel at 1.8 m for a 6 cm marker at 720p; four corners from the outline
(:func:`~vision_artic.tracking.detect.refine_corners_edge`) carry the noise of the
outline's four edges alone. The marker's bit pattern is known from its dictionary, so a
homography that aligns a template of the whole marker (border, bits and the inner
edges between them) to the image measures that shape with many more edges: OpenCV's
ECC alignment (``cv2.findTransformECCWithMask``, which maximises the correlation
coefficient, so it does not mind the print's contrast or the lighting's brightness).

From the alignment only the quad's shape is kept: its centroid and size (which set the
marker's position and distance) stay those of the outline fit, since under blur the
alignment's scale is biased (a few parts per thousand smaller on clean renders of a
marker of about 4 px a module, ``cv2.findTransformECCWithMask`` with a 3 px Gaussian;
the outline fit's scale is right to 3e-5 there).

Only markers of :data:`MIN_CELL_PX` to :data:`MAX_CELL_PX` pixels a cell are aligned:
small ones, where the outline has few pixels an edge and the four corners decide
least. Measured on the tracking scenes of ``benchmarks/track_accuracy.py`` (renders
through x264 at crf 26, where the codec's corner error of about 0.065 px limits head-on
views; these are our renders): median orientation error of a marker head-on at 1.8 m
1.72 -> 1.55 degrees (tracks smoothed, ``smoothing="cv"``: 1.55 -> 0.87), of the
cabinet's two head-on markers 1.33 -> 0.96 (fused into their part and smoothed: 0.73 ->
0.42), 0.5 ms a marker. On real footage (the test data's sheet video, 6-17 px cells;
the Duckietown turntable images, 12 px) aligning every marker was about even or better,
see :data:`MIN_CELL_PX`. But the alignment has biases of its own, view by view: on the
shipped videos (renders, 4-6 px cells) it halves the error of some markers and doubles
that of others, most of all still ones (the yard stick's fixed segment 0.24 -> 0.85
degrees median, the microwave's body 0.07 -> 0.23, the cabinet's 0.14 -> 0.43), where
no frame-to-frame noise averages out and a bias is all there is. So it is opt-in
(``DetectorConfig(refinement="pattern")``, ``track --refinement pattern``), not the
default.

The alignment is done in the undistorted image when the camera has distortion (pinhole
or fisheye), where the marker's image is a homography of its face: the crop around the
marker is resampled there with ``cv2.remap``.

Pixel convention: OpenCV's, the centre of pixel (0, 0) is at (0, 0).
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.dictionaries import get_dictionary

#: Markers are aligned when their cells measure MIN_CELL_PX to MAX_CELL_PX pixels
#: (shortest side / mean side over the modules across). Below 3 px the alignment made
#: 2.25 px cells worse (6 cm at 3 m: 0.745 -> 0.784 degrees median); above 6 px the
#: outline fit has edges enough (6 cm at 0.5 m, 13 px cells: 0.069 -> 0.087 degrees) and
#: the alignment costs more (its template grows with the square of the cell): on the
#: real sheet video of the test data (6-17 px cells) aligning every marker changed the
#: spread of the markers' relative orientations from 2.03 to 1.95 degrees, on the real
#: Duckietown turntable images (12 px cells) the median yaw error from 1.69 to 1.35, at
#: 1.3 ms a marker.
MIN_CELL_PX = 3.0
MAX_CELL_PX = 6.0
#: Smallest template pixels per module (the template is drawn at the marker's cell size
#: in the image, at least this): 3 px gave 1.59 degrees head-on at 1.8 m, 4-8 px
#: 1.42-1.48 (renders).
MODULE_PX = 4
#: White modules around the black square in the template (printed markers have at
#: least one, the usual quiet zone) ...
QUIET_MODULES = 1
#: ... of which this many modules next to the black square are compared: prints trim
#: the quiet zone, and beyond it lies whatever the marker is stuck on (comparing all of
#: it made the Duckietown yaw error worse, 2.50 degrees median, half of it 1.39; none of
#: it, or half a module less than the square, made the shipped videos' worse).
QUIET_COMPARED = 0.5
#: Side of the Gaussian ``cv2.findTransformECCWithMask`` smooths both images with,
#: template pixels (1: none; 1 gave 1.56 degrees head-on, 3 gave 1.42, 5 gave 1.46).
GAUSS_KSIZE = 3
#: ECC's iterations and its stopping increment of the correlation coefficient (from the
#: outline fit's corners it converges in two or three; 3, 10 and 50 gave the same quads).
CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 10, 1e-4)
#: The alignment is kept when its correlation coefficient reaches this (0.96-0.99 on the
#: real sheet video, 0.99 on renders; a partly hidden marker, a reflection or a wrong
#: template give less) ...
MIN_CORRELATION = 0.85
#: ... and it moves no corner further than this fraction of a cell from the outline
#: fit's (they agree to about 0.1 px where both are right).
MAX_SHIFT_CELLS = 0.25
#: Image pixels kept around the quad in the crop.
CROP_PAD_PX = 6
#: Spacing of the grid the lens distortion is computed on for a crop, pixels.
_MAP_STEP_PX = 6


@lru_cache(maxsize=2048)
def marker_template(dictionary: str, marker_id: int, module_px: int = MODULE_PX,
                    quiet_modules: int = QUIET_MODULES
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The template ECC aligns to the image for one marker.

    Returns
    -------
    image : ndarray of shape (s, s), float32
        The marker (black square, bits) framed by ``quiet_modules`` white modules, grey
        levels 0 and 255, ``s = (modules + 2 quiet_modules) module_px`` pixels.
    mask : ndarray of shape (s, s), uint8
        255 where the template is compared: the black square and the inner
        :data:`QUIET_COMPARED` modules of the quiet zone, but not the quiet zone's corner
        squares, where markers laid out corner to corner (chessboard-style boards) show
        their neighbours' black.
    corners : ndarray of shape (4, 2), float64
        The black square's corners in template pixels, in OpenCV's order (the marker
        image's top-left, top-right, bottom-right, bottom-left).
    """
    d = get_dictionary(dictionary)
    modules = int(d.markerSize) + 2
    img = cv2.aruco.generateImageMarker(d, int(marker_id), modules * module_px, borderBits=1)
    q = quiet_modules * module_px
    img = cv2.copyMakeBorder(img, q, q, q, q, cv2.BORDER_CONSTANT, value=255)
    s = img.shape[0]
    # compared: the black square grown by QUIET_COMPARED modules (inset when negative),
    # without the quiet zone's corner squares
    e = int(round(q + QUIET_COMPARED * module_px))
    mask = np.zeros((s, s), np.uint8)
    mask[q - e + q:s - q + e - q, :] = 0
    a, b = q - (e - q), s - q + (e - q)
    mask[a:b, a:b] = 255
    if e > q:
        for r in (slice(a, q), slice(s - q, b)):
            for c in (slice(a, q), slice(s - q, b)):
                mask[r, c] = 0
    lo, hi = q - 0.5, s - q - 0.5  # pixel edges of the black square
    corners = np.array([[lo, lo], [hi, lo], [hi, hi], [lo, hi]])
    for arr in (img, mask, corners):
        arr.setflags(write=False)
    return img.astype(np.float32), mask, corners


def _crop(gray: np.ndarray, quad: np.ndarray, intrinsics: CameraIntrinsics | None
          ) -> tuple[np.ndarray, np.ndarray]:
    """The image around ``quad`` (4, 2) (undistorted pixels when the camera has
    distortion) as float32, and its top-left pixel's position in those pixels."""
    lo = np.floor(quad.min(axis=0) - CROP_PAD_PX)
    hi = np.ceil(quad.max(axis=0) + CROP_PAD_PX)
    if intrinsics is None or not intrinsics.has_distortion:
        lo = np.maximum(lo, 0)
        hi = np.minimum(hi, [gray.shape[1] - 1, gray.shape[0] - 1])
        x0, y0, x1, y1 = (int(v) for v in (*lo, *hi))
        return gray[y0:y1 + 1, x0:x1 + 1].astype(np.float32), lo
    w, h = (int(v) for v in hi - lo + 1)
    # the distortion on a coarse grid, bilinearly interpolated to every pixel: a smooth
    # map over a few pixels (interpolation errors far below a hundredth of a pixel),
    # at a twentieth of distorting every pixel
    nx, ny = max(2, -(-w // _MAP_STEP_PX) + 1), max(2, -(-h // _MAP_STEP_PX) + 1)
    gx, gy = np.linspace(lo[0], hi[0], nx), np.linspace(lo[1], hi[1], ny)
    coarse = intrinsics.distort_points(np.stack(np.meshgrid(gx, gy), axis=-1))
    # each crop pixel's fractional position on the coarse grid
    fx = np.interp(np.arange(w), np.linspace(0, w - 1, nx), np.arange(nx))
    fy = np.interp(np.arange(h), np.linspace(0, h - 1, ny), np.arange(ny))
    src = cv2.remap(coarse.astype(np.float32),
                    *np.meshgrid(fx.astype(np.float32), fy.astype(np.float32)),
                    cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    crop = cv2.remap(gray, src[..., 0], src[..., 1], cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)
    return crop.astype(np.float32), lo


def _mean_radius(quad: np.ndarray) -> float:
    return float(np.mean(np.linalg.norm(quad - quad.mean(axis=0), axis=1)))


def refine_corners_dense(gray: np.ndarray, corners: np.ndarray, ids: np.ndarray,
                         dictionary: str, intrinsics: CameraIntrinsics | None = None
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Refine the shape of each marker quad by aligning its template to the image.

    Parameters
    ----------
    gray : ndarray of shape (h, w), uint8
        Grey image.
    corners : ndarray of shape (n, 4, 2)
        Quads in pixels, OpenCV's order, from the outline fit (their centroid and size
        are kept).
    ids : ndarray of shape (n,), int
        Marker ids (which pattern each quad holds).
    dictionary : str
        OpenCV dictionary name.
    intrinsics : CameraIntrinsics or None
        With distortion, the alignment runs in the undistorted image.

    Returns
    -------
    corners : ndarray of shape (n, 4, 2), float64
        Refined quads; a quad whose alignment fails or is not kept (see
        :data:`MIN_CORRELATION`, :data:`MAX_SHIFT_CELLS`, :data:`MIN_CELL_PX`) is
        returned as given.
    refined : ndarray of shape (n,), bool
        Which quads were refined.
    """
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    out = corners.copy()
    refined = np.zeros(len(corners), dtype=bool)
    if len(corners) == 0:
        return out, refined
    modules = int(get_dictionary(dictionary).markerSize) + 2
    distorted = intrinsics is not None and intrinsics.has_distortion
    quads = intrinsics.undistort_points(corners) if distorted else corners
    sides = np.linalg.norm(quads - np.roll(quads, -1, axis=1), axis=2)
    cell = sides / modules
    for k, (quad, marker_id) in enumerate(zip(quads, np.asarray(ids).reshape(-1),
                                              strict=True)):
        if (not np.all(np.isfinite(quad)) or cell[k].min() < MIN_CELL_PX
                or cell[k].mean() > MAX_CELL_PX):
            continue
        # the template at about the marker's scale in the image
        px = int(np.clip(np.rint(cell[k].mean()), MODULE_PX, MAX_CELL_PX))
        tpl, mask, tc = marker_template(dictionary, int(marker_id), px)
        crop, origin = _crop(gray, quad, intrinsics)
        local = quad - origin
        H0 = cv2.getPerspectiveTransform(tc.astype(np.float32), local.astype(np.float32))
        try:
            rho, H = cv2.findTransformECCWithMask(tpl, crop, mask, None,
                                                  H0.astype(np.float32),
                                                  cv2.MOTION_HOMOGRAPHY, CRITERIA,
                                                  GAUSS_KSIZE)
        except cv2.error:  # ECC did not converge (flat or lost crop)
            continue
        if not rho >= MIN_CORRELATION:
            continue
        shape = cv2.perspectiveTransform(tc[None], H.astype(np.float64))[0] + origin
        # the alignment's shape at the outline's centroid and size
        new = quad.mean(axis=0) + (shape - shape.mean(axis=0)) * (
            _mean_radius(quad) / _mean_radius(shape))
        if np.max(np.linalg.norm(new - quad, axis=1)) > MAX_SHIFT_CELLS * cell[k].mean():
            continue
        out[k] = intrinsics.distort_points(new) if distorted else new
        refined[k] = True
    return out, refined
