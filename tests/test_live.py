"""`vision-artic live` on a small rendered video paced at its frame rate (``--realtime``):
the outputs of ``process`` with the rendered truth's joint types, the stream received by
a local rerun gRPC server, frames dropped (and counted) when the consumer is slow, and a
lost or missing source exiting 2 with the partial outputs kept."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path

import cv2
import pytest

from vision_artic.cli.main import main
from vision_artic.io.live_source import LiveSource
from vision_artic.io.model_file import read_model
from vision_artic.io.tracks import read_tracks
from vision_artic.recording.reader import read_recording_summary
from vision_artic.sim.truth import compare_with_truth

RERUN = Path(sys.executable).with_name("rerun")


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    """A 6 s microwave (one rotational door) at 640x480, 20 fps: 120 frames."""
    from vision_artic.cli.render import render_to_folder
    from vision_artic.render.settings import RenderSettings

    st = RenderSettings(width=640, height=480, fps=20.0, seconds=6.0, seed=1, supersample=1)
    paths = render_to_folder("microwave", tmp_path_factory.mktemp("live_video"), st,
                         progress=False)
    gt = json.loads(paths["ground_truth"].read_text())
    return paths, gt


def _args(paths, gt, out: Path) -> list[str]:
    sizes = ",".join(f"{k}={v}" for k, v in gt["marker_sizes"].items())
    return ["--calib", str(paths["calib"]), "--dict", gt["dictionary"], "--marker-sizes", sizes,
            "-o", str(out), "--repeats", "1", "--no-progress", "--uncertainty-boot", "0"]


def _default_sigint() -> None:
    """In the child before exec: SIGINT at its default, so that Ctrl-C reaches the command
    even when this test run was started in the background (a non-interactive shell starts
    background jobs with SIGINT ignored, and children inherit that)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def live_run(video, tmp_path_factory):
    """One --realtime run streaming to a local gRPC server that saves what it receives."""
    paths, gt = video
    out = tmp_path_factory.mktemp("live_out")
    received = out.parent / "received.rrd"
    port = _free_port()
    server = subprocess.Popen([str(RERUN), "--port", str(port), "--save", str(received)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True, preexec_fn=_default_sigint)
    try:
        for _ in range(100):  # until the server listens
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.05)
        rc = main(["live", str(paths["video"]), "--realtime", "--update-every", "1",
                   "--connect", f"rerun+http://127.0.0.1:{port}/proxy", *_args(paths, gt, out)])
        time.sleep(0.5)
    finally:
        os.killpg(server.pid, signal.SIGINT)
        server.wait(timeout=10)
    return rc, out, received, gt


