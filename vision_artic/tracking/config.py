"""Settings of the tracking stage, each with a ``validate()`` that the library calls.

- :class:`DetectorConfig`: how markers are found and their corners refined
  (:func:`vision_artic.tracking.detect.make_detector` builds the detector from it);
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
from dataclasses import dataclass, field

from vision_artic.core.dictionaries import (
    DEFAULT_BOARD_DICTIONARY,
    DEFAULT_DICTIONARY,
    get_dictionary,
)
from vision_artic.errors import VisionArticError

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


def parse_ids(text: str) -> list[int]:
    """Marker ids from an option's text: ``"0-3,7"`` -> ``[0, 1, 2, 3, 7]`` (ranges
    inclusive, order kept, duplicates dropped); :class:`VisionArticError` if malformed."""
    out: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if not part:
                continue
            if "-" in part:
                a, b = (int(v) for v in part.split("-"))
                if b < a:
                    raise ValueError
                out.extend(range(a, b + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise VisionArticError(f"--ids: cannot read {text!r}; write e.g. 0-7 or 0,3,10-12"
                               ) from None
    return list(dict.fromkeys(out))


def parse_marker_sizes(text: str | None) -> dict[int, float]:
    """Per-marker sides from an option's text: ``"3=0.05,7=0.1"`` -> ``{3: 0.05, 7: 0.1}``
    (metres); :class:`VisionArticError` if malformed, not positive or not finite."""
    out: dict[int, float] = {}
    if not text:
        return out
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        try:
            k, v = item.split("=")
            out[int(k)] = float(v)
        except ValueError:
            raise VisionArticError(
                f"--marker-sizes: cannot read {item!r}; write ID=METRES,... e.g. 3=0.05"
            ) from None
        if not (out[int(k)] > 0 and math.isfinite(out[int(k)])):
            raise VisionArticError(
                f"--marker-sizes: size of id {k} must be a positive number of metres, "
                f"got {v.strip()!r}")
    return out


def _one_of(what: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise VisionArticError(f"unknown {what} {value!r}; use one of {', '.join(choices)}")


@dataclass
class DetectorConfig:
    """How markers are detected (whatever the dictionary) and their corners refined.

    Attributes
    ----------
    refinement : str
        Corner refinement, one of :data:`REFINEMENTS`: "edge" (ours: OpenCV without
        refinement, then an edge-line fit of the outline), "pattern" (the same, then
        for markers of 3 px a cell and more the quad from the marker's whole pattern
        aligned to the image, :func:`~vision_artic.tracking.align.refine_corners_dense`:
        more accurate, most of all near head-on, but about 2.5 ms a marker), "auto"
        (the default: "edge", then the pattern's alignment only for the quads whose
        orientation the outline leaves weak,
        :func:`~vision_artic.tracking.detect.weak_orientation`: small markers near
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
        Smallest marker perimeter relative to the larger image side (0.03, OpenCV's
        default: a 1280 px wide image finds squares from about 10 px a side, below the
        ~1.5 px per cell that decoding needs for any dictionary).
    """

    refinement: str = "auto"
    min_confidence: float = 0.0
    max_bit_error: float | None = None
    profile: str = "auto"
    min_marker_perimeter_rate: float = 0.03

    def validate(self) -> None:
        """Raise :class:`VisionArticError` (one line) for a setting out of range."""
        _one_of("corner refinement", self.refinement, REFINEMENTS)
        _one_of("detector profile", self.profile, PROFILE_CHOICES)
        if not 0.0 <= self.min_confidence <= 1.0:
            raise VisionArticError(
                f"min_confidence must be in [0, 1], got {self.min_confidence}")
        if self.max_bit_error is not None and not 0.0 <= self.max_bit_error <= 1.0:
            raise VisionArticError(
                f"max_bit_error must be in [0, 1], got {self.max_bit_error}")
        if not 0.0 < self.min_marker_perimeter_rate < 4.0:
            raise VisionArticError("min_marker_perimeter_rate must be in (0, 4), got "
                                   f"{self.min_marker_perimeter_rate}")

    def profile_for(self, kind: str) -> str:
        """The profile used for a frame source of ``kind`` ("video" or "images")."""
        if self.profile == "auto":
            return "thorough" if kind == "images" else "fast"
        return self.profile


@dataclass
class TrackConfig:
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
        Drop observations whose best pose reprojects worse than this, pixels.
    max_view_angle_deg : float
        Drop observations whose marker normal is further than this from the line of sight,
        degrees. A grazing view squeezes the marker into a sliver whose depth is
        ill-determined: on the rendered microwave door the median position error was
        0.4-0.8 mm up to 70 deg, 2 mm (p90 17 mm) at 70-80 deg and 55 mm beyond 80 deg.
    smoothing : str
        One of :data:`SMOOTHING`: "none" (raw observations), "cv" (a two-sided local
        quadratic smoother along each track, its window cross-validated per track) or
        "auto" (the default: "cv" for a video, "none" for a folder of still images,
        which are not one motion; :meth:`smoothing_for`). Chosen on the regression
        benchmark (``benchmarks/tracking_regression.py``: every shipped and validation
        video and seeded clip, the real sheet video): "cv" lowered the median position
        and orientation errors on nearly every input and left no flip; on the Duckietown
        turntable stills it made the yaw worse.
    sigma_px : float
        Prior corner noise of a still marker in the temporal ambiguity resolution,
        pixels (:func:`vision_artic.tracking.poses.corner_noise`: each track's own is
        twice its median reprojection error; a track noisier than this is weighed by
        its own, a sharper one by its own pooled with this, which counts as
        :data:`~vision_artic.tracking.poses.NOISE_PRIOR_OBS` observations). The
        edge-fitted corners of the rendered tracking scenes are about 0.05 px off: at
        0.5 px the reprojection errors hardly counted, and a marker passing within a few
        degrees of head-on followed the mirrored solution (12-16 degrees off) for 10
        frames of 60, though the true one fitted better in each (spread_2: 12 flips; 0
        at 0.05 and 0.1 px, 2 at 0.2 px).
    sigma_blur : float
        Corner noise added per pixel per frame of the marker's image speed (motion blur),
        in videos only. 0.05-0.2 kept every rendered tracking scene, the shipped videos
        and the real sheet video free of flips; with ``sigma_px`` 0.1 and no blur term the
        shipped yard stick had 57 (a fast segment's mirrored solution fits its blurred
        corners better). In folders of still images it would count a jump between two
        sharp images as blur: a rendered board sweep had 119 flips with it, 0 without.
    sigma_rot_rad : float
        Frame-to-frame rotation scale of the ambiguity resolution, radians.
    max_gap_frames : int
        Frames without a sighting after which a track's ambiguity is resolved afresh
        (see :func:`vision_artic.tracking.poses.resolve_ambiguity`).
    fps : float or None
        Frame rate, frames per second, for image sequences (default 30) or to override
        a video's.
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

    def validate(self) -> None:
        """Raise :class:`VisionArticError` (one line) for inconsistent settings."""
        get_dictionary(self.dictionary)
        if self.marker_size_m is None and not self.marker_sizes:
            raise VisionArticError("no marker size: give --marker-size or --marker-sizes")
        if self.marker_size_m is not None and not self.marker_size_m > 0:
            raise VisionArticError(f"marker size must be positive, got {self.marker_size_m}")
        for k, v in self.marker_sizes.items():
            if not v > 0:
                raise VisionArticError(f"marker size of id {k} must be positive, got {v}")
        _one_of("smoothing", self.smoothing, SMOOTHING)
        if not (self.sigma_px > 0 and self.sigma_blur >= 0 and self.sigma_rot_rad > 0):
            raise VisionArticError(
                "ambiguity resolution noise must be positive (sigma_px, sigma_rot_rad) and "
                f"not negative (sigma_blur), got {self.sigma_px}, {self.sigma_rot_rad} and "
                f"{self.sigma_blur}")
        self.detector.validate()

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
class CalibrationConfig:
    """The ChArUco board of :func:`vision_artic.tracking.calibrate.calibrate_charuco` and
    when a calibration is accepted.

    Attributes
    ----------
    squares : (int, int)
        Chessboard squares across (x) and down (y).
    square_size_m, marker_size_m : float
        Side of a chessboard square and of a board marker, metres.
    dictionary : str
        The board's marker dictionary.
    legacy : bool or None
        OpenCV < 4.6 board layout (``setLegacyPattern``); None tries both and keeps the
        one that finds more corners.
    max_views : int
        At most this many views, chosen well spread from the frames where the board was
        found.
    min_views, min_corners : int
        Fewer usable views (with at least ``min_corners`` ChArUco corners) is an error.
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

    def validate(self) -> None:
        """Raise :class:`VisionArticError` (one line) for an impossible board or limits."""
        get_dictionary(self.dictionary)
        sx, sy = self.squares
        if sx < 2 or sy < 2:
            raise VisionArticError(f"a ChArUco board needs at least 2x2 squares, got {sx}x{sy}")
        if not 0 < self.marker_size_m < self.square_size_m:
            raise VisionArticError(
                f"marker size ({self.marker_size_m}) must be positive and smaller than the "
                f"square size ({self.square_size_m})")
        if not 1 <= self.min_views <= self.max_views:
            raise VisionArticError(
                f"min_views must be at least 1 and at most max_views, got {self.min_views} "
                f"and {self.max_views} (--min-views, --max-views)")
