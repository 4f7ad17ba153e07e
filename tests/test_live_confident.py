"""`vision-artic live --realtime --stop-when-confident` on a shipped video: it ends by
itself before the video does, writes its outputs, and the axis it declared good to its
target is within that target of the truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vision_artic.cli.main import main
from vision_artic.io.model_file import read_model
from vision_artic.io.tracks import read_tracks
from vision_artic.learning.deviations import axis_deviation_deg, line_deviation_mm

pytestmark = pytest.mark.slow

VIDEO = Path(__file__).resolve().parents[1] / "videos" / "microwave"


def test_stops_when_confident_before_the_video_ends(tmp_path, capsys):
    gt = json.loads((VIDEO / "ground_truth.json").read_text())
    sizes = ",".join(f"{m['id']}={m['size_m']}" for m in gt["markers"])
    out = tmp_path / "out"
    rc = main(["live", str(VIDEO / "video.mp4"), "--realtime", "--stop-when-confident",
               "--no-viewer", "--calib", str(VIDEO / "calib.yaml"), "--dict", gt["dictionary"],
               "--marker-sizes", sizes, "-o", str(out), "--repeats", "1", "--no-progress",
               "--uncertainty-boot", "8", "--update-every", "1"])
    err = capsys.readouterr().err
    assert rc == 0
    assert "stopping" in err and "(confident)" in err
    for name in ("tracks.csv", "model.json", "video.mp4", "recording.rrd"):
        assert (out / name).is_file()
    tracks = read_tracks(out / "tracks.csv")
    assert int(tracks.frame.max()) < gt["n_frames"] - 30  # ended a second before the video
    (lk,) = read_model(out / "model.json").links
    truth = gt["links"][0]
    assert lk.type == truth["type"] and lk.uncertainty
    axis_err = float(np.linalg.norm(axis_deviation_deg(lk.model.axis_, truth["axis"])))
    hinge_err = float(np.linalg.norm(line_deviation_mm(lk.model.axis_, lk.model.center_,
                                                        truth["axis"], truth["center"])))
    # the run declared the link good to its targets (defaults 1.5 deg, 10 mm): it is
    assert lk.uncertainty["axis_deg_95"] <= 1.5 and lk.uncertainty["center_mm_95"] <= 10.0
    assert axis_err <= 1.5 and hinge_err <= 10.0
