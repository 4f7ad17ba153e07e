"""Fiducial marker detection: ``cv2.aruco.ArucoDetector`` plus an unbiased corner refinement.

OpenCV's corners (refinement NONE, SUBPIX, CONTOUR) sit 0.2-0.8 px inside the true
edge of the black square, so a marker's distance reads about 1% too far at 1 m and
2.5% at 2 m; APRILTAG refinement is offset by +0.5 px in x and y and about 5x slower
(53 against 10 ms per 720p frame), all measured with OpenCV 5.1.
:func:`detect_markers` therefore refines every detected quad with an edge-line fit
(``refinement="edge"``, and the first step of ``"auto"``, the default, and of
``"pattern"``): along each side it samples the image on short normals (bilinear,
``cv2.remap``), locates the black-to-white step as the centroid of the positive
intensity gradient, fits a straight line to those edge points (in the undistorted image
when the camera has distortion, pinhole or fisheye: there the sides are straight) and
intersects adjacent lines; a quad whose corners moved more than a pixel is fitted
once more from where they went (the normals' window is placed about the start: the
half-resolution pass's quads and motion-blurred ones start 1-5 px off). With
``"pattern"``, quads of 3 px a cell and more are then
refined by aligning the marker's whole pattern to the image from there
(:func:`~vision_artic.tracking.align.refine_corners_dense`): its many inner edges fix
the quad's shape, which carries a head-on marker's tilt, better than four corners. With
``"auto"`` only the quads whose orientation the outline leaves weak
(:func:`weak_orientation`, or whose hint was weak) are aligned.

In a video the first pass thresholds with a window of 3 px on the image and one of 11 px
on the image at half resolution (:data:`COARSE_WINDOW_PX`, about the full image's 23 px
window at a quarter of its cost); still images get 3 and 23 px on the image, which read
small blurred markers (about 20 px a side) that the half resolution cannot. No marker
OpenCV's default ``ArucoDetector`` finds is lost: markers the first pass misses are
looked for again with OpenCV's defaults (then with windows of 5 and 25 px, then OpenCV's
defaults on the crop enlarged :data:`CROP_UPSCALE` times) in small crops around the
pass's rejected candidates and around the quads where markers were seen last (the
"hints"), and the "thorough" profile also runs OpenCV's defaults over the whole image.

The detector is built from a :class:`~vision_artic.tracking.config.DetectorConfig` by
:func:`make_detector`.

Pixel convention: OpenCV's, the centre of pixel (0, 0) is at (0, 0).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import cv2
import numpy as np

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.dictionaries import DEFAULT_DICTIONARY, get_dictionary
from vision_artic.errors import VisionArticError
from vision_artic.geometry import quad_side_lengths
from vision_artic.tracking.align import (
    WEAK_SENSITIVITY_PX,
    orientation_sensitivity,
    refine_corners_dense,
)
from vision_artic.tracking.config import DetectorConfig

log = logging.getLogger(__name__)

#: OpenCV's refinement method for each of :data:`~vision_artic.tracking.config.REFINEMENTS`
#: ("auto", "pattern" and "edge" run OpenCV without refinement, then ours).
_CV_REFINEMENT = {
    "auto": cv2.aruco.CORNER_REFINE_NONE,
    "pattern": cv2.aruco.CORNER_REFINE_NONE,
    "edge": cv2.aruco.CORNER_REFINE_NONE,
    "none": cv2.aruco.CORNER_REFINE_NONE,
    "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
    "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
    "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
}


@dataclass
class Detections:
    """Markers found in one image.

    Attributes
    ----------
    ids : ndarray of shape (n,), int64
        Marker ids.
    corners : ndarray of shape (n, 4, 2), float64
        Image corners in pixels (OpenCV's convention, pixel centres at integers), in
        OpenCV's detection order: the marker's top-left, top-right, bottom-right,
        bottom-left as printed.
    confidence : ndarray of shape (n,), float64
        OpenCV's detection confidence in [0, 1] (1: every bit cell read cleanly).
    """

    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    corners: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 2)))
    confidence: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __len__(self) -> int:
        return len(self.ids)

    def select(self, mask: np.ndarray) -> Detections:
        """The detections where ``mask`` (bool (n,) or indices) holds."""
        return Detections(self.ids[mask], self.corners[mask], self.confidence[mask])


@dataclass
class MarkerDetector:
    """An ``ArucoDetector`` set up for one dictionary, with our corner refinement.

    Build it with :func:`make_detector`; use it with :func:`detect_markers`.

    Attributes
    ----------
    dictionary_name : str
    dictionary : cv2.aruco.Dictionary
    aruco : cv2.aruco.ArucoDetector
    config : DetectorConfig
        The settings it was built from (its ``refinement`` and ``min_confidence`` apply
        in :func:`detect_markers`).
    allowed_ids : frozenset of int or None
        When set, other ids are never reported.
    intrinsics : CameraIntrinsics or None
        When given and distorted, edge lines are fitted in the undistorted image.
    second : cv2.aruco.ArucoDetector or None
        The "thorough" profile's more sensitive pass: it only adds markers the first
        pass did not find (the first pass's quads are the more accurate ones).
    default : cv2.aruco.ArucoDetector or None
        OpenCV's default parameters (with the profile's refinement and bit error rate):
        run in crops around the first pass's rejected candidates and the hints, and in
        the "thorough" profile over the whole image; None when the caller passed its
        own ``parameters`` (then only those run).
    wide : cv2.aruco.ArucoDetector or None
        Adaptive-threshold windows 5 and 25 px, tried in a crop where ``default`` finds
        nothing new: it reads markers OpenCV's windows do not (one seen at 60 degrees,
        35 degrees off a fisheye lens's axis, in the tests).
    coarse : cv2.aruco.ArucoDetector or None
        For videos, the first pass's large window (:data:`COARSE_WINDOW_PX`), run on the
        image at half resolution (``aruco`` then keeps only the 3 px window); None for
        still images and when the caller passed its own ``parameters``.
    """

    dictionary_name: str
    dictionary: cv2.aruco.Dictionary
    aruco: cv2.aruco.ArucoDetector
    config: DetectorConfig = field(default_factory=DetectorConfig)
    allowed_ids: frozenset[int] | None = None
    intrinsics: CameraIntrinsics | None = None
    second: cv2.aruco.ArucoDetector | None = None
    default: cv2.aruco.ArucoDetector | None = None
    wide: cv2.aruco.ArucoDetector | None = None
    coarse: cv2.aruco.ArucoDetector | None = None

    @property
    def n_ids(self) -> int:
        """Number of markers in the dictionary (valid ids are 0 .. n_ids - 1)."""
        return int(self.dictionary.bytesList.shape[0])

    @property
    def modules(self) -> int:
        """Cells across a marker, border included (markerSize + 2)."""
        return int(self.dictionary.markerSize) + 2


def aruco_parameters(config: DetectorConfig, profile: str = "fast",
                     ) -> cv2.aruco.DetectorParameters:
    """The ``DetectorParameters`` of ``config`` for one of the profiles "fast" or "thorough".

    "fast" (video): two adaptive-threshold windows, 3 and 23 px, OpenCV's smallest and
    largest (its defaults: 3, 13, 23), at about half the detection time of the three;
    the 3 px window keeps markers that touch at their corners apart. For a video,
    :func:`make_detector` runs the 23 px window as one of :data:`COARSE_WINDOW_PX` on
    the image at half resolution instead. No pair of windows finds all that OpenCV's
    three do (5 and 25 px missed 60 of 347 markers of a rendered chessboard
    layout, 42 of 869 markers of 10-16 px, 5 of 778 on a real sheet video): what the
    pass misses :func:`detect_markers` looks for again with OpenCV's defaults in small
    crops.

    "thorough" (still images, where time does not matter): adaptive-threshold windows 3
    to 23 px in steps of 4, markers down to a perimeter of 0.5% of the image side, 8 px
    per cell when reading the bits with a 20% margin. On the three AprilTag photos of the
    test data (47 reference tags, down to 10 px a side) OpenCV's defaults find 36, "fast"
    35, "thorough" 41.
    """
    p = cv2.aruco.DetectorParameters()
    p.cornerRefinementMethod = _CV_REFINEMENT[config.refinement]
    if profile == "fast":
        p.adaptiveThreshWinSizeMin = 3
        p.adaptiveThreshWinSizeMax = 23
        p.adaptiveThreshWinSizeStep = 20
        p.minMarkerPerimeterRate = float(config.min_marker_perimeter_rate)
    else:
        p.adaptiveThreshWinSizeMin = 3
        p.adaptiveThreshWinSizeMax = 23
        p.adaptiveThreshWinSizeStep = 4
        p.minMarkerPerimeterRate = min(0.005, float(config.min_marker_perimeter_rate))
        p.perspectiveRemovePixelPerCell = 8
        p.perspectiveRemoveIgnoredMarginPerCell = 0.2
    if config.max_bit_error is not None:
        p.errorCorrectionRate = float(config.max_bit_error)
    return p


def make_detector(dictionary: str = DEFAULT_DICTIONARY, config: DetectorConfig | None = None,
                  *, kind: str = "video", allowed_ids: set[int] | frozenset[int] | None = None,
                  intrinsics: CameraIntrinsics | None = None,
                  parameters: cv2.aruco.DetectorParameters | None = None) -> MarkerDetector:
    """The :class:`MarkerDetector` of ``config`` for the dictionary called ``dictionary``.

    Parameters
    ----------
    dictionary : str
        OpenCV dictionary name.
    config : DetectorConfig or None
        Refinement, thresholds and profile (None: the defaults); validated here.
    kind : str
        The frame source, "video" or "images": picks the profile when ``config.profile``
        is "auto".
    allowed_ids : set of int or None
        Only these ids are reported.
    intrinsics : CameraIntrinsics or None
        The camera (pixels): with distortion, the edge lines are fitted in the
        undistorted image.
    parameters : cv2.aruco.DetectorParameters or None
        Replaces :func:`aruco_parameters` and the profile entirely (the plain OpenCV
        baseline passes ``cv2.aruco.DetectorParameters()``).
    """
    config = DetectorConfig() if config is None else config
    config.validate()
    d = get_dictionary(dictionary)
    second = default = wide = coarse = None
    if parameters is None:
        parameters = aruco_parameters(config, "fast")
        if config.profile_for(kind) == "thorough":
            second = cv2.aruco.ArucoDetector(d, aruco_parameters(config, "thorough"))
        p = cv2.aruco.DetectorParameters()
        p.cornerRefinementMethod = parameters.cornerRefinementMethod
        p.errorCorrectionRate = parameters.errorCorrectionRate
        default = cv2.aruco.ArucoDetector(d, p)
        p = aruco_parameters(config, "fast")
        p.adaptiveThreshWinSizeMin, p.adaptiveThreshWinSizeMax = 5, 25
        wide = cv2.aruco.ArucoDetector(d, p)
        if kind == "video":
            p = aruco_parameters(config, "fast")
            p.adaptiveThreshWinSizeMin = p.adaptiveThreshWinSizeMax = COARSE_WINDOW_PX
            coarse = cv2.aruco.ArucoDetector(d, p)
            parameters.adaptiveThreshWinSizeMax = parameters.adaptiveThreshWinSizeMin
    allowed = None if allowed_ids is None else frozenset(int(i) for i in allowed_ids)
    return MarkerDetector(dictionary, d, cv2.aruco.ArucoDetector(d, parameters), config,
                          allowed, intrinsics, second, default, wide, coarse)


#: The first pass's large adaptive-threshold window in a video, pixels of the image at
#: half resolution (about OpenCV's 23 px on the full image). With the 3 px window on the
#: full image it found all but 1 of 515 markers that 3 and 23 px on the full image find
#: (every 3rd to 6th frame of the shipped videos and of 720p and 1080p renders of six
#: markers), in 60-90% of their CPU time at 720p (1.4-3.0 against 2.0-3.5 ms) and 56% at
#: 1080p (5.7 against 10.2 ms; one thread, OpenCV 5.1). It misses markers of about 20 px
#: a side in blurred still photos (two of the real Duckietown image's five).
COARSE_WINDOW_PX = 11


def _to_gray(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if image.ndim == 3 and image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2GRAY)
    if image.ndim == 3 and image.shape[2] == 1:
        return image[:, :, 0]
    raise VisionArticError(f"image must be grey or BGR, got shape {image.shape}")


def detect_markers(image_bgr: np.ndarray, detector: MarkerDetector,
                   hints: np.ndarray | None = None, search_rejected: bool = True,
                   ) -> Detections:
    """Detect markers in one image.

    Parameters
    ----------
    image_bgr : ndarray of shape (h, w, 3) or (h, w), uint8
        BGR or grey image.
    detector : MarkerDetector
        From :func:`make_detector`.
    hints : ndarray of shape (k, 4, 2) or None
        Quads (pixels) where markers are expected, e.g. where each track was last seen:
        where the first pass finds none, OpenCV's defaults look again in a crop. Under
        ``refinement="auto"`` a quad whose centre is within half its mean side of a
        weak hint's (:func:`weak_orientation`) is aligned as well.
    search_rejected : bool
        Also look again around the first pass's rejected candidates (about 0.8 ms per
        720p frame of the shipped videos, 15% of the detection time: video frames with
        hints do without).

    Returns
    -------
    Detections
        Sorted by id (an id printed several times is reported each time); dropped: ids
        outside ``allowed_ids``, below ``min_confidence``, and quads of less than
        :data:`MIN_CELL_PX` pixels per cell (too small to have been read: specks).
        Corners refined by ``detector.config.refinement``.
    """
    gray = _to_gray(image_bgr)
    corners, ids, conf, rejected = detector.aruco.detectMarkersWithConfidence(gray)
    found = _as_arrays(corners, ids, conf)
    rejected = np.asarray(rejected, np.float64).reshape(-1, 4, 2)
    if detector.coarse is not None:
        more, more_rejected = _half_resolution_pass(gray, detector.coarse)
        found = _union(found, more)
        rejected = np.concatenate([rejected, more_rejected])
    if detector.default is not None:
        # the first pass's smallest marker side, pixels
        min_side = detector.aruco.getDetectorParameters().minMarkerPerimeterRate * max(
            gray.shape) / 4.0
        seeds = rejected if search_rejected else np.zeros((0, 4, 2))
        if hints is not None:
            seeds = np.concatenate([seeds, np.asarray(hints, np.float64).reshape(-1, 4, 2)])
        seeds = seeds[_sides(seeds) >= min_side]
        found = _rescue_in_crops(gray, ((detector.default, 1), (detector.wide, 1),
                                        (detector.default, CROP_UPSCALE)), seeds, found,
                                 min_side, UPSCALE_MAX_CELL_PX * detector.modules)
    if detector.second is not None:
        if detector.default is not None:
            found = _union(found, _as_arrays(
                *detector.default.detectMarkersWithConfidence(gray)[:3]))
        found = _union(found, _as_arrays(*detector.second.detectMarkersWithConfidence(gray)[:3]))
    c, ids, conf = found
    if len(ids) == 0:
        return Detections()
    keep = (ids >= 0) & (ids < detector.n_ids) & (conf >= detector.config.min_confidence)
    keep &= _sides(c) >= MIN_CELL_PX * detector.modules
    if detector.allowed_ids is not None:
        keep &= np.isin(ids, np.fromiter(detector.allowed_ids, np.int64, len(detector.allowed_ids)))
    ids, c, conf = ids[keep], c[keep], conf[keep]
    # the same id may appear several times (several printed copies): all are reported
    order = np.lexsort((c[:, 0, 1], c[:, 0, 0], ids))
    ids, c, conf = ids[order], c[order], conf[order]
    if detector.config.refinement in ("auto", "pattern", "edge") and len(ids):
        c = refine_corners_edge(gray, c, detector.modules, detector.intrinsics)
    if detector.config.refinement == "pattern" and len(ids):
        c = refine_corners_dense(gray, c, ids, detector.dictionary_name, detector.intrinsics)[0]
    if detector.config.refinement == "auto" and len(ids) and detector.intrinsics is not None:
        weak = _weak_or_near_weak_hint(c, hints, detector.intrinsics)
        if weak.any():
            c = c.copy()
            c[weak] = refine_corners_dense(gray, c[weak], ids[weak], detector.dictionary_name,
                                           detector.intrinsics)[0]
    return Detections(ids, c, conf)


def _weak_or_near_weak_hint(corners: np.ndarray, hints: np.ndarray | None,
                            intrinsics: CameraIntrinsics) -> np.ndarray:
    """Which quads (n, 4, 2) are weak (:func:`weak_orientation`) or have a weak hint quad
    (k, 4, 2) whose centre lies within half their mean side of theirs: near head-on a
    noisy outline now and then reads as tilted, and so as well determined, exactly when
    it is worst, so a quad is also aligned where the quad its track had last (aligned
    then) was weak. Quads and hints are judged in one call (its cost is mostly fixed).
    Returns (n,) bool."""
    n = len(corners)
    hints = np.zeros((0, 4, 2)) if hints is None else np.asarray(hints, np.float64)
    hints = hints.reshape(-1, 4, 2)
    weak = weak_orientation(np.concatenate([corners, hints]), intrinsics)
    # near a weak hint: not new to it (the test the detection passes' union uses)
    return weak[:n] | ~_new(corners, hints[weak[n:]])


def weak_orientation(corners: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Which quads (n, 4, 2; image pixels) leave their marker's orientation weak: an
    :func:`~vision_artic.tracking.align.orientation_sensitivity` below
    :data:`~vision_artic.tracking.align.WEAK_SENSITIVITY_PX` (near head-on and small,
    e.g. a 6 cm marker at 1.8 m within about 13 degrees of head-on at 720p). Returns (n,)
    bool."""
    quads = np.asarray(corners, np.float64).reshape(-1, 4, 2)
    if intrinsics.has_distortion:
        quads = intrinsics.undistort_points(quads)
    g = orientation_sensitivity(quads, intrinsics.camera_matrix)
    # 0: degenerate, or no undistorted pixel (a fisheye ray 90 degrees off): not judged
    return (g > 0) & (g < WEAK_SENSITIVITY_PX)


