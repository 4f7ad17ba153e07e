"""A write error inside rerun's own .rrd writer (its file sink, a Rust thread: not Python's
``open``): ``track --rrd`` and ``process`` exit 2 with one line naming the recording, keep
what was written before (the tracks, the model) and any earlier recording.

The error is real: the commands run with a file-size limit (``RLIMIT_FSIZE``) below the
recording's size, so rerun's writer fails part-way through the file (``EFBIG``), as it
does on a full disk (``ENOSPC``, checked by hand on a small tmpfs: the same exception,
"File-writer thread shut down prematurely", after rerun's own log lines).
"""

from __future__ import annotations

import json
import resource
import subprocess
from pathlib import Path

import pytest
from child_process import cli_command

from vision_artic.io.model_file import read_model_dict
from vision_artic.io.tracks import read_tracks

pytestmark = pytest.mark.slow



def _common(scene: Path) -> list[str]:
    gt = json.loads((scene / "ground_truth.json").read_text())
    sizes = ",".join(f"{k}={v}" for k, v in gt["marker_sizes"].items())
    return ["--calib", str(scene / "calib.yaml"), "--dict", gt["dictionary"],
            "--marker-sizes", sizes, "--no-progress"]


def _run_limited(argv: list[str], max_file_bytes: int) -> subprocess.CompletedProcess:
    """The CLI in a child whose files cannot grow beyond ``max_file_bytes`` (Python
    ignores SIGXFSZ, so the write fails with EFBIG instead of killing the child)."""
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (max_file_bytes, max_file_bytes))

    return subprocess.run(cli_command(*argv), preexec_fn=limit,
                          capture_output=True, text=True, timeout=300)


def _one_error_line(run: subprocess.CompletedProcess, rrd: Path) -> str:
    lines = [ln for ln in run.stderr.splitlines() if ln.strip()]
    assert run.returncode == 2, run.stderr
    assert "Traceback" not in run.stderr and len(lines) == 1, run.stderr
    assert str(rrd) in lines[0] and "File too large" in lines[0], lines[0]
    return lines[0]


def _limit(scene: Path) -> int:
    """A file-size limit above the tracks file, below the recording: the recording embeds
    the whole video (its H.264 samples as they are), the tracks are smaller than it."""
    return (scene / "video.mp4").stat().st_size


def test_track_rrd_write_fails_in_rerun_writer(batch_videos, tmp_path):
    """The tracks file is written whole, the recording fails part-way: exit 2, one line;
    the earlier recording at that path is untouched, no temporary file is left."""
    scene = batch_videos["microwave"]
    limit = _limit(scene)
    rrd = tmp_path / "recording.rrd"
    rrd.write_bytes(b"an earlier recording")
    run = _run_limited(["track", str(scene / "video.mp4"), *_common(scene), "-o",
                        str(tmp_path / "tracks.csv"), "--rrd", str(rrd)], limit)
    _one_error_line(run, rrd)
    assert rrd.read_bytes() == b"an earlier recording"
    assert (tmp_path / "tracks.csv").stat().st_size < limit  # whole, not cut at the limit
    assert read_tracks(tmp_path / "tracks.csv").n_frames > 30
    assert sorted(p.name for p in tmp_path.iterdir()) == ["recording.rrd", "tracks.csv"]


def test_process_rrd_write_fails_in_rerun_writer(batch_videos, tmp_path):
    """``process`` keeps its tracks and model (readable) when its recording fails."""
    scene = batch_videos["microwave"]
    out = tmp_path / "out"
    run = _run_limited(["process", str(scene / "video.mp4"), *_common(scene),
                        "--repeats", "1", "--uncertainty-boot", "0", "-o", str(out)],
                       _limit(scene))
    _one_error_line(run, out / "recording.rrd")
    assert read_tracks(out / "tracks.csv").n_frames > 30
    assert read_model_dict(out / "model.json")["links"]
    assert not (out / "recording.rrd").exists()
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
