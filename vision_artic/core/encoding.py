"""How the project encodes the videos it makes: x264 defaults (no imports: the command
line reads them)."""

#: x264 constant rate factor of the shipped videos (lower: bigger, better).
DEFAULT_CRF = 26
#: Keyframe interval of the shipped videos, frames.
DEFAULT_GOP = 30
