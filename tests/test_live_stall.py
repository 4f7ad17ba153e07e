"""`vision-artic live --stall-timeout S` on an MJPEG HTTP stream that pauses: a pause
longer than S writes the outputs and exits 2 with one line; a shorter one goes on."""

from __future__ import annotations

import http.server
import json
import socketserver
import threading
import time
from pathlib import Path

import cv2
import pytest

from vision_artic.cli.main import main
from vision_artic.io.tracks import read_tracks

N_BEFORE, N_AFTER = 20, 20


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A 2 s microwave at 480x270, 20 fps, and its frames as JPEG."""
    from vision_artic.cli.render import render_to_folder
    from vision_artic.render.settings import RenderSettings

    st = RenderSettings(width=480, height=270, fps=20.0, seconds=2.0, seed=1, supersample=1)
    paths = render_to_folder("microwave", tmp_path_factory.mktemp("stall"), st, progress=False)
    cap = cv2.VideoCapture(str(paths["video"]))
    jpgs = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        jpgs.append(cv2.imencode(".jpg", frame)[1].tobytes())
    gt = json.loads(paths["ground_truth"].read_text())
    return paths, gt, jpgs


class _Stream:
    """An HTTP server of one multipart MJPEG stream: ``N_BEFORE`` frames, a pause of
    ``pause_s`` seconds, ``N_AFTER`` frames, then the end of the connection."""

    def __init__(self, jpgs: list[bytes], pause_s: float) -> None:
        frames = jpgs[:N_BEFORE + N_AFTER]
        self.stop = stop = threading.Event()

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802 - the http.server API
                self.send_response(200)
                self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
                self.end_headers()
                try:
                    for i, jpg in enumerate(frames):
                        if i == N_BEFORE and stop.wait(pause_s):
                            return  # the test is over
                        self.wfile.write(b"--frame\r\nContent-Type: image/jpeg\r\n"
                                         b"Content-Length: %d\r\n\r\n" % len(jpg) + jpg + b"\r\n")
                        self.wfile.flush()
                        time.sleep(0.05)
                except OSError:  # the client went away
                    pass

            def log_message(self, *args: object) -> None:
                pass

        self.server = socketserver.TCPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/stream.mjpg"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.stop.set()
        self.server.shutdown()
        self.server.server_close()


def _frames(video: Path) -> int:
    cap = cv2.VideoCapture(str(video))
    n = 0
    while cap.read()[0]:
        n += 1
    return n


def _run(scene, pause_s: float, timeout_s: float, out: Path, capsys) -> tuple[int, str]:
    paths, gt, jpgs = scene
    sizes = ",".join(f"{k}={v}" for k, v in gt["marker_sizes"].items())
    stream = _Stream(jpgs, pause_s)
    try:
        code = main(["live", stream.url, "--calib", str(paths["calib"]), "--dict",
                     gt["dictionary"], "--marker-sizes", sizes, "-o", str(out), "--no-viewer",
                     "--repeats", "1", "--no-progress", "--stall-timeout", str(timeout_s)])
    finally:
        stream.close()
    return code, capsys.readouterr().err


@pytest.mark.slow
def test_a_stall_longer_than_the_timeout_writes_the_outputs_and_exits_2(scene, tmp_path,
                                                                       capsys):
    code, err = _run(scene, pause_s=30.0, timeout_s=1.5, out=tmp_path / "out", capsys=capsys)
    errors = [ln for ln in err.splitlines() if "error:" in ln]
    assert code == 2 and "Traceback" not in err
    assert len(errors) == 1 and "delivered no frame for" in errors[0], err
    assert "--stall-timeout 1.5" in errors[0]
    # what was recorded before the stall is written, whole (and nothing after it: the run
    # did not wait for the stream to come back)
    assert 0 < _frames(tmp_path / "out" / "video.mp4") <= N_BEFORE  # (a stream may drop some)
    tracks = read_tracks(tmp_path / "out" / "tracks.csv")
    assert len(tracks) > 0 and tracks.frame.max() < N_BEFORE
    assert (tmp_path / "out" / "recording.rrd").stat().st_size > 0


@pytest.mark.slow
def test_a_stream_back_within_the_timeout_goes_on(scene, tmp_path, capsys):
    code, err = _run(scene, pause_s=1.0, timeout_s=4.0, out=tmp_path / "out", capsys=capsys)
    # the stream ends by closing the connection: lost, but after every frame it sent
    assert code == 2 and "Traceback" not in err
    assert "delivered no frame" not in err and "stopped delivering" in err, err
    assert N_BEFORE < _frames(tmp_path / "out" / "video.mp4") <= N_BEFORE + N_AFTER
    tracks = read_tracks(tmp_path / "out" / "tracks.csv")
    assert tracks.frame.max() >= N_BEFORE  # frames after the pause were tracked


@pytest.mark.parametrize("value", ["0", "-1", "nan"])
def test_bad_stall_timeout_is_refused_in_one_line(scene, tmp_path, capsys, value):
    paths, gt, _ = scene
    code = main(["live", str(paths["video"]), "--calib", str(paths["calib"]), "--dict",
                 gt["dictionary"], "--marker-size", "0.05", "-o", str(tmp_path), "--no-viewer",
                 f"--stall-timeout={value}"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "--stall-timeout must be" in err
