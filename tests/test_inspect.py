"""`vision-artic inspect`: summary, --json, --tracks round trip, clear errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_recording import (
    INTRINSICS,
    N_FRAMES,
    early_model,
    make_model,
    make_tracks,
    make_video,
)

from vision_artic.cli.main import main
from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError
from vision_artic.io.tracks import read_tracks, write_tracks
from vision_artic.recording.reader import export_tracks, read_recording_summary
from vision_artic.recording.writer import (
    write_learn_recording,
    write_process_recording,
    write_track_recording,
)


def assert_tracks_equal(a: Tracks, b: Tracks, atol: float = 1e-6) -> None:
    a, b = a.sorted(), b.sorted()
    np.testing.assert_array_equal(a.frame, b.frame)
    np.testing.assert_array_equal(a.marker, b.marker)
    np.testing.assert_allclose(a.time, b.time, atol=atol, rtol=0)
    np.testing.assert_allclose(a.position, b.position, atol=atol, rtol=0)
    assert (a.quat_xyzw is None) == (b.quat_xyzw is None)
    if a.quat_xyzw is not None:
        np.testing.assert_allclose(a.quat_xyzw, b.quat_xyzw, atol=atol, rtol=0)
    assert list(a.extra) == list(b.extra)
    for k in a.extra:
        np.testing.assert_allclose(a.extra[k], b.extra[k], atol=atol, rtol=0, equal_nan=True)


@pytest.fixture(scope="module")
def process_rrd(tmp_path_factory):
    d = tmp_path_factory.mktemp("inspect")
    video = d / "v.mp4"
    make_video(video)
    path = d / "rec.rrd"
    model = make_model()
    write_process_recording(path, video, INTRINSICS, make_tracks(), model,
                            growth=[(9, early_model()), (N_FRAMES - 1, model)])
    return path


def test_tracks_round_trip_through_inspect(tmp_path, capsys):
    """tracks CSV -> recording -> inspect --tracks -> read_tracks: equal within 1e-6."""
    src = tmp_path / "tracks.csv"
    write_tracks(src, make_tracks(seed=3))
    original = read_tracks(src)
    # a NaN in an extra column and a gap must survive too
    original.extra["reproj_err"][7] = np.nan
    write_tracks(src, original)
    original = read_tracks(src)
    rrd = tmp_path / "track.rrd"
    write_track_recording(rrd, None, INTRINSICS, original, recording_id="round-trip")
    out = tmp_path / "back" / "tracks.csv"
    assert main(["inspect", str(rrd), "--tracks", str(out)]) == 0
    assert f"wrote {len(original)} track rows" in capsys.readouterr().out
    back = read_tracks(out)
    assert_tracks_equal(original, back)
    assert out.read_text().splitlines()[0] == src.read_text().splitlines()[0]


def test_position_only_tracks_round_trip(tmp_path):
    t = make_tracks()
    po = Tracks(t.frame, t.time, t.marker, t.position, None, source="po")
    rrd = tmp_path / "po.rrd"
    write_learn_recording(rrd, po, make_model())
    back = export_tracks(rrd, tmp_path / "po.csv")
    assert back.position_only
    assert_tracks_equal(po, read_tracks(tmp_path / "po.csv"))


def test_summary_reports_what_the_recording_holds(process_rrd):
    s = read_recording_summary(process_rrd)
    assert s["application_id"] == "vision_artic" and s["recording_id"]
    assert s["timelines"]["frame"] == {"kind": "sequence", "min": 0, "max": N_FRAMES - 1}
    assert s["timelines"]["time"]["kind"] == "duration"
    assert s["timelines"]["time"]["max"] == pytest.approx((N_FRAMES - 1) / 10.0, abs=1e-6)
    ents = {e["path"]: e for e in s["entities"]}
    assert ents["/camera/markers/3"]["archetypes"]["Transform3D"] == N_FRAMES
    assert ents["/camera/markers/5"]["archetypes"]["Clear"] == 1
    assert ents["/camera/image"]["archetypes"]["VideoStream"] == 11  # 10 samples, 1 codec
    assert ents["/camera/image"]["archetypes"]["Pinhole"] == 1
    assert ents["/graph/tree"]["archetypes"]["GraphEdges"] == 2  # two growth steps
    assert ents["/summary"]["archetypes"]["TextDocument"] == 2
    assert s["video"] and s["blueprint"]
    assert {v["kind"] for v in s["views"]} >= {"3D", "2D", "Graph", "TimeSeries"}
    assert s["markers"] == [1, 2, 3, 5, 7]
    assert s["n_track_rows"] == len(make_tracks())
    assert [lk["type"] for lk in s["model"]["links"]] == ["rotational", "prismatic", "lle_gp"]
    assert "frames 0-39" in s["summary"]


def test_cli_text_and_json(process_rrd, capsys):
    assert main(["inspect", str(process_rrd)]) == 0
    text = capsys.readouterr().out
    assert "frame (sequence): 0 .. 39" in text
    assert "/camera/markers/3" in text and "p0-p1 rotational: turns 0.0° to 55.9°" in text
    assert "p0  markers 1, 2 (2)" in text
    assert main(["inspect", str(process_rrd), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["timelines"]["frame"]["max"] == N_FRAMES - 1
    assert data["model"]["root"] == "p0"


def test_not_a_recording_exits_2(tmp_path, capsys):
    bad = tmp_path / "notes.rrd"
    bad.write_text("this is not a recording\n" * 10)
    assert main(["inspect", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "notes.rrd" in err and "not a readable rerun recording" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert main(["inspect", str(tmp_path / "missing.rrd")]) == 2
    assert "not found" in capsys.readouterr().err


@pytest.mark.parametrize("keep", [0.3, 0.97])
def test_truncated_recording_exits_2(process_rrd, tmp_path, capsys, keep):
    data = process_rrd.read_bytes()
    n = int(len(data) * keep)
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(data[:n])
    assert main(["inspect", str(cut), "--tracks", str(tmp_path / "t.csv")]) == 2
    err = capsys.readouterr().err
    assert "cut.rrd" in err and "truncated" in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "t.csv").exists()


def test_recording_without_footer_is_read_whole(process_rrd, tmp_path, capsys, caplog):
    """A recording whose writer stopped after its last whole message (``rerun --save``
    interrupted; here the footer's last byte cut off) is read as a stream, with a
    warning: the same tracks as the intact file."""
    whole, cut = tmp_path / "whole.csv", tmp_path / "cut.csv"
    assert main(["inspect", str(process_rrd), "--tracks", str(whole)]) == 0
    data = process_rrd.read_bytes()
    footerless = tmp_path / "stopped.rrd"
    footerless.write_bytes(data[:-1])
    assert main(["inspect", str(footerless), "--tracks", str(cut)]) == 0
    assert "no footer" in caplog.text
    assert cut.read_text() == whole.read_text()


def test_recording_without_tracks(tmp_path):
    import rerun as rr

    path = tmp_path / "other.rrd"
    rec = rr.RecordingStream("someone_else")
    rec.save(path)
    rec.log("points", rr.Points3D([[0, 0, 0]]), static=True)
    rec.flush()
    rec.disconnect()
    s = read_recording_summary(path)
    assert s["model"] is None and s["markers"] == []
    with pytest.raises(VisionArticError, match="no marker tracks"):
        export_tracks(path, tmp_path / "t.csv")


def test_a_broken_recording_is_named_in_our_words_only(tmp_path, capsys):
    """A file that is no recording: exit 2, one line naming it, none of rerun's text."""
    from vision_artic.cli.main import main

    bad = tmp_path / "notes.rrd"
    bad.write_text("not a recording\n")
    assert main(["inspect", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(bad) in err and "not a readable rerun recording" in err
    assert "Failed" not in err and "RRD" not in err, err  # rerun's words stay out
