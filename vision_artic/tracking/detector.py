"""The marker detector's set-up: ``cv2.aruco.ArucoDetector`` passes built from a
:class:`~vision_artic.core.track_config.DetectorConfig` (:func:`make_detector`), and the
:class:`Detections` of one image.

A video's first pass thresholds with a 3 px window on the image and one of
:data:`COARSE_WINDOW_PX` on the image at half resolution; still images get 3 and 23 px
on the image. OpenCV's defaults, the wide windows and the "thorough" profile's pass are
kept for :func:`~vision_artic.tracking.detect.detect_markers` to look again with.

Pixel convention: OpenCV's, the centre of pixel (0, 0) is at (0, 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.dictionaries import DEFAULT_DICTIONARY, get_dictionary
from vision_artic.core.track_config import DetectorConfig

#: OpenCV's refinement method for each of :data:`~vision_artic.core.track_config.REFINEMENTS`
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
        nothing new: it reads some markers OpenCV's windows do not.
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
    largest (its defaults: 3, 13, 23); the 3 px window keeps markers that touch at their
    corners apart. For a video, :func:`make_detector` runs the 23 px window as one of
    :data:`COARSE_WINDOW_PX` on the image at half resolution instead. What the pass
    misses :func:`~vision_artic.tracking.detect.detect_markers` looks for again with
    OpenCV's defaults in small crops.

    "thorough" (still images, where time does not matter): adaptive-threshold windows 3
    to 23 px in steps of 4, markers down to a perimeter of 0.5% of the image side, 8 px
    per cell when reading the bits with a 20% margin: more small markers found.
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


#: The first pass's large adaptive-threshold window in a video, pixels of the image at
#: half resolution (about OpenCV's 23 px on the full image, at a fraction of its cost).
COARSE_WINDOW_PX = 11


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