#: Smallest marker reported, pixels per cell along its mean side (border included). The
#: thorough profile's small perimeter rate lets specks of 1-4 px decode (as id 0 on the
#: real sheet video of the test data); the smallest real tag OpenCV's defaults read in the
#: test data has 1.34 px per cell.
MIN_CELL_PX = 1.25

#: The factor a crop around a seed quad is enlarged by (bicubic) for OpenCV's defaults
#: once they and the wide windows read nothing in it as it is. OpenCV does not decode
#: markers of about 1.2-2 px per cell (10-18 px sides: a 6 cm tag at 3 m, or at 1.5 m
#: seen 65-73 degrees off its line of sight) that AprilTag 3 reads; in the enlarged crop
#: it reads all 20 such markers missed in the rendered tracking scenes (bilinear: 13 of
#: 15 tried, x3 bilinear: 11 of 15).
CROP_UPSCALE = 2
#: The enlarged crop is tried only for quads whose shortest side has at most this many
#: pixels a cell (the markers it reads had 1.2-2 across their foreshortened side; a larger
#: lost marker, hidden or out of view, would pay for it in every frame it stays a hint).
UPSCALE_MAX_CELL_PX = 2.5

#: Corners (n, 4, 2) float64 pixels, ids (n,) int64, confidences (n,) float64.
_Found = tuple[np.ndarray, np.ndarray, np.ndarray]


