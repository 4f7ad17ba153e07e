"""File formats: tracks CSV, calibration YAML, atomic writes, video frames.

Importing it quiets OpenCV's own log lines and FFmpeg inside OpenCV (unless the user set
``OPENCV_LOG_LEVEL`` / ``OPENCV_FFMPEG_LOGLEVEL``): a damaged video's problems reach the
user as the readers' one line, not as library lines on the C-level stderr.
"""

import os

_USER_LOG_LEVEL = "OPENCV_LOG_LEVEL" in os.environ
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # AV_LOG_QUIET, read at capture open
os.environ.setdefault("OPENCV_LOG_LEVEL", "OFF")  # read when cv2 is imported


def quiet_opencv() -> None:
    """OpenCV's log lines off now, for a cv2 imported before this package set the
    variable (nothing when the user set ``OPENCV_LOG_LEVEL``)."""
    if not _USER_LOG_LEVEL:
        import cv2

        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
