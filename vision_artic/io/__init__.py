"""File formats: tracks CSV, calibration YAML, atomic writes, video frames.

Importing it quiets FFmpeg inside OpenCV (unless the user set ``OPENCV_FFMPEG_LOGLEVEL``):
a damaged video's problems reach the user as the readers' one line, not as FFmpeg's
lines on the C-level stderr.
"""

import os

os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # AV_LOG_QUIET, read at capture open
