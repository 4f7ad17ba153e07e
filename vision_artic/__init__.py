"""vision-artic: learn kinematic models of articulated objects from marker video.

Pipeline: video -> detections -> marker poses -> parts (super-markers)
-> link models -> kinematic tree -> recording.
"""

import logging

from vision_artic.errors import VisionArticError

__version__ = "0.1.0"
__all__ = ["VisionArticError", "__version__"]

logging.getLogger(__name__).addHandler(logging.NullHandler())
