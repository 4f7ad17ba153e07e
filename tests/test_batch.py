"""`vision-artic batch` on a real Dask LocalCluster with small rendered videos: a bad video
among good ones, resuming, a worker killed mid run, and the inputs' forms (list files,
folders, globs, equal stems)."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import dask
import pytest
from distributed import Client, LocalCluster
from distributed.diagnostics.plugin import WorkerPlugin

from vision_artic.batch import BatchJob, collect_jobs, read_list_file
from vision_artic.batch.inputs import unique_names
from vision_artic.batch.record import keep_earlier_folders
from vision_artic.cli.main import main
from vision_artic.errors import VisionArticError
from vision_artic.io.model_file import read_model_dict

SCENES = ("microwave", "garage_door")


@pytest.fixture(scope="module")
def videos(batch_videos) -> dict[str, Path]:
    """Two 2-second 480x270 renders (one rotational link each), in folders of their
    scene's name, all files named video.mp4 (conftest.py's batch_videos, shared)."""
    assert tuple(batch_videos) == SCENES
    return batch_videos


def _sizes(d: Path) -> str:
    gt = json.loads((d / "ground_truth.json").read_text())
    return ",".join(f"{k}={v}" for k, v in gt["marker_sizes"].items())


def _default_sigint() -> None:
    """In the child before exec: SIGINT at its default, so that Ctrl-C reaches the command
    even when this test run was started in the background (a non-interactive shell starts
    background jobs with SIGINT ignored, and children inherit that)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _list_file(videos: dict[str, Path], path: Path, extra: tuple[str, ...] = ()) -> Path:
    lines = [f"{d / 'video.mp4'} marker-sizes={_sizes(d)}" for d in videos.values()]
    path.write_text("# two scenes\n" + "\n".join([*lines, *extra]) + "\n")
    return path


def _batch(inputs: list, out: Path, calib: Path, *extra: str) -> list[str]:
    return ["batch", *map(str, inputs), "-o", str(out), "--calib", str(calib),
            "--marker-size", "0.06", "--repeats", "1", "--no-progress",
            "--uncertainty-boot", "0", *extra]


@pytest.fixture(scope="module")
def done_batch(videos, tmp_path_factory) -> Path:
    """One finished batch over both videos (``videos.txt`` and ``out/``), run once for the
    tests that start from finished outputs: copy it, do not change it."""
    root = tmp_path_factory.mktemp("done_batch")
    listing = _list_file(videos, root / "videos.txt")
    assert main(_batch([listing], root / "out", videos["microwave"] / "calib.yaml")) == 0
    return root


def _copy_done(done: Path, tmp_path: Path) -> tuple[Path, Path]:
    """A copy of ``done_batch``'s list file and outputs in ``tmp_path``."""
    shutil.copytree(done / "out", tmp_path / "out")
    shutil.copy2(done / "videos.txt", tmp_path / "videos.txt")
    return tmp_path / "videos.txt", tmp_path / "out"


