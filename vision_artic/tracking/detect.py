"""Marker detection in one image: the detector's passes, the rescue crops and the
corner refinement.

:func:`detect_markers` runs the first pass (in a video also at half resolution), then
looks again with OpenCV's defaults (then wider threshold windows, then the crop enlarged
:data:`CROP_UPSCALE` times) in small crops around the pass's rejected candidates and the
"hints" (where markers were seen last), so that no marker OpenCV's default detector
finds is lost; the "thorough" profile also runs OpenCV's defaults over the whole image.
The quads are then refined by the edge-line fit
(:func:`~vision_artic.tracking.edges.refine_corners_edge`) and, under "pattern" or for
weak quads under "auto", by aligning the whole pattern
(:func:`~vision_artic.tracking.align.refine_corners_dense`).

Pixel convention: OpenCV's, the centre of pixel (0, 0) is at (0, 0).
"""

from __future__ import annotations

import cv2
import numpy as np

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.errors import VisionArticError
from vision_artic.geometry import quad_side_lengths
from vision_artic.tracking.align import (
    WEAK_SENSITIVITY_PX,
    orientation_sensitivity,
    refine_corners_dense,
)
from vision_artic.tracking.detector import Detections, MarkerDetector
from vision_artic.tracking.edges import refine_corners_edge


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
        Also look again around the first pass's rejected candidates (costly: video
        frames with hints do without).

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


#: Smallest marker reported, pixels per cell along its mean side (border included): the
#: thorough profile's small perimeter rate lets specks of a few pixels decode.
MIN_CELL_PX = 1.25

#: The factor a crop around a seed quad is enlarged by (bicubic) for OpenCV's defaults
#: once they and the wide windows read nothing in it as it is: OpenCV does not decode
#: markers of about 1.2-2 px per cell as they are, but does enlarged.
CROP_UPSCALE = 2
#: The enlarged crop is tried only for quads whose shortest side has at most this many
#: pixels a cell (a larger lost marker would pay for it in every frame it stays a hint).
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
        the whole image.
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
