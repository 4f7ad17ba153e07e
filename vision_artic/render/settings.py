"""How a scene is rendered: :class:`RenderSettings` and the encoder and texture defaults.

No OpenCV, NumPy nor PyAV here: the command line takes its defaults from this module.
"""

from __future__ import annotations

from dataclasses import dataclass
from numbers import Integral
from typing import ClassVar

from vision_artic.core.dictionaries import DEFAULT_DICTIONARY, dictionary_names, get_dictionary
from vision_artic.core.encoding import DEFAULT_CRF
from vision_artic.core.params import (
    BOOL,
    NON_NEGATIVE,
    NON_NEGATIVE_INT,
    POSITIVE,
    POSITIVE_INT,
    TEXT,
    Interval,
    Options,
    Satisfies,
    Validated,
)
from vision_artic.errors import VisionArticError, suggest

#: Width of the white quiet zone around a marker's black square, in modules.
DEFAULT_QUIET_MODULES = 1
#: Values of :attr:`RenderSettings.lens`.
LENSES = ("pinhole", "fisheye")


def check_dictionary(settings: Validated, field: str = "dictionary") -> None:
    """Raise ``settings.fail(field, ...)`` unless that field names a ``cv2.aruco``
    dictionary (loads OpenCV)."""
    name = getattr(settings, field)
    try:
        get_dictionary(name)
    except VisionArticError:
        close = suggest(name.strip(), dictionary_names())
        hint = f" (did you mean {close}?)" if close else ""
        raise settings.fail(field, f"must be a cv2.aruco dictionary name such as "
                                   f"{DEFAULT_DICTIONARY}, got {name!r}{hint}") from None


def _even_size(v: object) -> bool:
    return isinstance(v, Integral) and not isinstance(v, bool) and v >= 16 and v % 2 == 0


#: An image side: H.264 yuv420p needs even sizes.
EVEN_SIZE = Satisfies(_even_size, "an even integer >= 16")


@dataclass
class RenderSettings(Validated):
    """How a scene is rendered (everything seeded by ``seed``).

    Attributes
    ----------
    width, height : int
        Video size, pixels (even, at least 16).
    fps : float
        Frame rate, frames per second.
    seconds : float
        Length of the video, seconds.
    noise : float
        Sensor noise, standard deviation in 8-bit gray levels.
    seed : int
        Seeds the simulator's trajectories, the background, the lighting and the noise.
    dictionary : str
        ``cv2.aruco`` dictionary of the markers.
    blur : bool
        Defocus and motion blur on (False: sharp frames).
    defocus_px : float
        Gaussian defocus, standard deviation in pixels at 1280 px width (scaled with it).
    supersample : int
        Samples per pixel along each axis.
    crf : int
        x264 quality (lower: bigger, better).
    quiet_modules : int
        White quiet zone around each marker, modules.
    lighting : float
        Strength of the lighting gradient and vignetting (0: flat).
    lens : str
        The rendering camera, one of :data:`LENSES`: "pinhole"
        (:func:`~vision_artic.render.camera.default_camera`, mild barrel distortion) or
        "fisheye" (:func:`~vision_artic.render.camera.fisheye_camera`, a wide action
        camera; the scene's view moves closer so the object looks about as large).
    """

    width: int = 1280
    height: int = 720
    fps: float = 30.0
    seconds: float = 12.0
    noise: float = 2.0
    seed: int = 0
    dictionary: str = DEFAULT_DICTIONARY
    blur: bool = True
    defocus_px: float = 0.6
    supersample: int = 2
    crf: int = DEFAULT_CRF
    quiet_modules: int = DEFAULT_QUIET_MODULES
    lighting: float = 1.0
    lens: str = "pinhole"

    _parameter_constraints: ClassVar = {
        "width": [EVEN_SIZE], "height": [EVEN_SIZE], "fps": [POSITIVE],
        "seconds": [POSITIVE], "noise": [NON_NEGATIVE], "seed": [NON_NEGATIVE_INT],
        "dictionary": [TEXT], "blur": [BOOL], "defocus_px": [NON_NEGATIVE],
        "supersample": [POSITIVE_INT], "crf": [Interval(Integral, 0, 51)],
        "quiet_modules": [NON_NEGATIVE_INT], "lighting": [NON_NEGATIVE],
        "lens": [Options(LENSES)],
    }

    @property
    def n_frames(self) -> int:
        """Frames in the video: ``seconds * fps`` rounded, at least one."""
        return max(1, int(round(self.seconds * self.fps)))

    def _check_together(self) -> None:
        check_dictionary(self)