def _summary(out: Path) -> list[dict]:
    with open(out / "summary.csv", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.slow
def test_bad_video_gets_its_row_and_exit_2_the_others_done(videos, tmp_path, capsys):
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(os.urandom(4000))
    listing = _list_file(videos, tmp_path / "videos.txt", (str(bad),))
    out = tmp_path / "out"
    assert main(_batch([listing], out, videos["microwave"] / "calib.yaml",
                       "--workers", "2")) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "1 of 3 videos had bad input" in err
    rows = _summary(out)
    assert [r["video"] for r in rows] == [str(videos[s] / "video.mp4") for s in SCENES] + [
        str(bad)]
    for r, scene in zip(rows, SCENES, strict=False):
        assert (r["status"], r["parts"], r["links"], r["dof"], r["frames"]) == (
            "done", "2", "1", "1", "60"), (scene, r)
        folder = out / f"{scene}_video"  # equal stems told apart by their folder
        assert read_model_dict(folder / "model.json")["links"][0]["type"] == r["types"]
        assert (folder / "tracks.csv").stat().st_size > 0
        assert (folder / "recording.rrd").stat().st_size > 0
    assert rows[0]["types"] == "rotational"  # the microwave's door (2 s of the garage door's
    # panel, still on its straight rail, are prismatic)
    assert rows[2]["status"] == "error" and "broken.mp4" in rows[2]["error"]
    md = (out / "summary.md").read_text()
    assert "2 done, 1 error" in md and md.count("| done |") == 2


@pytest.mark.slow
def test_second_run_skips_complete_videos(videos, done_batch, tmp_path, capsys):
    listing, out = _copy_done(done_batch, tmp_path)
    calib = videos["microwave"] / "calib.yaml"
    first = {r["video"]: r for r in _summary(out)}
    mw = out / "microwave_video"
    # a run killed before the recording: that video is processed again, the other skipped
    (mw / "recording.rrd").unlink()
    stamp = (out / "garage_door_video" / "model.json").stat().st_mtime_ns
    capsys.readouterr()
    assert main(_batch([listing], out, calib)) == 0
    rows = {r["video"]: r for r in _summary(out)}
    gd, mwv = str(videos["garage_door"] / "video.mp4"), str(videos["microwave"] / "video.mp4")
    assert rows[gd]["status"] == "done (cached)" and rows[mwv]["status"] == "done"
    assert rows[gd]["seconds"] == first[gd]["seconds"]  # the first run's row, kept
    assert (out / "garage_door_video" / "model.json").stat().st_mtime_ns == stamp
    assert (mw / "recording.rrd").is_file()
    # alone, the microwave's stem is its name, but it keeps the folder it has
    one = tmp_path / "one.txt"
    one.write_text(listing.read_text().splitlines()[1] + "\n")
    assert main(_batch([one], out, calib)) == 0
    assert [r["status"] for r in _summary(out)] == ["done (cached)"]
    assert "[microwave_video/](microwave_video/)" in (out / "summary.md").read_text()
    # and a new video of that name does not take it
    other = BatchJob("/elsewhere/video.mp4", "microwave_video")
    assert keep_earlier_folders([other], out)[0].name == "microwave_video-2"
    # other settings are not the same outputs: processed again
    assert main(_batch([one], out, calib, "--max-view-angle", "70")) == 0
    assert [r["status"] for r in _summary(out)] == ["done"]


@pytest.mark.slow
def test_ctrl_c_cancels_and_keeps_finished_videos(videos, done_batch, tmp_path):
    listing, out = _copy_done(done_batch, tmp_path)
    calib = videos["microwave"] / "calib.yaml"
    shutil.rmtree(out / "garage_door_video")  # the microwave is done, the garage door not
    # Ctrl-C at a terminal interrupts the whole process group: the command and its workers
    proc = subprocess.Popen([sys.executable, "-m", "vision_artic", *_batch([listing], out,
                                                                           calib)],
                            start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint)
    deadline = time.monotonic() + 120
    while not (out / "garage_door_video").is_dir():  # its process has started
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err, err
    rows = {r["video"]: r["status"] for r in _summary(out)}
    assert rows[str(videos["microwave"] / "video.mp4")] == "done (cached)"
    # cancelled, unless it finished in the instant before
    assert rows[str(videos["garage_door"] / "video.mp4")] in ("cancelled", "done")


class KillOnce(WorkerPlugin):
    """Kills its worker process a tenth of a second into the first task it runs, once per
    marker file (created when it strikes). A whole second let a 2-second video's task
    finish first now and then (the worker then died idle and no video failed)."""

    def __init__(self, marker: str):
        self.marker = marker

    def transition(self, key, start, finish, **kwargs):
        if finish != "executing":
            return
        try:
            os.close(os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            return
        threading.Timer(0.1, os._exit, (1,)).start()


@pytest.mark.parametrize("allowed_failures", [3, 0])
@pytest.mark.slow
def test_worker_killed_mid_run(videos, tmp_path, allowed_failures):
    """The killed worker's video is run again (Dask's allowed failures) or, with none
    allowed, reported as failed; no video is lost either way."""
    marker = tmp_path / "killed"
    out = tmp_path / "out"
    # one task at a time on the worker, so only the running video is on the killed worker
    with dask.config.set({"distributed.scheduler.allowed-failures": allowed_failures,
                          "distributed.scheduler.worker-saturation": 1.0}), \
            LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        client.register_plugin(KillOnce(str(marker)))
        code = main(_batch([_list_file(videos, tmp_path / "videos.txt")], out,
                           videos["microwave"] / "calib.yaml",
                           "--scheduler", cluster.scheduler_address))
    assert marker.exists(), "the plugin killed a worker"
    rows = _summary(out)
    assert len(rows) == 2
    if allowed_failures:
        assert code == 0 and [r["status"] for r in rows] == ["done", "done"]
    else:
        assert code == 1
        assert sorted(r["status"] for r in rows) == ["done", "failed"]
        (failed,) = [r for r in rows if r["status"] == "failed"]
        assert "worker died" in failed["error"]


@pytest.mark.slow
def test_inputs_folders_globs_and_list_lines(videos, tmp_path):
    calib = tmp_path / "cam.yaml"
    shutil.copy(videos["microwave"] / "calib.yaml", calib)
    listing = tmp_path / "l.txt"
    listing.write_text(f"{videos['microwave'] / 'video.mp4'}  # the door\n\n"
                       f"'{videos['garage_door'] / 'video.mp4'}' calib=cam.yaml "
                       "marker-size=0.08 dict=DICT_4X4_50\n")
    mw, gd = read_list_file(listing)
    assert mw.calib is None and mw.marker_size_m is None
    assert (gd.calib, gd.marker_size_m, gd.dictionary) == (str(calib), 0.08, "DICT_4X4_50")
    # a folder, a glob and a list naming the same videos: each once, in order
    root = videos["microwave"].parent
    jobs = collect_jobs([str(videos["microwave"]), str(root / "*" / "video.mp4"), str(listing)])
    assert [j.video for j in jobs] == [str(videos[s] / "video.mp4") for s in SCENES]
    assert [j.name for j in jobs] == ["microwave_video", "garage_door_video"]
    assert jobs[1].marker_size_m is None  # the first mention of a video decides
    with pytest.raises(VisionArticError, match=r"l\.txt:1: 'size=3' is not KEY=VALUE"):
        listing.write_text("a.mp4 size=3\n")
        read_list_file(listing)
    with pytest.raises(VisionArticError, match="marker-size must be a positive"):
        listing.write_text("a.mp4 marker-size=-1\n")
        read_list_file(listing)
    with pytest.raises(VisionArticError, match="matches no file"):
        collect_jobs([str(tmp_path / "*.mkv")])
    (tmp_path / "empty").mkdir()
    with pytest.raises(VisionArticError, match="holds no video"):
        collect_jobs([str(tmp_path / "empty")])


def test_unique_names():
    assert unique_names(["/a/x/v.mp4", "/a/y/v.mp4", "/b/w.avi"]) == ["x_v", "y_v", "w"]
    assert unique_names(["/a/x/v.mp4", "/b/x/v.mp4"]) == ["a_x_v", "b_x_v"]
    assert unique_names(["/a/v.mp4", "/a/v.avi"]) == ["a_v", "a_v-2"]


@pytest.mark.slow
def test_bad_options_exit_2(videos, tmp_path, capsys):
    calib = videos["microwave"] / "calib.yaml"
    assert main(_batch([videos["microwave"]], tmp_path / "o", calib, "--workers", "0")) == 2
    assert main(_batch([videos["microwave"]], tmp_path / "o", calib,
                       "--memory-limit", "lots")) == 2
    assert main(_batch([videos["microwave"]], tmp_path / "o", tmp_path / "none.yaml")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and "--workers" in err[0] and "--memory-limit" in err[1]
    assert "none.yaml" in err[2]
    assert not (tmp_path / "o").exists()