def _as_arrays(corners, ids, conf) -> _Found:
    """OpenCV's detection output as arrays (:data:`_Found`)."""
    ids = np.asarray(ids if ids is not None else [], dtype=np.int64).reshape(-1)
    c = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    conf = np.asarray(conf if conf is not None else [], dtype=np.float64).reshape(-1)
    return c, ids, conf


def _half_resolution_pass(gray: np.ndarray, detector: cv2.aruco.ArucoDetector,
                          ) -> tuple[_Found, np.ndarray]:
    """What ``detector`` finds on ``gray`` at half resolution (2x2 pixel means), and its
    rejected candidates (k, 4, 2), in pixels of ``gray``."""
    h, w = gray.shape[0] // 2, gray.shape[1] // 2
    small = cv2.resize(gray[:2 * h, :2 * w], (w, h), interpolation=cv2.INTER_AREA)
    corners, ids, conf, rejected = detector.detectMarkersWithConfidence(small)
    c, ids, conf = _as_arrays(corners, ids, conf)
    # the centre of pixel (i, j) of the small image is at (2i + 0.5, 2j + 0.5) in gray
    rejected = 2.0 * np.asarray(rejected, np.float64).reshape(-1, 4, 2) + 0.5
    return (2.0 * c + 0.5, ids, conf), rejected


