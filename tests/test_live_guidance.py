"""Live guidance: a link is confident when its 95% error bars meet the targets; else hints
say what would help (a wider range, a marker kept in view)."""

from __future__ import annotations

import numpy as np

from vision_artic.core.learn_config import LearnConfig
from vision_artic.core.process_config import Targets
from vision_artic.learning.learn import learn_tracks
from vision_artic.live.guidance import all_confident, assess
from vision_artic.sim import make_object, simulate


def _door(limit_rad: float):
    obj = make_object("microwave")
    obj.joints[0].limits = np.array([[0.0, limit_rad]])
    cfg = LearnConfig(n_jobs=1)
    cfg.uncertainty.n_boot = 4
    return learn_tracks(simulate(obj, n_frames=120, seed=1, noise=(0.003, 0.02)).tracks, cfg)


def test_a_barely_opened_door_is_told_to_open_further_and_a_hidden_marker_named():
    model = _door(0.35)
    (lk,) = model.links
    strict = Targets(axis_deg=0.01, position_mm=0.1)
    seen = {0: 120, 1: 60}  # marker 1 (the door's) out of view half the time
    (v,) = assess(model, strict, seen, 120)
    assert not v.confident and not all_confident([v])
    assert any(h.startswith("open it further: ") and "° of range seen" in h for h in v.hints)
    assert any("(id 1) is out of view 50% of the time" in h for h in v.hints)
    assert "not yet" in v.line()
    loose = Targets(axis_deg=1e3, position_mm=1e4)
    (v,) = assess(model, loose, seen, 120)
    assert v.confident and v.hints == [] and "confident" in v.line()


def test_no_error_bars_is_never_confident():
    model = _door(1.2)
    model.links[0].uncertainty = None
    (v,) = assess(model, Targets(axis_deg=1e3, position_mm=1e4), {}, 0)
    assert not v.confident


def test_guidance_lines_reach_the_recording(tmp_path):
    import rerun as rr

    from vision_artic.recording.reader import read_recording_summary
    from vision_artic.recording.uncertainty import log_guidance

    path = tmp_path / "g.rrd"
    rec = rr.RecordingStream("vision_artic_test")
    rec.save(str(path))
    log_guidance(rec, 5, 0.5, [("p0-p1", "p0-p1 rotational not yet: open it further", False)])
    log_guidance(rec, 9, 0.9, [("p0-p1", "p0-p1 rotational confident: axis ±0.4°", True)])
    rec.flush()
    rec.disconnect()
    ent = {e["path"].lstrip("/"): e for e in read_recording_summary(path)["entities"]}
    assert ent["guidance/p0-p1"]["rows"] == 2
