"""Parts (super-markers): markers that move rigidly together become one part.

``rigidity`` tests two markers for rigidity against the noise measured in the tracks;
``grouping`` joins rigid markers into parts and places each marker in its part frame;
``fusion`` computes each part's pose per frame from all its visible markers.
"""

from vision_artic.parts.fusion import build_parts, fuse_part_poses
from vision_artic.parts.grouping import RigidPartGrouping, group_markers
from vision_artic.parts.rigidity import MarkerNoise, PairTest, SpreadTest

__all__ = ["MarkerNoise", "PairTest", "RigidPartGrouping", "SpreadTest",
           "build_parts", "fuse_part_poses", "group_markers"]
