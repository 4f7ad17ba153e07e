"""Pose-level simulator of articulated objects: parts, joints, markers, tracks, truth.

    from vision_artic.sim import make_object, simulate, OBJECT_NAMES
    sim = simulate("microwave", n_frames=300, seed=0, noise=(0.005, 0.02))
    sim.tracks            # camera <- marker observations (the contract's tracks)
    sim.ground_truth()    # JSON-ready parts, links, axes in the parent marker frames
"""

from vision_artic.sim.catalog import OBJECT_NAMES, make_object
from vision_artic.sim.objects import (
    JOINT_TYPES,
    LEARNER_TYPE,
    ArticulatedObject,
    Box,
    Joint,
    Marker,
    look_at,
)
from vision_artic.sim.simulate import (
    SimResult,
    facing,
    flip_poses,
    make_trajectories,
    simulate,
)

__all__ = [
    "JOINT_TYPES", "LEARNER_TYPE", "OBJECT_NAMES", "ArticulatedObject", "Box", "Joint",
    "Marker", "SimResult", "facing", "flip_poses", "look_at", "make_object",
    "make_trajectories", "simulate",
]
