"""Learning the model on the poses so far, in a background process.

:func:`learn_from_tracks` is ``process``'s path from tracks to a model (parts by
:func:`~vision_artic.parts.build_parts` with the video rigidity test, the static camera
part with ``--static-camera``, then :func:`~vision_artic.learning.learn.learn`).
:class:`BackgroundLearner` runs it in one worker process at a lower scheduling priority,
so learning never holds up tracking; while a learn runs, the next one is skipped rather
than queued. The worker is forked where the learner forks its own pair workers
(:func:`~vision_artic.learning.learn.fork_workers`: Linux; 0.1 s, against seconds for a
spawned interpreter's imports, which would delay the first model) and must then be
created before the reader thread and the viewer stream start; elsewhere it is spawned.
"""

from __future__ import annotations

import dataclasses
import logging
import multiprocessing as mp
import os
import signal
from collections.abc import Callable
from dataclasses import dataclass

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.grouping_config import GroupingConfig
from vision_artic.core.learn_config import LearnConfig
from vision_artic.core.model import KinematicModel
from vision_artic.core.part_tracks import PartTracks
from vision_artic.core.track_config import TrackConfig
from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError
from vision_artic.parts import RigidPartGrouping
from vision_artic.tracking.track import TrackSnapshot

log = logging.getLogger(__name__)

#: Niceness added to the learning worker (tracking keeps the CPU first).
WORKER_NICENESS = 5


@dataclass
class LearnJob:
    """What a learn needs besides the tracks.

    Attributes
    ----------
    intrinsics : CameraIntrinsics
        The camera (joint PnP of a super-marker's corners).
    track : TrackConfig
        The tracker's settings (each marker's side, metres: ``size_of``).
    grouping : GroupingConfig
        The rigidity test.
    learn : LearnConfig
        The learner.
    static_camera : bool
        The camera stood still: it becomes the part ``camera``, the model's root.
    """

    intrinsics: CameraIntrinsics
    track: TrackConfig
    grouping: GroupingConfig
    learn: LearnConfig
    static_camera: bool = False


def parts_from_tracks(tracks: Tracks, job: LearnJob
                      ) -> tuple[RigidPartGrouping, PartTracks]:
    """The parts (super-markers) of ``tracks`` as ``process`` builds them, checked to be
    learnable (:class:`VisionArticError` otherwise, naming ``static_camera``)."""
    from vision_artic.pipeline import build_learnable_parts

    return build_learnable_parts(tracks, job.intrinsics, job.track, job.grouping,
                                 static_camera=job.static_camera)


def learn_from_tracks(tracks: Tracks, job: LearnJob) -> KinematicModel:
    """The kinematic model of ``tracks`` (``cam_T_marker``, metres), learned as ``process``
    learns it."""
    from vision_artic.learning.learn import learn

    _, parts = parts_from_tracks(tracks, job)
    return learn(parts, job.learn)


def _init_worker() -> None:
    """In the worker: Ctrl-C is the parent's to handle; tracking comes first."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.nice(WORKER_NICENESS)
    import vision_artic.learning.learn  # noqa: F401 - pay the imports before the first learn
    import vision_artic.parts  # noqa: F401


def _learn_in_worker(snapshot: TrackSnapshot, job: LearnJob
                     ) -> tuple[KinematicModel | None, str | None]:
    try:
        return learn_from_tracks(snapshot.finish(), job), None
    except VisionArticError as exc:  # too few frames or parts yet: not a failure
        return None, str(exc)


class BackgroundLearner:
    """One worker process that learns models on request, one at a time.

    Parameters
    ----------
    job : LearnJob
        The settings of every learn, with ``learn.progress`` off, one pair process (the
        worker shares the machine with the tracker) and one cross-validation repeat
        (these models are previews; the run's final model is learned in full).
    """

    def __init__(self, job: LearnJob) -> None:
        # a preview while the user watches: one cross-validation repeat (half the
        # selection's work; the final model.json is learned with the full settings)
        preview = dataclasses.replace(job.learn.selection, repeats=1)
        self.job = dataclasses.replace(job, learn=dataclasses.replace(
            job.learn, selection=preview, progress=False, n_jobs=1))
        from vision_artic.learning.learn import fork_workers

        method = "fork" if fork_workers() else "spawn"
        self._pool = mp.get_context(method).Pool(1, initializer=_init_worker)
        self._pending = None
        self._frame = -1
        #: Requests refused because a learn was still running.
        self.skipped = 0

    @property
    def busy(self) -> bool:
        """A learn is running."""
        return self._pending is not None and not self._pending.ready()

    def submit(self, snapshot: Callable[[], TrackSnapshot]) -> bool:
        """Start learning on the tracker's observations so far (``snapshot()``, taken only
        when the learn starts; resolved into tracks in the worker); False (and counted in
        :attr:`skipped`) when the previous learn still runs or its result was not taken."""
        if self._pending is not None:
            self.skipped += 1
            return False
        snapshot = snapshot()
        self._frame = snapshot.last_frame
        self._pending = self._pool.apply_async(_learn_in_worker, (snapshot, self.job))
        return True

    def poll(self) -> tuple[int, KinematicModel | None, str | None] | None:
        """The finished learn, once: (frame, model or None, why not); None while running
        or when none was asked for."""
        if self._pending is None or not self._pending.ready():
            return None
        pending, self._pending = self._pending, None
        model, why = pending.get()
        return self._frame, model, why

    def close(self) -> None:
        """Stop the worker, abandoning a learn still running."""
        self._pool.terminate()
        self._pool.join()
