"""Settings of the whole runs: ``process`` (:func:`vision_artic.pipeline.process_video`)
and ``live`` (:func:`vision_artic.live.run_live`), composed of the stages' settings."""

from __future__ import annotations

from dataclasses import dataclass, field
from numbers import Real
from typing import ClassVar

from vision_artic.core.grouping_config import GroupingConfig, video_grouping_config
from vision_artic.core.learn_config import LearnConfig
from vision_artic.core.params import (
    BOOL,
    POSITIVE,
    InstanceOf,
    Options,
    Satisfies,
    Validated,
)
from vision_artic.core.track_config import TrackConfig

#: Fractions of the frames on which the model is re-learned to show it grow (table demo).
DEFAULT_GROWTH = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
#: Default seconds between two re-learns of ``live``.
DEFAULT_UPDATE_EVERY_S = 2.0
#: Default seconds without a new frame after which a live source counts as lost (a read
#: from an unplugged device or a dead connection may block rather than fail).
STALL_TIMEOUT_S = 5.0
#: Default target of the axis (and of a rigid link's orientation), degrees (95%).
DEFAULT_TARGET_AXIS_DEG = 1.5
#: Default target of the hinge line, ball centre or position, millimetres (95%).
DEFAULT_TARGET_POSITION_MM = 10.0
#: Where the live stream goes: ``auto`` (spawn a viewer when a display exists, else
#: nowhere), ``spawn``, ``connect`` (a running viewer's gRPC URL), ``serve-web`` (rerun's
#: web viewer on localhost), ``none``.
VIEWER_MODES = ("auto", "spawn", "connect", "serve-web", "none")


@dataclass
class ProcessConfig(Validated):
    """Settings of :func:`~vision_artic.pipeline.process_video`.

    Attributes
    ----------
    track : TrackConfig
        Dictionary, marker sizes and detection.
    grouping : GroupingConfig
        The rigidity test that fuses markers into parts; default
        :func:`~vision_artic.core.grouping_config.video_grouping_config`.
    learn : LearnConfig
        The learner (its ``progress`` is replaced by this config's).
    growth : tuple of float
        Fractions in (0, 1] of the frames to re-learn on for the recording's timeline
        (e.g. ``DEFAULT_GROWTH``); empty: none. Not used by ``live``.
    static_camera : bool
        The camera stood still in the world: it becomes the part ``camera`` (no
        markers, the model's root; see :meth:`PartTracks.with_static_camera`), so one
        moving part is enough.
    progress : bool or None
        Progress bars on stderr (tracking, learning); None: only on a terminal.
    refine : bool
        Re-estimate each rotational and prismatic link from the markers' image corners
        over all frames (:func:`vision_artic.refine.refine_model`) where its model
        explains them. Off by default: it does not help on every input of its benchmark.
    """

    track: TrackConfig = field(default_factory=TrackConfig)
    grouping: GroupingConfig = field(default_factory=video_grouping_config)
    learn: LearnConfig = field(default_factory=LearnConfig)
    growth: tuple[float, ...] = ()
    static_camera: bool = False
    progress: bool | None = None
    refine: bool = False

    _parameter_constraints: ClassVar = {
        "growth": [Satisfies(lambda g: all(isinstance(f, Real) and 0 < f <= 1 for f in g),
                             "fractions in (0, 1]")],
        "static_camera": [BOOL], "progress": [None, BOOL], "refine": [BOOL],
    }


@dataclass
class Targets(Validated):
    """The 95% error bars a link must reach: degrees and millimetres."""

    axis_deg: float = DEFAULT_TARGET_AXIS_DEG
    position_mm: float = DEFAULT_TARGET_POSITION_MM

    _parameter_constraints: ClassVar = {"axis_deg": [POSITIVE], "position_mm": [POSITIVE]}


@dataclass
class LiveConfig(Validated):
    """Settings of :func:`~vision_artic.live.run_live`.

    Attributes
    ----------
    process : ProcessConfig
        Tracking, grouping, learning, ``static_camera`` and ``progress``, as for
        ``process`` (``growth`` unused).
    update_every_s : float
        Seconds between re-learns on the poses so far (a learn still running skips one).
    realtime : bool
        Pace a video file at its frame rate (frames the run is too slow for are dropped).
    viewer : str
        Where the live stream goes, one of :data:`VIEWER_MODES`.
    connect_url : str or None
        The viewer's gRPC URL with ``viewer="connect"``.
    stall_timeout_s : float
        Seconds without a frame after which the source counts as lost: the outputs are
        written and :class:`~vision_artic.io.live_source.SourceLost` raised.
    targets : Targets
        The 95% error bars a link must reach to be confident
        (:mod:`vision_artic.live.guidance`); each live model's links are announced
        against them.
    stop_when_confident : bool
        End the run (and write the outputs) once every link of a live model is confident.
    """

    process: ProcessConfig = field(default_factory=ProcessConfig)
    update_every_s: float = DEFAULT_UPDATE_EVERY_S
    realtime: bool = False
    viewer: str = "auto"
    connect_url: str | None = None
    stall_timeout_s: float = STALL_TIMEOUT_S
    targets: Targets = field(default_factory=Targets)
    stop_when_confident: bool = False

    _parameter_constraints: ClassVar = {
        "update_every_s": [POSITIVE], "realtime": [BOOL], "viewer": [Options(VIEWER_MODES)],
        "connect_url": [None, InstanceOf(str, "a gRPC URL")],
        "stall_timeout_s": [POSITIVE], "stop_when_confident": [BOOL],
    }

    def _check_together(self) -> None:
        if self.viewer == "connect" and not self.connect_url:
            raise self.fail("viewer", "'connect' needs a viewer's gRPC URL (connect_url), "
                            "e.g. rerun+http://127.0.0.1:9876/proxy")
