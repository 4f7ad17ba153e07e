"""Settings of the tracking stage, each field's constraint declared
(:mod:`vision_artic.core.params`) and checked by ``validate()``, which the library calls.

- :class:`DetectorConfig`: how markers are found and their corners refined
  (:func:`vision_artic.tracking.detector.make_detector` builds the detector from it);
- :class:`TrackConfig`: which markers are tracked (dictionary, sizes, ids), its
  ``detector``, which poses are kept and how tracks are resolved over time
  (:func:`vision_artic.tracking.track.track_video`);
- :class:`CalibrationConfig`: the ChArUco board and the acceptance of a calibration
  (:func:`vision_artic.tracking.calibrate.calibrate_charuco`).

Plain dataclasses without OpenCV: the command line takes its defaults and choices from
here without loading it.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from numbers import Integral, Real
from typing import Any, ClassVar

from vision_artic.core.dictionaries import (
    DEFAULT_BOARD_DICTIONARY,
    DEFAULT_DICTIONARY,
    dictionary_names,
    get_dictionary,
)
from vision_artic.core.params import (
    BOOL,
    FRACTION,
    NON_NEGATIVE,
    POSITIVE,
    POSITIVE_INT,
    TEXT,
    InstanceOf,
    Interval,
    Options,
    Satisfies,
    Validated,
)
from vision_artic.errors import VisionArticError, suggest

#: Corner refinements: ours ("edge": the outline's edge lines, unbiased; "pattern": then
#: the quad's shape from the whole pattern aligned to the image; "auto": "pattern" where
#: the outline leaves the orientation weak, "edge" elsewhere) or OpenCV's own.
REFINEMENTS = ("auto", "edge", "pattern", "none", "subpix", "contour", "apriltag")
#: Detector profiles: "fast" for video (real time), "thorough" for still images.
PROFILES = ("fast", "thorough")
#: Values of :attr:`DetectorConfig.profile`: a profile, or "auto" to choose by source.
PROFILE_CHOICES = ("auto", *PROFILES)
#: Values of :attr:`TrackConfig.smoothing`.
SMOOTHING = ("auto", "none", "cv")


def _is_int(value: Any) -> bool:
    return isinstance(value, Integral) and not isinstance(value, bool)


def _is_side(value: Any) -> bool:
    """A marker side in metres: a finite number > 0."""
    return (isinstance(value, Real) and not isinstance(value, bool)
            and math.isfinite(value) and value > 0)


#: ``marker_sizes``: marker id -> side in metres.
_SIZES = Satisfies(lambda v: isinstance(v, Mapping)
                   and all(_is_int(k) and _is_side(s) for k, s in v.items()),
                   "a mapping of marker id (an integer) to a side in metres > 0")
#: ``allowed_ids``: marker ids.
_IDS = Satisfies(lambda v: isinstance(v, Collection) and not isinstance(v, (str, bytes))
                 and all(_is_int(i) for i in v), "a set of marker ids (integers)")
#: ``squares``: chessboard squares across and down.
_SQUARES = Satisfies(lambda v: isinstance(v, (tuple, list)) and len(v) == 2
                     and all(_is_int(n) and n >= 2 for n in v),
                     "two integers >= 2 (a board of at least 2x2 squares)")


def _check_dictionary(settings: Validated, name: str) -> None:
    """Raise ``settings.fail("dictionary", ...)`` unless ``name`` is a marker dictionary."""
    try:
        get_dictionary(name)
    except VisionArticError:
        names = dictionary_names()
        close = suggest(name.strip(), names)
        hint = f"did you mean {close}? " if close else ""
        raise settings.fail("dictionary", f"must be a marker dictionary name, got {name!r}; "
                                          f"{hint}use one of {', '.join(names)}") from None


@dataclass
class DetectorConfig(Validated):
    """How markers are detected (whatever the dictionary) and their corners refined.

    Attributes
    ----------
    refinement : str
        Corner refinement, one of :data:`REFINEMENTS`: "edge" (ours: OpenCV without
        refinement, then an edge-line fit of the outline), "pattern" (the same, then
        for markers of 3 px a cell and more the quad from the marker's whole pattern
        aligned to the image, :func:`~vision_artic.tracking.align.refine_corners_dense`:
        slower, more accurate near head-on), "auto" (the default: "edge", then the
        pattern's alignment only for the quads whose orientation the outline leaves
        weak, :func:`~vision_artic.tracking.detect.weak_orientation`: small markers near
        head-on; needs the camera, so without intrinsics it is "edge") or OpenCV's
        "none", "subpix", "contour", "apriltag".
    min_confidence : float
        Drop detections whose OpenCV confidence (fraction of cleanly read bit cells,
        0..1) is lower.
    max_bit_error : float or None
        OpenCV's ``errorCorrectionRate``, 0..1: the fraction of the dictionary's
        correction capacity that may be used; lower rejects more false detections.
        None keeps OpenCV's default (0.6).
    profile : str
        One of :data:`PROFILE_CHOICES`: "fast" (real time), "thorough" (more small
        markers, slower; for still images) or "auto": "thorough" for folders and globs
        of still images, "fast" for videos.
    min_marker_perimeter_rate : float
        Smallest marker perimeter relative to the larger image side, in (0, 4) (OpenCV's
        default 0.03: squares from about 10 px a side in a 1280 px wide image).
    """

    refinement: str = "auto"
    min_confidence: float = 0.0
    max_bit_error: float | None = None
    profile: str = "auto"
    min_marker_perimeter_rate: float = 0.03

    _parameter_constraints: ClassVar = {
        "refinement": [Options(REFINEMENTS)],
        "min_confidence": [FRACTION],
        "max_bit_error": [None, FRACTION],
        "profile": [Options(PROFILE_CHOICES)],
        "min_marker_perimeter_rate": [Interval(Real, 0, 4, "neither")],
    }

    def profile_for(self, kind: str) -> str:
        """The profile used for a frame source of ``kind`` ("video" or "images")."""
        if self.profile == "auto":
            return "thorough" if kind == "images" else "fast"
        return self.profile


@dataclass
class TrackConfig(Validated):
    """Settings of :func:`vision_artic.tracking.track.track_video`.

    Attributes
    ----------
    dictionary : str
        OpenCV dictionary name of the markers.
    marker_size_m : float or None
        Side of the black square, metres, for markers not in ``marker_sizes``. When
        None, only the ids of ``marker_sizes`` are tracked.
    marker_sizes : dict of int to float
        Per-marker sides, metres.
    allowed_ids : set of int or None
        Only these ids are reported (None: all of the dictionary).
    detector : DetectorConfig
        How markers are detected and refined.
    max_reproj_err_px : float
        Drop observations whose best pose reprojects worse than this, pixels (> 0).
    max_view_angle_deg : float
        Drop observations whose marker normal is further than this from the line of
        sight, degrees in (0, 90]: a grazing view leaves the depth ill-determined.
    smoothing : str
        One of :data:`SMOOTHING`: "none" (raw observations), "cv" (a two-sided local
        quadratic smoother along each track, its window cross-validated per track) or
        "auto" (the default: "cv" for a video, "none" for a folder of still images,
        which are not one motion; :meth:`smoothing_for`).
    sigma_px : float
        Prior corner noise of a still marker in the temporal ambiguity resolution,
        pixels (> 0; :func:`vision_artic.tracking.poses.corner_noise` pools each
        track's own noise with it).
    sigma_blur : float
        Corner noise added per pixel per frame of the marker's image speed (motion blur),
        in videos only (>= 0).
    sigma_rot_rad : float
        Frame-to-frame rotation scale of the ambiguity resolution, radians (> 0).
    max_gap_frames : int
        Frames without a sighting after which a track's ambiguity is resolved afresh
        (>= 1; see :func:`vision_artic.tracking.poses.resolve_ambiguity`).
    fps : float or None
        Frame rate, frames per second (> 0), for image sequences (default 30) or to
        override a video's; the caller opens the frames with it.
    """

    dictionary: str = DEFAULT_DICTIONARY
    marker_size_m: float | None = None
    marker_sizes: dict[int, float] = field(default_factory=dict)
    allowed_ids: set[int] | None = None
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    max_reproj_err_px: float = 3.0
    max_view_angle_deg: float = 75.0
    smoothing: str = "auto"
    sigma_px: float = 0.1
    sigma_blur: float = 0.1
    sigma_rot_rad: float = 0.1
    max_gap_frames: int = 30
    fps: float | None = None

    _parameter_constraints: ClassVar = {
        "dictionary": [TEXT],
        "marker_size_m": [None, POSITIVE],
        "marker_sizes": [_SIZES],
        "allowed_ids": [None, _IDS],
        "detector": [InstanceOf(DetectorConfig, "a DetectorConfig")],
        "max_reproj_err_px": [POSITIVE],
        "max_view_angle_deg": [Interval(Real, 0, 90, "right")],
        "smoothing": [Options(SMOOTHING)],
        "sigma_px": [POSITIVE],
        "sigma_blur": [NON_NEGATIVE],
        "sigma_rot_rad": [POSITIVE],
        "max_gap_frames": [POSITIVE_INT],
        "fps": [None, POSITIVE],
    }

    def _check_together(self) -> None:
        _check_dictionary(self, self.dictionary)
        if self.marker_size_m is None and not self.marker_sizes:
            raise self.fail("marker_size_m", "must be given when no marker has a size of "
                                             "its own (no marker size), got None")

    def smoothing_for(self, kind: str) -> str:
        """The smoothing of a frame source of ``kind`` ("video" or "images"): "auto" is
        "cv" for a video and "none" for still images."""
        if self.smoothing == "auto":
            return "cv" if kind == "video" else "none"
        return self.smoothing

    def size_of(self, marker_id: int) -> float | None:
        """The side of marker ``marker_id`` in metres, None when it has none."""
        return self.marker_sizes.get(int(marker_id), self.marker_size_m)

    def tracked_ids(self) -> set[int] | None:
        """The ids to report: the allow-list, narrowed to sized markers when needed."""
        ids = None if self.allowed_ids is None else {int(i) for i in self.allowed_ids}
        if self.marker_size_m is None:
            sized = {int(i) for i in self.marker_sizes}
            ids = sized if ids is None else ids & sized
        return ids


@dataclass
class CalibrationConfig(Validated):
    """The ChArUco board of :func:`vision_artic.tracking.calibrate.calibrate_charuco` and
    when a calibration is accepted.

    Attributes
    ----------
    squares : (int, int)
        Chessboard squares across (x) and down (y), each at least 2.
    square_size_m, marker_size_m : float
        Side of a chessboard square and of a board marker (the smaller), metres.
    dictionary : str
        The board's marker dictionary.
    legacy : bool or None
        OpenCV < 4.6 board layout (``setLegacyPattern``); None tries both and keeps the
        one that finds more corners.
    max_views : int
        At most this many views, chosen well spread from the frames where the board was
        found.
    min_views, min_corners : int
        Fewer usable views (with at least ``min_corners`` ChArUco corners) is an error;
        ``min_views`` at most ``max_views``.
    max_rms_px : float
        A calibration with a larger RMS reprojection error (pixels) is rejected.
    fisheye : bool
        Calibrate OpenCV's equidistant fisheye model (``cv2.fisheye.calibrate``, 4
        coefficients) instead of the standard pinhole model (``cv2.calibrateCamera``).
    """

    squares: tuple[int, int] = (5, 7)
    square_size_m: float = 0.04
    marker_size_m: float = 0.02
    dictionary: str = DEFAULT_BOARD_DICTIONARY
    legacy: bool | None = None
    max_views: int = 40
    min_views: int = 4
    min_corners: int = 6
    max_rms_px: float = 1.0
    fisheye: bool = False

    _parameter_constraints: ClassVar = {
        "squares": [_SQUARES],
        "square_size_m": [POSITIVE],
        "marker_size_m": [POSITIVE],
        "dictionary": [TEXT],
        "legacy": [None, BOOL],
        "max_views": [POSITIVE_INT],
        "min_views": [POSITIVE_INT],
        "min_corners": [POSITIVE_INT],
        "max_rms_px": [POSITIVE],
        "fisheye": [BOOL],
    }

    def _check_together(self) -> None:
        _check_dictionary(self, self.dictionary)
        if not self.marker_size_m < self.square_size_m:
            raise self.fail("marker_size_m", "must be smaller than the square size "
                                             f"({self.square_size_m:g}), got "
                                             f"{self.marker_size_m!r}")
        if not self.min_views <= self.max_views:
            raise self.fail("min_views", "must be at least 1 and no more than the most views "
                                         f"used ({self.max_views}), got {self.min_views!r}")
