"""Dense refinement of marker quads: the marker's whole pattern aligned to the image.

Seen nearly head-on, a marker's orientation rests on the perspective shape of its quad,
a few hundredths of a pixel at 1.8 m for a 6 cm marker at 720p; four corners from the
outline (:func:`~vision_artic.tracking.edges.refine_corners_edge`) carry the noise of the
outline's four edges alone. The marker's bit pattern is known from its dictionary, so a
homography that aligns a template of the whole marker (border, bits and the inner
edges between them) to the image measures that shape with many more edges: OpenCV's
ECC alignment (``cv2.findTransformECCWithMask``, which maximises the correlation
coefficient, so it does not mind the print's contrast or the lighting's brightness),
started from the outline fit's quad.

The template is blurred as the image is: a sharp template against a blurred image,
compared over a window that is not symmetric about every edge, shrinks the fitted square
by parts per thousand and tilts it on oblique views. The blur is an isotropic Gaussian
in the image, shaped for the template through the homography's local stretch, its width
the one of :data:`BLUR_SIGMAS_PX` that correlates best with the aligned crop (one more
alignment with it when it is not the first guess).

Markers of at least :data:`MIN_CELL_PX` pixels a cell are aligned. The alignment costs
several times the detection's share of a frame per marker, so by default
(``refinement="auto"``) only the quads whose orientation the outline leaves weak are
aligned (:func:`orientation_sensitivity` below :data:`WEAK_SENSITIVITY_PX`: small markers
near head-on, where it matters most); ``refinement="pattern"`` aligns every quad.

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
from vision_artic.errors import VisionArticError
from vision_artic.geometry import cross, quad_side_lengths

#: Markers of fewer pixels a cell than this (shortest side over the modules across) are
#: left to the outline fit: there the alignment loses position.
MIN_CELL_PX = 3.0
#: Larger markers are aligned in their crop shrunk to this many pixels a cell (area
#: averaging), which bounds the cost (it grows with the crop's pixels).
WORK_CELL_PX = 6.0
#: Template pixels per module (finer than the image's cells, so the template's blur
#: can be shaped as the image's).
TEMPLATE_MODULE_PX = 6
#: The image blurs (Gaussian sigma, pixels of the crop: undistorted and, for large
#: markers, shrunk) the template is tried with: the one
#: that correlates best with the aligned crop is kept (defocus, motion and the codec
#: all add to it).
BLUR_SIGMAS_PX = (0.45, 0.65, 0.9, 1.25, 1.75)
#: White modules around the black square in the template (printed markers have at
#: least one, the usual quiet zone) ...
QUIET_MODULES = 1
#: ... of which this many modules next to the black square are compared: prints trim
#: the quiet zone, and beyond it lies whatever the marker is stuck on.
QUIET_COMPARED = 0.5
#: ECC's iterations and its stopping increment of the correlation coefficient (from the
#: outline fit's corners it converges in two or three).
CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 10, 1e-4)
#: The alignment is kept when its correlation coefficient reaches this (a partly hidden
#: marker, a reflection or a wrong template give less) ...
MIN_CORRELATION = 0.85
#: ... and it moves no corner further than this fraction of a cell from the outline
#: fit's (they agree to about 0.1 px where both are right).
MAX_SHIFT_CELLS = 0.25
#: Markers seen so obliquely that the homography stretches the template more than this
#: many times more along one direction than the other (its Jacobian's condition number
#: at the centre) are left to the outline fit: one blur kernel cannot stand for the
#: template there.
MAX_STRETCH_RATIO = 3.0
#: Image pixels kept around the quad in the crop beyond the template's quiet zone (and
#: the cells' spread of sizes). The crop must hold all the template covers: ECC reads
#: what lies outside its input as black.
CROP_PAD_PX = 4
#: Spacing of the grid the lens distortion is computed on for a crop, pixels.
_MAP_STEP_PX = 6


#: Under ``refinement="auto"`` (the default) a quad is aligned only where the outline's
#: four corners leave its orientation weak: where its :func:`orientation_sensitivity`
#: (corner displacement per radian of tilt) is below this many pixels: below it the
#: outline fit's orientation error per frame exceeds the half degree that near-head-on
#: views need (e.g. a 6 cm marker at 1.8 m, 720p, within about 13 degrees of head-on).
WEAK_SENSITIVITY_PX = 3.5


def orientation_sensitivity(quads: np.ndarray, camera_matrix: np.ndarray) -> np.ndarray:
    """How well four corners fix each marker's tilt: pixels of corner displacement per
    radian of tilt, ``s/2 * hypot(sin(theta), s / (2 f))``.

    ``s`` is the quad's mean side (pixels), ``theta`` the angle between the marker's
    normal and its line of sight and ``f`` the focal length (pixels). Tilting a marker
    moves its corners by foreshortening, ``s/2 sin(theta)`` per radian, and, seen
    head-on where that vanishes, by perspective: ``s/2`` times the marker's half side
    over its distance, ``s / (2 f)``. The orientation's noise is about the corners'
    noise over this. The normal is the quad's vanishing line (through the vanishing
    points of its two pairs of opposite sides, in normalised coordinates), the line of
    sight the ray through its diagonals' crossing: no pose is solved.

    Parameters
    ----------
    quads : ndarray of shape (n, 4, 2)
        Quads in ideal (undistorted) pixels.
    camera_matrix : ndarray of shape (3, 3)
        The pinhole matrix K those pixels are of.

    Returns
    -------
    ndarray of shape (n,), pixels per radian (0 for a degenerate quad).
    """
    quads = np.asarray(quads, dtype=np.float64).reshape(-1, 4, 2)
    K = np.asarray(camera_matrix, dtype=np.float64)
    side = quad_side_lengths(quads).mean(axis=1)
    # normalised coordinates (K is upper triangular: no inverse needed), homogeneous
    r = np.ones((len(quads), 4, 3))
    r[..., 1] = (quads[..., 1] - K[1, 2]) / K[1, 1]
    r[..., 0] = (quads[..., 0] - K[0, 2] - K[0, 1] * r[..., 1]) / K[0, 0]
    # homogeneous lines: the sides 01, 32, 12, 03 and the diagonals 02, 13; then their
    # crossings: the two vanishing points and the centre (normalised coordinates, of
    # order 1, so the products need no rescaling)
    lines = cross(r[:, [0, 3, 1, 0, 0, 1]], r[:, [1, 2, 2, 3, 2, 3]])
    points = cross(lines[:, [0, 2, 4]], lines[:, [1, 3, 5]])
    normal, centre = cross(points[:, 0], points[:, 1]), points[:, 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        cos2 = np.square((normal * centre).sum(axis=1)) / (
            np.square(normal).sum(axis=1) * np.square(centre).sum(axis=1))
        out = side / 2.0 * np.sqrt(np.clip(1.0 - cos2, 0.0, 1.0)
                                   + np.square(side / (2.0 * K[0, 0])))
    return np.where(np.isfinite(out) & (side > 0), out, 0.0)


@lru_cache(maxsize=2048)
def marker_template(dictionary: str, marker_id: int, module_px: int = TEMPLATE_MODULE_PX,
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
    if not 0 <= int(marker_id) < len(d.bytesList):
        raise VisionArticError(f"marker id {marker_id} is not in {dictionary} "
                               f"(0..{len(d.bytesList) - 1})")
    if not 0 <= QUIET_COMPARED <= quiet_modules:
        raise VisionArticError(f"QUIET_COMPARED must be in [0, {quiet_modules}], "
                               f"got {QUIET_COMPARED}")
    modules = int(d.markerSize) + 2
    img = cv2.aruco.generateImageMarker(d, int(marker_id), modules * module_px, borderBits=1)
    q = quiet_modules * module_px
    img = cv2.copyMakeBorder(img, q, q, q, q, cv2.BORDER_CONSTANT, value=255)
    s = img.shape[0]
    # compared: the black square grown by QUIET_COMPARED modules, without the quiet
    # zone's corner squares
    grow = int(round(QUIET_COMPARED * module_px))
    mask = np.zeros((s, s), np.uint8)
    a, b = q - grow, s - q + grow
    mask[a:b, a:b] = 255
    for r in (slice(a, q), slice(s - q, b)):
        for c in (slice(a, q), slice(s - q, b)):
            mask[r, c] = 0
    lo, hi = q - 0.5, s - q - 0.5  # pixel edges of the black square
    corners = np.array([[lo, lo], [hi, lo], [hi, hi], [lo, hi]])
    tpl = img.astype(np.float32)
    for arr in (tpl, mask, corners):  # shared by every caller (cached)
        arr.setflags(write=False)
    return tpl, mask, corners


def _crop(gray: np.ndarray, quad: np.ndarray, intrinsics: CameraIntrinsics | None,
          pad: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The image around ``quad`` (4, 2) (undistorted pixels when the camera has
    distortion), ``pad`` pixels on every side.

    Returns
    -------
    crop : ndarray of shape (h, w), float32
    valid : ndarray of shape (h, w), uint8
        255 where the crop holds the image (0 past the image's border).
    origin : ndarray of shape (2,)
        The crop's top-left pixel in the (undistorted) image's pixels.
    """
    lo = np.floor(quad.min(axis=0) - pad)
    hi = np.ceil(quad.max(axis=0) + pad)
    if intrinsics is None or not intrinsics.has_distortion:
        lo = np.maximum(lo, 0)
        hi = np.minimum(hi, [gray.shape[1] - 1, gray.shape[0] - 1])
        x0, y0, x1, y1 = (int(v) for v in (*lo, *hi))
        crop = gray[y0:y1 + 1, x0:x1 + 1].astype(np.float32)
        return crop, np.full(crop.shape, 255, np.uint8), lo
    w, h = (int(v) for v in hi - lo + 1)
    # the distortion on a coarse grid, linearly interpolated to every pixel: a smooth
    # map over a few pixels (interpolation errors below a thousandth of a pixel), at a
    # fraction of distorting every pixel. Interpolated here, exactly: cv2.remap rounds
    # positions to 1/32 px.
    nx, ny = max(2, -(-w // _MAP_STEP_PX) + 1), max(2, -(-h // _MAP_STEP_PX) + 1)
    gx, gy = np.linspace(lo[0], hi[0], nx), np.linspace(lo[1], hi[1], ny)
    coarse = intrinsics.distort_points(np.stack(np.meshgrid(gx, gy), axis=-1))
    src = _interpolate_rows(_interpolate_rows(coarse, h), w, axis=1).astype(np.float32)
    crop = cv2.remap(gray, src[..., 0], src[..., 1], cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)
    inside = ((src[..., 0] >= 0) & (src[..., 0] <= gray.shape[1] - 1)
              & (src[..., 1] >= 0) & (src[..., 1] <= gray.shape[0] - 1))
    return crop.astype(np.float32), np.where(inside, 255, 0).astype(np.uint8), lo


def _interpolate_rows(a: np.ndarray, n: int, axis: int = 0) -> np.ndarray:
    """``a`` resampled to ``n`` evenly spaced positions along ``axis`` (linear; the
    first and last positions coincide with ``a``'s)."""
    a = np.moveaxis(a, axis, 0)
    m = len(a)
    t = np.arange(n) * (m - 1) / max(n - 1, 1)
    i = np.minimum(t.astype(int), m - 2)
    f = (t - i).reshape((-1,) + (1,) * (a.ndim - 1))
    return np.moveaxis(a[i] * (1.0 - f) + a[i + 1] * f, 0, axis)


def _blur_kernels(H: np.ndarray, at: np.ndarray, sigmas: tuple[float, ...]
                  ) -> list[np.ndarray] | None:
    """Gaussian kernels that blur the template as an isotropic blur of each of
    ``sigmas`` image pixels does, mapped through the homography ``H`` (template ->
    image pixels) at template point ``at``: covariance sigma^2 J^-1 J^-T, J the
    homography's Jacobian there. None where that stretch is degenerate or more uneven
    than :data:`MAX_STRETCH_RATIO` (one kernel cannot stand for the whole template)."""
    u = H @ np.array([at[0], at[1], 1.0])
    J = (H[:2, :2] - np.outer(u[:2] / u[2], H[2, :2])) / u[2]
    if not np.all(np.isfinite(J)) or np.linalg.cond(J) > MAX_STRETCH_RATIO:
        return None
    Ji = np.linalg.inv(J)
    cov = Ji @ Ji.T  # per unit sigma
    spread = np.sqrt(np.linalg.eigvalsh(cov).max())  # template px per unit sigma, at most
    rad = int(np.ceil(3.0 * max(sigmas) * spread))
    y, x = np.mgrid[-rad:rad + 1, -rad:rad + 1]
    P = np.linalg.inv(cov)
    q = P[0, 0] * x * x + 2.0 * P[0, 1] * x * y + P[1, 1] * y * y
    out = []
    for sigma in sigmas:
        r = int(np.ceil(3.0 * sigma * spread))
        k = np.exp(-0.5 / sigma**2 * q[rad - r:rad + r + 1, rad - r:rad + r + 1])
        out.append((k / k.sum()).astype(np.float32))
    return out


def _align(tpl: np.ndarray, mask: np.ndarray, tc: np.ndarray, crop: np.ndarray,
           valid: np.ndarray, quad: np.ndarray) -> np.ndarray | None:
    """The black square's corners (4, 2) in crop pixels after aligning the template to
    the crop (``valid``: 255 where it holds the image) from ``quad`` (4, 2, crop
    pixels), or None where the alignment fails.

    The template is blurred as the image is (:data:`BLUR_SIGMAS_PX`, the one that
    correlates best, through the homography's local stretch, so that it is isotropic
    in the image): a sharp template against a blurred image, compared over a window
    that is not symmetric about every edge, shrank the fitted square by parts per
    thousand and, on oblique views, tilted it.
    """
    H = cv2.getPerspectiveTransform(tc.astype(np.float32), quad.astype(np.float32))
    at = tc.mean(axis=0)
    pick = len(BLUR_SIGMAS_PX) // 2  # first guess: the middle blur
    rho = -1.0
    for step in range(2):
        kernels = _blur_kernels(H, at, BLUR_SIGMAS_PX)
        if kernels is None:
            return None
        blurred = cv2.filter2D(tpl, -1, kernels[pick], borderType=cv2.BORDER_REPLICATE)
        try:
            # where the template reaches past the image (or the crop), nothing is
            # compared (ECC would read black there)
            rho, H = cv2.findTransformECCWithMask(blurred, crop, mask, valid,
                                                  H.astype(np.float32),
                                                  cv2.MOTION_HOMOGRAPHY, CRITERIA, 1)
        except cv2.error:  # ECC did not converge (flat or lost crop)
            return None
        if step == 1:
            break
        # the blur that correlates best with the aligned crop
        size = tpl.shape[::-1]
        warped = cv2.warpPerspective(crop, H, size,
                                     flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
        seen = np.where((mask > 0) & (cv2.warpPerspective(
            valid, H, size, flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP) > 0),
            255, 0).astype(np.uint8)
        scores = [cv2.computeECC(cv2.filter2D(tpl, -1, k, borderType=cv2.BORDER_REPLICATE),
                                 warped, seen) for k in kernels]
        if int(np.argmax(scores)) == pick:
            break
        pick = int(np.argmax(scores))
    if not rho >= MIN_CORRELATION:
        return None
    return cv2.perspectiveTransform(tc[None], H.astype(np.float64))[0]


def refine_corners_dense(gray: np.ndarray, corners: np.ndarray, ids: np.ndarray,
                         dictionary: str, intrinsics: CameraIntrinsics | None = None
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Refine the shape of each marker quad by aligning its template to the image.

    Parameters
    ----------
    gray : ndarray of shape (h, w), uint8
        Grey image.
    corners : ndarray of shape (n, 4, 2)
        Quads in pixels, OpenCV's order, from the outline fit (where the alignment
        starts).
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
        :data:`MIN_CORRELATION`, :data:`MAX_SHIFT_CELLS`, :data:`MIN_CELL_PX`,
        :data:`MAX_STRETCH_RATIO`; an id not in the dictionary) is returned as given.
    refined : ndarray of shape (n,), bool
        Which quads were refined.
    """
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    out = corners.copy()
    refined = np.zeros(len(corners), dtype=bool)
    if len(corners) == 0:
        return out, refined
    d = get_dictionary(dictionary)
    modules, n_ids = int(d.markerSize) + 2, len(d.bytesList)
    distorted = intrinsics is not None and intrinsics.has_distortion
    quads = intrinsics.undistort_points(corners) if distorted else corners
    cell = quad_side_lengths(quads) / modules
    for k, (quad, marker_id) in enumerate(zip(quads, np.asarray(ids).reshape(-1),
                                              strict=True)):
        if (not np.all(np.isfinite(quad)) or cell[k].min() < MIN_CELL_PX
                or not 0 <= int(marker_id) < n_ids):
            continue
        tpl, mask, tc = marker_template(dictionary, int(marker_id), TEMPLATE_MODULE_PX)
        crop, valid, origin = _crop(gray, quad, intrinsics,
                                    QUIET_MODULES * 1.5 * cell[k].max() + CROP_PAD_PX)
        # a large marker's crop is shrunk to WORK_CELL_PX a cell (area averaging: no
        # aliasing; the blur search absorbs the averaging), bounding the cost, which
        # grows with the crop's pixels
        scale = np.ones(2)
        if cell[k].mean() > WORK_CELL_PX:
            h, w = crop.shape
            size = (max(8, round(w * WORK_CELL_PX / cell[k].mean())),
                    max(8, round(h * WORK_CELL_PX / cell[k].mean())))
            crop = cv2.resize(crop, size, interpolation=cv2.INTER_AREA)
            valid = cv2.resize(valid, size, interpolation=cv2.INTER_NEAREST)
            scale = np.array([size[0] / w, size[1] / h])
        # pixel centres: crop pixel i + 0.5 is image pixel (i + 0.5) / scale
        shape = _align(tpl, mask, tc, crop, valid, (quad - origin + 0.5) * scale - 0.5)
        if shape is None:
            continue
        new = (shape + 0.5) / scale - 0.5 + origin
        if np.max(np.linalg.norm(new - quad, axis=1)) > MAX_SHIFT_CELLS * cell[k].mean():
            continue
        out[k] = intrinsics.distort_points(new) if distorted else new
        refined[k] = True
    return out, refined
