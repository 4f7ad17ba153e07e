"""`process` and `track` killed with SIGKILL at seeded random points and as each output's
write begins: every output that exists is whole and readable (atomic writes), and a rerun
finishes."""

from __future__ import annotations

import json
import random
import signal
import subprocess
import time
from pathlib import Path

import pytest
from child_process import cli_command

from vision_artic.io.model_file import read_model_dict
from vision_artic.io.tracks import read_tracks
from vision_artic.recording.reader import read_recording_summary

pytestmark = pytest.mark.slow


#: The outputs of each command and how to read one back.
READERS = {"tracks.csv": read_tracks, "model.json": read_model_dict,
           "recording.rrd": read_recording_summary}


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A 1.5 s microwave at 480x270 (one rotational door)."""
    from vision_artic.cli.render import render_to_folder
    from vision_artic.render.settings import RenderSettings

    st = RenderSettings(width=480, height=270, fps=20.0, seconds=1.5, seed=2, supersample=1)
    paths = render_to_folder("microwave", tmp_path_factory.mktemp("killed"), st, progress=False)
    gt = json.loads(paths["ground_truth"].read_text())
    return paths, gt


def _argv(command: str, scene, out: Path) -> list[str]:
    paths, gt = scene
    sizes = ",".join(f"{k}={v}" for k, v in gt["marker_sizes"].items())
    common = ["--calib", str(paths["calib"]), "--dict", gt["dictionary"], "--marker-sizes",
              sizes, "--no-progress"]
    if command == "process":
        return ["process", str(paths["video"]), *common, "--repeats", "1",
                "--uncertainty-boot", "0", "-o", str(out)]
    return ["track", str(paths["video"]), *common, "-o", str(out / "tracks.csv"), "--rrd",
            str(out / "recording.rrd")]


def _start(argv: list[str]) -> subprocess.Popen:
    return subprocess.Popen(cli_command(*argv),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _kill_when(proc: subprocess.Popen, out: Path, *, after_s: float | None = None,
               temp_of: str | None = None) -> bool:
    """SIGKILL ``proc`` after ``after_s`` seconds, or as soon as a temporary file of the
    output ``temp_of`` appears in ``out``; False when the run ended first."""
    t0 = time.monotonic()
    stem = temp_of.split(".")[0] if temp_of else None
    while proc.poll() is None:
        due = after_s is not None and time.monotonic() - t0 >= after_s
        if stem and out.is_dir():
            due = any(p.name.startswith(f".{stem}.") for p in out.iterdir())
        if due:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            return True
        time.sleep(0.002)
    return False


def _check_outputs(out: Path, outputs: tuple[str, ...]) -> list[str]:
    """Read every output that exists; the names of those that do."""
    found = []
    for name in outputs:
        p = out / name
        if p.exists():
            READERS[name](p)  # raises when not whole
            found.append(name)
    return found


@pytest.mark.parametrize("command, outputs", [
    ("process", ("tracks.csv", "model.json", "recording.rrd")),
    ("track", ("tracks.csv", "recording.rrd")),
])
def test_killed_at_random_points_leaves_whole_outputs_and_a_rerun_finishes(
        scene, tmp_path, command, outputs):
    # a full run: how long it takes, and what it writes
    ref = tmp_path / "ref"
    t0 = time.monotonic()
    proc = _start(_argv(command, scene, ref))
    assert proc.wait() == 0, proc.stderr.read().decode()
    full_s = time.monotonic() - t0
    assert _check_outputs(ref, outputs) == list(outputs)

    rng = random.Random(26)
    out = tmp_path / "out"
    kills = [{"temp_of": name} for name in outputs]  # as each output's write begins
    kills += [{"after_s": rng.uniform(0.3, 1.0) * full_s} for _ in range(2)]
    killed = 0
    for kill in kills:
        proc = _start(_argv(command, scene, out))
        killed += _kill_when(proc, out, **kill)
        _check_outputs(out, outputs)
    assert killed >= len(outputs)  # the kills while writing did happen
    # the rerun after the kills finishes, with every output whole
    proc = _start(_argv(command, scene, out))
    assert proc.wait() == 0, proc.stderr.read().decode()
    assert _check_outputs(out, outputs) == list(outputs)
    assert read_tracks(out / "tracks.csv").frame.tolist() == read_tracks(
        ref / "tracks.csv").frame.tolist()
    # the rerun removed the temporary files the killed runs left
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in ref.iterdir())