@pytest.mark.slow
def test_realtime_file_writes_process_outputs_with_the_true_joint_types(live_run):
    rc, out, _, gt = live_run
    assert rc == 0
    model = read_model(out / "model.json")
    assert compare_with_truth(model, gt) == []
    tracks = read_tracks(out / "tracks.csv")
    assert set(tracks.markers) == {m["id"] for m in gt["markers"]}
    s = read_recording_summary(out / "recording.rrd")
    assert s["model"]["links"] == json.loads((out / "model.json").read_text())["links"]
    assert s["video"], "the tracked frames are the recording's video"
    cap = cv2.VideoCapture(str(out / "video.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == tracks.n_frames


@pytest.mark.slow
def test_grpc_server_receives_poses_images_and_models(live_run):
    from rerun.chunk import RrdReader

    _, _, received, gt = live_run
    assert received.is_file()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the server was stopped: no footer
        paths = set(RrdReader(received).stream().collect().schema().entity_paths())
    assert {f"/camera/markers/{m['id']}" for m in gt["markers"]} <= paths
    assert {"/camera/image", "/camera/image/detections"} <= paths
    # the models learned live: summary and candidate graph on the stream's timeline
    assert {"/summary", "/graph/tree"} <= paths


@pytest.mark.slow
def test_ctrl_c_stops_cleanly_and_writes_the_outputs(video, tmp_path):
    paths, gt = video
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "vision_artic", "live", str(paths["video"]),
                             "--realtime", "--no-viewer", *_args(paths, gt, out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)
    deadline = time.monotonic() + 30
    while not (out / "video.mp4").parent.is_dir() and time.monotonic() < deadline:
        time.sleep(0.1)  # the output folder appears when tracking starts
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert "(interrupted)" in err
    tracks = read_tracks(out / "tracks.csv")
    assert 0 < tracks.n_frames < 120
    assert (out / "model.json").is_file() and (out / "recording.rrd").is_file()


@pytest.mark.slow
def test_slow_consumer_drops_frames_and_counts_them(video):
    paths, _ = video
    src = LiveSource(str(paths["video"]), realtime=True).start()
    taken = []
    try:
        while not src.finished:
            f = src.get()
            if f is not None:
                taken.append(f.index)
                time.sleep(0.15)  # three frame intervals at 20 fps
    finally:
        src.stop()
    assert src.frames_read == 120
    assert src.frames_dropped > 40
    assert len(taken) + src.frames_dropped == src.frames_read
    assert taken == sorted(taken)


@pytest.mark.slow
def test_unpaced_file_hands_over_every_frame(video):
    paths, _ = video
    src = LiveSource(str(paths["video"])).start()
    taken = []
    try:
        while len(taken) < 10:
            f = src.get(timeout=5.0)
            assert f is not None
            taken.append(f.index)
            time.sleep(0.05)
    finally:
        src.stop()
    assert taken == list(range(10))
    assert src.frames_dropped == 0


@pytest.mark.slow
def test_lost_source_exits_2_keeping_what_was_recorded(video, tmp_path, capsys):
    """A file that ends before its header's frame count behaves like a lost stream."""
    paths, gt = video
    cap = cv2.VideoCapture(str(paths["video"]))
    avi = tmp_path / "cut.avi"
    w = cv2.VideoWriter(str(avi), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (640, 480))
    while (frame := cap.read())[0]:
        w.write(frame[1])
    w.release()
    data = avi.read_bytes()
    avi.write_bytes(data[: len(data) * 2 // 3])
    out = tmp_path / "out"
    rc = main(["live", str(avi), "--no-viewer", *_args(paths, gt, out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert "ended after" in err[-1] and "of 120 frames" in err[-1]
    tracks = read_tracks(out / "tracks.csv")
    assert 40 < tracks.n_frames < 120
    assert (out / "model.json").is_file() and (out / "recording.rrd").is_file()


@pytest.mark.parametrize("source, message", [("missing.mp4", "video file not found"),
                                             ("57", "cannot open the camera")])
@pytest.mark.slow
def test_missing_source_exits_2_with_one_line(video, tmp_path, capsys, source, message):
    paths, gt = video
    rc = main(["live", source, "--no-viewer", *_args(paths, gt, tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and message in err[0]


@pytest.mark.parametrize("viewer, url, message", [
    ("connect", None, "needs a viewer's gRPC URL"),
    ("window", None, "viewer must be one of"),
])
def test_bad_viewer_settings_are_refused_in_one_line(viewer, url, message):
    """The library's LiveConfig and the stream share one check: an unknown viewer mode,
    or 'connect' without a URL, is a VisionArticError naming what is missing."""
    from vision_artic.core.process_config import LiveConfig, ProcessConfig
    from vision_artic.core.track_config import TrackConfig
    from vision_artic.errors import VisionArticError
    from vision_artic.recording.live import open_viewer_stream

    with pytest.raises(VisionArticError, match=message):
        LiveConfig(ProcessConfig(track=TrackConfig(marker_size_m=0.05)), viewer=viewer,
                   connect_url=url).validate()
    with pytest.raises(VisionArticError, match=message):
        open_viewer_stream(viewer, url)
