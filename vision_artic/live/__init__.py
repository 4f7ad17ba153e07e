"""``vision-artic live``: track a camera, a stream or a paced video file as it arrives,
re-learn the model in the background as it grows, stream to a rerun viewer, and write
what ``process`` writes at the end.

- :mod:`~vision_artic.live.source`: the frame reader (one-frame slot, dropped frames
  counted, lost sources detected);
- :mod:`~vision_artic.live.capture`: the tracked frames as H.264 (the recording's video);
- :mod:`~vision_artic.live.learner`: ``process``'s learning path, in a background process;
- :mod:`~vision_artic.live.changes`: what changed between two models, for the terminal;
- :mod:`~vision_artic.recording.live` (in recording/, which alone talks to rerun): the
  live stream to a viewer;
- :mod:`~vision_artic.live.session`: :func:`run_live`, the loop and the final outputs.
"""

from __future__ import annotations

from vision_artic.core.process_config import LiveConfig
from vision_artic.live.session import LiveResult, LiveStats, run_live
from vision_artic.live.source import LiveSource, SourceLost

__all__ = ["LiveConfig", "LiveResult", "LiveSource", "LiveStats", "SourceLost", "run_live"]
