"""`vision-artic batch` when the machine fails it: the disk fills while one video is being
written (the failing video reported in one line, the finished ones kept) and the Dask
scheduler is killed mid-batch (one line, summary.csv intact, a rerun resumes)."""

from __future__ import annotations

import builtins
import csv
import errno
import io
import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
from child_process import module_command
from distributed import Client, LocalCluster
from distributed.diagnostics.plugin import WorkerPlugin

from vision_artic.cli.main import main
from vision_artic.io.model_file import read_model_dict
from vision_artic.io.tracks import read_tracks
from vision_artic.recording.reader import read_recording_summary

pytestmark = pytest.mark.slow

SCENES = ("microwave", "garage_door")


@pytest.fixture(scope="module")
def videos(batch_videos) -> dict[str, Path]:
    """Two 2-second 480x270 renders (one rotational link each), in folders of their
    scene's name, all files named video.mp4 (conftest.py's batch_videos, shared)."""
    assert tuple(batch_videos) == SCENES
    return batch_videos


def _list_file(paths: list[Path], listing: Path) -> Path:
    lines = []
    for d in paths:
        gt = json.loads((d / "ground_truth.json").read_text())
        sizes = ",".join(f"{k}={v}" for k, v in gt["marker_sizes"].items())
        lines.append(f"{d / 'video.mp4'} marker-sizes={sizes}")
    listing.write_text("\n".join(lines) + "\n")
    return listing


def _batch_args(listing: Path, out: Path, calib: Path, *extra: str) -> list[str]:
    return ["batch", str(listing), "-o", str(out), "--calib", str(calib), "--marker-size",
            "0.06", "--repeats", "1", "--no-progress", "--uncertainty-boot", "0", *extra]


def _summary(out: Path) -> dict[str, dict]:
    with open(out / "summary.csv", newline="") as fh:
        return {Path(r["video"]).parent.name: r for r in csv.DictReader(fh)}


def _check_outputs(folder: Path) -> None:
    read_tracks(folder / "tracks.csv")
    read_model_dict(folder / "model.json")
    read_recording_summary(folder / "recording.rrd")


class _FullDisk:
    """A file open for writing on a full disk: every write fails with ENOSPC."""

    def __init__(self, fh) -> None:
        self._fh = fh

    def write(self, data) -> int:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def __getattr__(self, name: str):
        return getattr(self._fh, name)

    def __enter__(self) -> _FullDisk:
        return self

    def __exit__(self, *exc) -> None:
        self._fh.close()


def test_disk_full_while_writing_one_video(videos, tmp_path, capsys, monkeypatch):
    """Every file written into garage_door's output folder fails as on a full disk."""
    real_open = io.open

    def full_for_garage(file, mode="r", *args, **kwargs):
        fh = real_open(file, mode, *args, **kwargs)
        if "garage_door_video" in str(file) and any(c in mode for c in "wax+"):
            return _FullDisk(fh)
        return fh

    monkeypatch.setattr(builtins, "open", full_for_garage)
    monkeypatch.setattr(io, "open", full_for_garage)
    out = tmp_path / "out"
    listing = _list_file([videos[s] for s in SCENES], tmp_path / "videos.txt")
    # workers as threads of this process, so that they see the patched os.fsync
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=":0") as cluster:
        code = main(_batch_args(listing, out, videos["microwave"] / "calib.yaml",
                                "--scheduler", cluster.scheduler_address))
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err, err
    errors = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(errors) == 1 and "No space left on device" in errors[0], err
    rows = _summary(out)
    assert rows["microwave"]["status"] == "done"
    _check_outputs(out / "microwave_video")
    bad = rows["garage_door"]
    assert bad["status"] == "error", bad
    assert "garage_door_video" in bad["error"] and "No space left on device" in bad["error"]
    # nothing half-written of the failed video
    assert not [p for p in (out / "garage_door_video").glob("*") if p.is_file()]


class KillScheduler(WorkerPlugin):
    """SIGKILLs the scheduler process as the worker starts its second task."""

    def __init__(self, pid: int):
        self.pid, self.started = pid, 0

    def transition(self, key, start, finish, **kwargs):
        if finish == "executing":
            self.started += 1
            if self.started == 2:
                os.kill(self.pid, signal.SIGKILL)


def _start(module: str, *args: str, log: Path) -> subprocess.Popen:
    """``python -m module args`` in its own session; this test's folder on its path (the
    worker unpickles :class:`KillScheduler` from this module)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")])}
    with open(log, "wb") as fh:
        return subprocess.Popen(module_command(module, *args),
                                stdout=fh, stderr=subprocess.STDOUT, start_new_session=True,
                                env=env)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def test_scheduler_lost_mid_batch_then_a_rerun_resumes(videos, tmp_path):
    third = tmp_path / "microwave_again"  # a third video, so that one is still waiting
    shutil.copytree(videos["microwave"], third)
    listing = _list_file([videos["microwave"], videos["garage_door"], third],
                         tmp_path / "videos.txt")
    calib = videos["microwave"] / "calib.yaml"
    out = tmp_path / "out"
    info = tmp_path / "scheduler.json"
    scheduler = _start("distributed.cli.dask_scheduler", "--port", "0", "--no-dashboard",
                       "--scheduler-file", str(info), log=tmp_path / "scheduler.log")
    worker = None
    try:
        for _ in range(600):
            if info.exists() and info.stat().st_size:
                break
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        worker = _start("distributed.cli.dask_worker", address, "--nthreads", "1",
                        "--no-dashboard", log=tmp_path / "worker.log")
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(1, timeout=60)
            client.register_plugin(KillScheduler(scheduler.pid))
        run = subprocess.run(
            module_command("vision_artic",
                           *_batch_args(listing, out, calib, "--scheduler", address)),
            capture_output=True, text=True, timeout=300)
    finally:
        _stop(scheduler)
        if worker is not None:
            _stop(worker)
    assert scheduler.returncode == -signal.SIGKILL  # the plugin killed it
    errors = [ln for ln in run.stderr.splitlines() if ln.strip()]
    assert run.returncode == 2 and "Traceback" not in run.stderr, run.stderr
    assert len(errors) == 1 and "lost the scheduler" in errors[0], run.stderr
    rows = _summary(out)  # intact: readable, every video in it
    assert rows["microwave"]["status"] == "done"
    assert rows["microwave_again"]["status"] == "cancelled"
    assert rows["garage_door"]["status"] in ("cancelled", "done")
    _check_outputs(out / "microwave_video")

    # the rerun, on a local cluster, processes only what was not done
    assert main(_batch_args(listing, out, calib, "--workers", "1")) == 0
    rows = _summary(out)
    assert rows["microwave"]["status"] == "done (cached)"
    assert rows["microwave_again"]["status"] == "done"
    for name in ("microwave_video", "garage_door_video", "microwave_again_video"):
        _check_outputs(out / name)
