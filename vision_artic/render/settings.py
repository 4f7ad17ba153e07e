"""How a scene is rendered: :class:`RenderSettings` and the encoder and texture defaults.

No OpenCV, NumPy nor PyAV here: the command line takes its defaults from this module.
"""

from __future__ import annotations

from dataclasses import dataclass

from vision_artic.core.dictionaries import DEFAULT_DICTIONARY, get_dictionary
from vision_artic.core.encoding import DEFAULT_CRF
from vision_artic.errors import VisionArticError

#: Width of the white quiet zone around a marker's black square, in modules.
DEFAULT_QUIET_MODULES = 1
#: Values of :attr:`RenderSettings.lens`.
LENSES = ("pinhole", "fisheye")


@dataclass
class RenderSettings:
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

    @property
    def n_frames(self) -> int:
        """Frames in the video: ``seconds * fps`` rounded, at least one."""
        return max(1, int(round(self.seconds * self.fps)))

    def validate(self) -> None:
        """Raise :class:`VisionArticError` (one line) for settings that cannot be rendered."""
        get_dictionary(self.dictionary)
        if self.width % 2 or self.height % 2 or self.width < 16 or self.height < 16:
            raise VisionArticError(f"video size must be even and at least 16x16, got "
                                   f"{self.width}x{self.height}")
        if not self.seconds > 0 or not self.fps > 0:
            raise VisionArticError(f"--seconds and --fps must be positive, got {self.seconds}, "
                                   f"{self.fps}")
        if self.noise < 0:
            raise VisionArticError(f"--noise must be >= 0, got {self.noise}")
        if self.lens not in LENSES:
            raise VisionArticError(f"unknown lens {self.lens!r}; use one of {', '.join(LENSES)}")