def _sides(quads: np.ndarray) -> np.ndarray:
    """Mean side length (n,) of quads (n, 4, 2), pixels."""
    return quad_side_lengths(quads).sum(axis=1) * 0.25  # the mean, in fewer calls


def _new(quads: np.ndarray, found: np.ndarray) -> np.ndarray:
    """Bool (n,): quads whose centre is further than half their side from every found one."""
    if len(found) == 0 or len(quads) == 0:
        return np.ones(len(quads), bool)
    # (called several times a frame: plain sums and products, no np.linalg.norm / mean)
    diff = quads.sum(axis=1)[:, None] * 0.25 - found.sum(axis=1)[None] * 0.25
    d = np.sqrt((diff * diff).sum(axis=2))
    return d.min(axis=1) > 0.5 * _sides(quads)


def _union(found: _Found, more: _Found) -> _Found:
    """``found`` plus the markers of ``more`` that are not already in it."""
    new = _new(more[0], found[0])
    return tuple(np.concatenate([a, b[new]]) for a, b in zip(found, more, strict=True))


def _rescue_in_crops(gray: np.ndarray,
                     detectors: tuple[tuple[cv2.aruco.ArucoDetector | None, int], ...],
                     seeds: np.ndarray, found: _Found, min_side: float,
                     upscale_max_side: float = np.inf, pad_px: float = 12.0) -> _Found:
    """``found`` plus what ``detectors`` find in a crop around each seed quad not found yet.

    Parameters
    ----------
    gray : ndarray of shape (h, w), uint8
    detectors : tuple of (cv2.aruco.ArucoDetector or None, int)
        Each detector with the factor the crop is enlarged by for it (bicubic; 1: as
        is), tried in turn in each crop until one finds a new marker (None: skipped).
    seeds : ndarray of shape (k, 4, 2)
        Quads (pixels) that may hold a marker.
    found : _Found
        The markers found so far.
    min_side : float
        Markers found in a crop with a smaller mean side (pixels) are dropped: the
        crop's own minimum perimeter is relative to its size, not the image's.
    upscale_max_side : float
        Enlarged crops (factor above 1) only around seeds whose shortest side is at most
        this, pixels.
    pad_px : float
        The crop reaches half a side plus this (half OpenCV's largest adaptive-threshold
        window, pixels) beyond the quad, so that the thresholds inside it are those of
        the whole image. A crop costs about 0.1-0.5 ms per detector.
    """
    h, w = gray.shape
    lengths = quad_side_lengths(seeds)
    for quad, side, short in zip(seeds, lengths.mean(axis=1),
                                 lengths.min(axis=1, initial=np.inf), strict=True):
        if not _new(quad[None], found[0])[0]:  # found already, maybe in an earlier crop
            continue
        m = 0.5 * side + pad_px
        x0, y0 = np.maximum(np.floor(quad.min(axis=0) - m).astype(int), 0)
        x1, y1 = np.minimum(np.ceil(quad.max(axis=0) + m).astype(int), [w, h])
        if x1 - x0 < 8 or y1 - y0 < 8:
            continue
        crop = np.ascontiguousarray(gray[y0:y1, x0:x1])
        for detector, scale in detectors:
            if detector is None or (scale > 1 and short > upscale_max_side):
                continue
            image = crop if scale == 1 else cv2.resize(crop, None, fx=scale, fy=scale,
                                                       interpolation=cv2.INTER_CUBIC)
            c, ids, conf = _as_arrays(*detector.detectMarkersWithConfidence(image)[:3])
            # the centre of pixel j of the enlarged crop is at (j + 0.5) / scale - 0.5
            c = (c + 0.5) / scale - 0.5 + np.array([x0, y0], np.float64)
            big = _sides(c) >= min_side
            n = len(found[1])
            found = _union(found, (c[big], ids[big], conf[big]))
            if len(found[1]) > n:
                break
    return found


def refine_corners_edge(gray: np.ndarray, corners: np.ndarray, modules: int = 8,
                        intrinsics: CameraIntrinsics | None = None,
                        step_px: float = 0.25, margin_cells: float = 0.6,
                        margin_px: float = 0.0, noise_floor: float = 0.05,
                        half_window_cells: float = 0.5, refit_px: float = 1.0) -> np.ndarray:
    """Refine marker quads by fitting a line to each side's black-to-white edge.

    Parameters
    ----------
    gray : ndarray of shape (h, w), uint8
        Grey image.
    corners : ndarray of shape (n, 4, 2)
        Initial quads in pixels (any consistent winding).
    modules : int
        Cells across the marker, border included (the inner black border is one cell
        wide, which bounds how far inside the edge we may sample).
    intrinsics : CameraIntrinsics or None
        With distortion (either lens model), edge points are undistorted
        (:meth:`~CameraIntrinsics.undistort_points`) before the line fit and the corners
        distorted back (:meth:`~CameraIntrinsics.distort_points`), so that the sides
        are straight.
    step_px : float
        Sampling step along each normal, pixels.
    margin_cells, margin_px : float
        Edge samples keep this far (the larger of the two) from each corner.
    noise_floor : float
        Fraction of each profile's peak gradient subtracted before the centroid.
    half_window_cells : float
        Half-width of the centroid window about the edge, in cells.
    refit_px : float
        A quad whose fit moved a corner further than this (pixels) is fitted again from
        the corners found (once; ``inf``: never): the profiles' first window is placed
        about the start. On the shipped table's motion-blurred top (about 10 px a frame),
        whose quads start 1-5 px off, one fit leaves corners up to 1.4 px off, two at
        most 0.3 px (0.1 px median). In a 1-D model of the profile (a step blurred by
        1-1.5 px, cells of 4.5 px) the centroid's bias grows past a pixel of start error
        (0.04-0.06 px at 1 px for 1.5 px of blur). Half the shipped videos' quads start
        more than 1 px off.

    Returns
    -------
    ndarray of shape (n, 4, 2), float64
        Refined corners; a quad whose refinement fails or moves a corner further than
        0.9 cell (at least 2 px) keeps its input corners.
    """
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    n = len(corners)
    if n == 0:
        return corners.copy()
    distorted = intrinsics is not None and intrinsics.has_distortion
    p0 = corners
    p1 = corners[:, _NEXT]  # side k runs from corner k to corner k+1
    side = p1 - p0  # (n, 4, 2)
    length = np.linalg.norm(side, axis=2)  # (n, 4)
    if np.any(length < 3.0):
        bad = np.any(length < 3.0, axis=1)
        out = corners.copy()
        if np.any(~bad):
            out[~bad] = refine_corners_edge(gray, corners[~bad], modules, intrinsics, step_px,
                                            margin_cells, margin_px, noise_floor,
                                            half_window_cells, refit_px)
        return out
    u = side / length[..., None]
    normal = np.stack([u[..., 1], -u[..., 0]], axis=-1)
    centre = corners.mean(axis=1, keepdims=True)
    mid = 0.5 * (p0 + p1)
    outward = np.sign(np.sum((mid - centre) * normal, axis=2, keepdims=True))
    normal = normal * np.where(outward == 0, 1.0, outward)
    module = length.mean(axis=1) / modules  # (n,) pixels per cell
    # window along the normal: inside up to ~0.7 cell (the black border), outside a
    # bit further since OpenCV's corners sit inside the true edge
    w_in = np.clip(0.7 * module, 1.0, 4.0)
    w_out = w_in + 1.0
    n_off = int(np.ceil((w_in.max() + w_out.max()) / step_px)) + 1
    k = np.arange(n_off) * step_px  # offsets, shifted per marker below
    n_s = 24  # samples along each side
    t = (np.arange(n_s) + 0.5) / n_s
    # keep away from the corners, whose blurred images are rounded
    margin = np.clip(np.maximum(margin_cells * module[:, None], margin_px) / length, 0.05, 0.35)
    tt = margin[..., None] + (1.0 - 2.0 * margin[..., None]) * t  # (n, 4, n_s)
    base = p0[:, :, None, :] + tt[..., None] * side[:, :, None, :]  # (n, 4, n_s, 2)
    offs = -w_in[:, None] + k[None, :]  # (n, n_off)
    # the profiles in float32 (cv2.remap's map type; grey levels are exact in it)
    # (separate x and y maps: the same points, built faster than one (..., 2) map)
    base32 = base.astype(np.float32)
    along = (offs[:, None, :, None] * normal[:, :, None, :]).astype(np.float32)  # (n, 4, n_off, 2)
    map_x = (base32[..., 0, None] + along[:, :, None, :, 0]).reshape(-1, n_off)
    map_y = (base32[..., 1, None] + along[:, :, None, :, 1]).reshape(-1, n_off)
    prof = cv2.remap(gray, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    prof = prof.reshape(n, 4, n_s, n_off).astype(np.float32)
    gmid = (0.5 * (offs[:, 1:] + offs[:, :-1])).astype(np.float32)  # (n, n_off-1)
    gmid_col = gmid[:, None, :, None]  # for centroids as matrix products over offsets
    # the positive gradient between offsets k and k+1, within the window
    valid = (offs[:, 1:] <= w_out[:, None] + 1e-9).astype(np.float32)
    g = np.maximum(prof[..., 1:] - prof[..., :-1], 0.0) * valid[:, None, None, :]
    gsum = g.sum(axis=3)
    d_edge = (g @ gmid_col)[..., 0] / np.maximum(gsum, 1e-9)
    contrast = gsum  # white minus black along this normal
    # second pass: a window symmetric about the first estimate (a lopsided window
    # biases the centroid), with a small noise floor subtracted from the gradient
    # At most half a cell inwards: beyond the middle of the one-cell black border the
    # gradient of its inner edge (a white bit) would cut the tail and pull outwards.
    hw = np.clip(half_window_cells * module, 0.75, 4.0).astype(np.float32)[:, None, None, None]
    g_floor = np.maximum(g - np.float32(noise_floor) * g.max(axis=3, keepdims=True), 0.0)
    for _ in range(2):
        g2 = g_floor * (np.abs(gmid[:, None, None, :] - d_edge[..., None]) <= hw)
        d_edge = (g2 @ gmid_col)[..., 0] / np.maximum(g2.sum(axis=3), 1e-9)
    d_edge = d_edge.astype(np.float64)
    edge_pts = base + d_edge[..., None] * normal[:, :, None, :]
    out = corners.copy()
    und = intrinsics.undistort_points(edge_pts) if distorted else edge_pts
    # a fisheye edge point 90 degrees or more off the axis has no undistorted pixel (NaN)
    finite = np.all(np.isfinite(und), axis=-1)
    und = np.where(finite[..., None], und, 0.0)
    # per side: drop samples of low contrast (occluded or off the marker), fit a line
    # the median over the n_s (even) samples of each side, (n, 4)
    med_c = np.sort(contrast, axis=2)[..., n_s // 2 - 1:n_s // 2 + 1].mean(axis=2)
    good = (contrast > 0.25 * med_c[..., None]) & finite
    side_ok = (good.sum(axis=2) >= 4) & (med_c >= 8.0)
    lines = _fit_lines(und, good)  # (n, 4, 3)
    # corner k is where side k-1 (corner k-1 to k) meets side k (corner k to k+1)
    new = _intersect_lines(lines[:, _PREV], lines)  # (n, 4, 2)
    ok = np.all(side_ok, axis=1) & np.all(np.isfinite(new), axis=(1, 2))
    if distorted and np.any(ok):
        new[ok] = intrinsics.distort_points(new[ok])
    shift = np.linalg.norm(np.where(ok[:, None, None], new, corners) - corners, axis=2)
    # motion-blurred quads start up to ~0.8 cell off (measured on the shipped videos);
    # a move beyond a cell means the fit locked onto another edge
    max_shift = np.maximum(2.0, 0.9 * module)
    ok &= np.max(shift, axis=1) <= max_shift
    out[ok] = new[ok]
    # the profiles' first window is placed about the start: a start more than about a
    # pixel off the edge (motion blur, the half-resolution pass's quads) biases the
    # centroid by a few hundredths of a pixel, so such quads are fitted once more
    far = ok & (np.max(shift, axis=1) > refit_px)
    if np.any(far):
        again = refine_corners_edge(gray, out[far], modules, intrinsics, step_px, margin_cells,
                                    margin_px, noise_floor, half_window_cells, np.inf)
        moved = np.max(np.linalg.norm(again - corners[far], axis=2), axis=1)
        keep = moved <= max_shift[far]
        idx = np.flatnonzero(far)[keep]
        out[idx] = again[keep]
    return out


_NEXT = np.array([1, 2, 3, 0])  # corner k + 1 (mod 4)
_PREV = np.array([3, 0, 1, 2])  # corner k - 1 (mod 4)


def _fit_lines(points: np.ndarray, mask: np.ndarray, iterations: int = 2) -> np.ndarray:
    """Total-least-squares lines through masked point sets, with outlier trimming.

    Parameters
    ----------
    points : ndarray of shape (..., m, 2)
    mask : ndarray of shape (..., m), bool
        Points to use.
    iterations : int
        Trimming rounds: points further than 3 robust sigmas (at least 0.1 px) from the
        line are dropped and the line refitted (a set never drops below 4 points).

    Returns
    -------
    ndarray of shape (..., 3)
        ``(a, b, c)`` with ``a x + b y = c`` and ``(a, b)`` unit; NaN for sets of fewer
        than two points.
    """
    x, y = points[..., 0], points[..., 1]
    w = mask.astype(np.float64)
    for it in range(iterations + 1):
        sw = w.sum(axis=-1)
        inv = 1.0 / np.maximum(sw, 1e-12)
        mx, my = (w * x).sum(axis=-1) * inv, (w * y).sum(axis=-1) * inv
        dx, dy = x - mx[..., None], y - my[..., None]
        wdx = w * dx
        # normal: eigenvector of the smaller eigenvalue of [[cxx, cxy], [cxy, cyy]]
        theta = 0.5 * np.arctan2(2.0 * (wdx * dy).sum(axis=-1),
                                 (wdx * dx).sum(axis=-1) - (w * dy * dy).sum(axis=-1))
        nx, ny = -np.sin(theta), np.cos(theta)  # theta: the line's direction
        c = nx * mx + ny * my
        if it == iterations:
            break
        r = np.abs(dx * nx[..., None] + dy * ny[..., None])  # distances to the line
        used = w > 0
        thr = np.maximum(3.0 * 1.4826 * _masked_median(r, used), 0.1)
        keep = used & (r <= thr[..., None])
        enough = keep.sum(axis=-1) >= 4
        w = np.where(enough[..., None], keep, used).astype(np.float64)
    lines = np.empty(c.shape + (3,))
    lines[..., 0], lines[..., 1], lines[..., 2] = nx, ny, c
    lines[sw < 2] = np.nan
    return lines


def _masked_median(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Median along the last axis of the masked entries (0 where none)."""
    k = mask.sum(axis=-1).reshape(-1)
    xs = np.sort(np.where(mask, x, np.inf), axis=-1).reshape(len(k), mask.shape[-1])
    rows = np.arange(len(k))
    lo, hi = np.maximum((k - 1) // 2, 0), np.minimum(k // 2, xs.shape[1] - 1)
    med = 0.5 * (xs[rows, lo] + xs[rows, hi])  # (fancy indexing: take_along_axis is slower)
    return np.where(k > 0, med, 0.0).reshape(mask.shape[:-1])


def _intersect_lines(l1: np.ndarray, l2: np.ndarray) -> np.ndarray:
    """Intersections (..., 2) of lines (..., 3) ``a x + b y = c``; NaN when parallel."""
    det = l1[..., 0] * l2[..., 1] - l1[..., 1] * l2[..., 0]
    x = l1[..., 2] * l2[..., 1] - l1[..., 1] * l2[..., 2]
    y = l1[..., 0] * l2[..., 2] - l1[..., 2] * l2[..., 0]
    bad = np.abs(det) < 1e-6
    det = np.where(bad, 1.0, det)
    return np.where(bad[..., None], np.nan, np.stack([x / det, y / det], axis=-1))
