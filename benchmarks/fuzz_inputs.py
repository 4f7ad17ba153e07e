"""Mutation fuzzing of every command's input files: exit 0 or 2, never anything else.

Seed inputs are made first (a rendered 1 s video with its calibration as OpenCV YAML,
OpenCV XML and ROS camera_info; its tracks and recording; a synthetic drawer's tracks,
model and TUM files; ROS 1 and ROS 2 bags; a batch list file). Each case mutates one
input, seeded: truncated at a random offset, bytes flipped, a line deleted, duplicated or
swapped with another, a number replaced by nan / inf / 1e300 / text / nothing; binary
inputs also zero-length or replaced by text. The command then runs on it in a worker
process (``vision_artic.cli.main.main``, its file descriptors 1 and 2 captured, so that
what C libraries print counts too).

A case is ``0`` (exit 0), ``2`` (exit 2 and exactly one line on stderr besides the project's
own log records and reports (:data:`OWN_LINES`): ``vision-artic CMD: error: ...``, no
traceback) or ``other``: any other exit
status, an exception, a crash of the worker (a signal), a case running past
``--timeout``, or exit 2 with more than that one line (a library's output leaking).
The table per command is printed at the end, then the first ``other`` cases.

    python benchmarks/fuzz_inputs.py [--cases 2200] [--seed 0] [--only track,learn]
    python benchmarks/fuzz_inputs.py --baseline /work/main   # another checkout's code
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from measurements import Section, add_write_flag

REPO = Path(__file__).resolve().parents[1]
#: The environment before this process imported vision_artic (whose io package sets
#: OpenCV's log variables): the workers start with it, so that --baseline runs the other
#: code as it would run by itself.
ENV = dict(os.environ)

#: Share of the cases per (command, input) group; scaled to ``--cases``.
GROUPS = {
    "track:calib-yaml": 300, "track:calib-xml": 120, "track:calib-ros": 120,
    "track:video": 120, "track:marker-sizes": 60, "learn:tracks": 250, "learn:tum": 50,
    "convert:tum": 150, "convert:ros1": 100, "convert:ros2": 100, "evaluate:model": 250,
    "export:model": 200, "inspect:rrd": 150, "batch:list": 20, "live:video": 40,
    "process:calib-yaml": 40, "calibrate:images": 30,
}
NUMBER = re.compile(rb"-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")
REPLACEMENTS = [b"nan", b"NaN", b"inf", b"-inf", b"Infinity", b"1e300", b"-1e300", b"abc",
                b"", b"0", b"-1"]
DICT = "DICT_APRILTAG_36h11"
#: Lines of the project's own on stderr besides the error: log records, batch's and
#: live's reports.
OWN_LINES = ("WARNING ", "INFO ", "DEBUG ", "ERROR ", "wrote ", "live: ")


# --------------------------------------------------------------------------- mutations


def mutate_text(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    """One seeded mutation of a text file: (its name, the new bytes)."""
    kind = rng.choice(["truncate", "flip", "delete-line", "duplicate-line", "swap-lines",
                       "number", "number", "number"])
    lines = data.split(b"\n")
    if kind == "truncate":
        return kind, data[:rng.randrange(max(len(data), 1))]
    if kind == "flip":
        b = bytearray(data)
        for _ in range(rng.randint(1, 4)):
            if b:
                b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        return kind, bytes(b)
    if kind == "delete-line" and len(lines) > 1:
        del lines[rng.randrange(len(lines))]
        return kind, b"\n".join(lines)
    if kind == "duplicate-line" and lines:
        i = rng.randrange(len(lines))
        lines.insert(i, lines[i])
        return kind, b"\n".join(lines)
    if kind == "swap-lines" and len(lines) > 1:
        i, j = rng.sample(range(len(lines)), 2)
        lines[i], lines[j] = lines[j], lines[i]
        return kind, b"\n".join(lines)
    numbers = list(NUMBER.finditer(data))
    if not numbers:
        return "truncate", data[:len(data) // 2]
    m = rng.choice(numbers)
    new = rng.choice(REPLACEMENTS)
    return f"number->{new.decode() or 'empty'}", data[:m.start()] + new + data[m.end():]


def mutate_binary(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    """One seeded mutation of a binary file."""
    kind = rng.choice(["truncate", "truncate", "flip", "flip", "zero-length", "text",
                       "delete-chunk", "duplicate-chunk"])
    n = len(data)
    if kind == "truncate":
        return kind, data[:rng.randrange(max(n, 1))]
    if kind == "flip":
        b = bytearray(data)
        for _ in range(rng.randint(1, 16)):
            b[rng.randrange(n)] ^= 1 << rng.randrange(8)
        return kind, bytes(b)
    if kind == "zero-length":
        return kind, b""
    if kind == "text":
        return kind, b"this is a text file, not what its name says\n" * rng.randint(1, 50)
    i = rng.randrange(n)
    j = min(n, i + rng.randint(1, 4096))
    if kind == "delete-chunk":
        return kind, data[:i] + data[j:]
    return kind, data[:j] + data[i:]


# --------------------------------------------------------------------------- seed inputs


def make_seeds(root: Path) -> dict[str, Path]:
    """The valid inputs every case starts from (made with the installed package)."""
    import numpy as np

    sys.path.insert(0, str(REPO / "tests"))
    from test_cli_learn import _drawer_tracks
    from test_rosbag import write_bag

    from vision_artic.cli.main import main
    from vision_artic.io.tracks import write_tracks

    s: dict[str, Path] = {}
    mw = root / "mw"
    assert main(["render", "microwave", "-o", str(mw), "--seconds", "1", "--width", "320",
                 "--height", "180"]) == 0
    s["video"], s["calib-yaml"] = mw / "video.mp4", mw / "calib.yaml"
    assert main(["track", str(s["video"]), "--calib", str(s["calib-yaml"]), "--dict", DICT,
                 "--marker-size", "0.05", "-o", str(root / "mw_tracks.csv"), "--rrd",
                 str(root / "mw.rrd"), "--no-progress"]) == 0
    s["rrd"] = root / "mw.rrd"
    import cv2

    from vision_artic.io.calibration import read_calibration

    cam = read_calibration(s["calib-yaml"])
    fs = cv2.FileStorage(str(root / "calib.xml"), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", cam.width)
    fs.write("image_height", cam.height)
    fs.write("camera_matrix", cam.camera_matrix)
    fs.write("distortion_coefficients", cam.dist_coeffs.reshape(1, -1))
    fs.release()
    s["calib-xml"] = root / "calib.xml"
    K, D = cam.camera_matrix.ravel(), cam.dist_coeffs.ravel()
    s["calib-ros"] = root / "camera_info.yaml"
    s["calib-ros"].write_text("\n".join([
        f"image_width: {cam.width}", f"image_height: {cam.height}", "camera_name: cam",
        "camera_matrix:", "  rows: 3", "  cols: 3",
        "  data: [" + ", ".join(f"{v:.6f}" for v in K) + "]", "distortion_model: plumb_bob",
        "distortion_coefficients:", "  rows: 1", f"  cols: {D.size}",
        "  data: [" + ", ".join(f"{v:.6f}" for v in D) + "]", ""]))
    tracks = _drawer_tracks(n=40)
    s["tracks"] = root / "drawer.csv"
    write_tracks(s["tracks"], tracks)
    s["model"] = root / "drawer.json"
    assert main(["learn", str(s["tracks"]), "-o", str(s["model"]), "--repeats", "1",
                 "--no-progress"]) == 0
    for m in (3, 7):
        sel = tracks.marker == m
        rows = np.column_stack([tracks.time[sel], tracks.position[sel], tracks.quat_xyzw[sel]])
        (root / f"body{m}.txt").write_text(
            "# timestamp tx ty tz qx qy qz qw\n"
            + "\n".join(" ".join(f"{v:.9g}" for v in r) for r in rows) + "\n")
    s["tum-a"], s["tum-b"] = root / "body3.txt", root / "body7.txt"
    rng = np.random.default_rng(0)
    s["ros1"] = root / "poses.bag"
    write_bag(s["ros1"], "ros1", rng)
    s["ros2"] = root / "poses_ros2"
    write_bag(s["ros2"], "sqlite3", rng)
    s["charuco"] = REPO / "calib" / "charuco_720p"
    s["list"] = root / "videos.txt"
    s["list"].write_text(f"# one video\n{s['video']} marker-sizes=0=0.05,1=0.06 dict={DICT}\n")
    return s


# --------------------------------------------------------------------------- cases


def make_cases(seeds: dict[str, Path], root: Path, n_total: int, seed: int,
               only: set[str] | None) -> list[dict]:
    """Every case's mutated input written under ``root/cases``; the list of cases."""
    rng = random.Random(seed)
    scale = n_total / sum(GROUPS.values())
    cases = []
    for group, share in GROUPS.items():
        command, what = group.split(":")
        if only and command not in only:
            continue
        for k in range(max(1, round(share * scale))):
            d = root / "cases" / f"{group.replace(':', '_')}_{k}"
            d.mkdir(parents=True)
            out = d / "out"
            argv, mutation = _case(command, what, seeds, d, out, rng)
            cases.append({"id": len(cases), "group": group, "mutation": mutation,
                          "argv": argv, "dir": str(d)})
    return cases


def _write_mutated(src: Path, dst: Path, rng: random.Random, binary: bool) -> str:
    kind, data = (mutate_binary if binary else mutate_text)(src.read_bytes(), rng)
    dst.write_bytes(data)
    return kind


def _case(command: str, what: str, s: dict[str, Path], d: Path, out: Path,
          rng: random.Random) -> tuple[list[str], str]:
    track = ["--dict", DICT, "--marker-size", "0.05", "--no-progress"]
    if command == "track":
        video, calib, extra = s["video"], s["calib-yaml"], []
        if what.startswith("calib"):
            calib = d / s[what].name
            mutation = _write_mutated(s[what], calib, rng, binary=False)
        elif what == "video":
            video = d / "video.mp4"
            mutation = _write_mutated(s["video"], video, rng, binary=True)
        else:  # marker-sizes: the option's text mutated
            f = d / "sizes.txt"
            f.write_bytes(b"0=0.05,1=0.06")
            mutation = _write_mutated(f, f, rng, binary=False)
            extra = ["--marker-sizes=" + f.read_bytes().decode("utf-8", "replace")]
        return ["track", str(video), "--calib", str(calib), *track, *extra,
                "-o", str(out / "tracks.csv")], mutation
    if command == "learn":
        if what == "tracks":
            src = d / "tracks.csv"
            mutation = _write_mutated(s["tracks"], src, rng, binary=False)
            inputs = [src]
        else:
            a = d / "body3.txt"
            mutation = _write_mutated(s["tum-a"], a, rng, binary=False)
            inputs = [a, s["tum-b"]]
        return ["learn", *map(str, inputs), "-o", str(out / "model.json"), "--repeats", "1",
                "--no-progress"], mutation
    if command == "convert":
        if what == "tum":
            a = d / "body3.txt"
            mutation = _write_mutated(s["tum-a"], a, rng, binary=False)
            inputs = [a, s["tum-b"]]
        elif what == "ros1":
            inputs = [d / "poses.bag"]
            mutation = _write_mutated(s["ros1"], inputs[0], rng, binary=True)
        else:
            bag = d / "poses_ros2"
            shutil.copytree(s["ros2"], bag)
            if rng.random() < 0.5:
                mutation = "metadata:" + _write_mutated(
                    s["ros2"] / "metadata.yaml", bag / "metadata.yaml", rng, binary=False)
            else:
                db = next(p for p in bag.iterdir() if p.suffix == ".db3")
                mutation = "db3:" + _write_mutated(db, db, rng, binary=True)
            inputs = [bag]
        return ["convert", *map(str, inputs), "-o", str(out / "tracks.csv")], mutation
    if command in ("evaluate", "export"):
        model = d / "model.json"
        mutation = _write_mutated(s["model"], model, rng, binary=False)
        if command == "evaluate":
            return ["evaluate", str(model), str(s["tracks"])], mutation
        return ["export", str(model), "-o", str(out / "object.urdf")], mutation
    if command == "process":
        calib = d / "calib.yaml"
        mutation = _write_mutated(s["calib-yaml"], calib, rng, binary=False)
        return ["process", str(s["video"]), "--calib", str(calib), *track, "--repeats", "1",
                "-o", str(out)], mutation
    if command == "calibrate":
        views = d / "views"
        shutil.copytree(s["charuco"], views)
        victim = rng.choice(sorted(views.iterdir()))
        mutation = _write_mutated(victim, victim, rng, binary=True)
        return ["calibrate", str(views), "-o", str(out / "cam.yaml"), "--squares", "5x7",
                "--square-size", "0.04", "--marker-size", "0.03", "--dict", "DICT_6X6_250",
                "--no-progress"], mutation
    if command == "inspect":
        rrd = d / "rec.rrd"
        mutation = _write_mutated(s["rrd"], rrd, rng, binary=True)
        return ["inspect", str(rrd), "--json"], mutation
    if command == "batch":
        lst = d / "videos.txt"
        mutation = _write_mutated(s["list"], lst, rng, binary=False)
        return ["batch", str(lst), "-o", str(out), "--calib", str(s["calib-yaml"]), *track,
                "--workers", "1", "--repeats", "1"], mutation
    if command == "live":
        video = d / "video.mp4"
        mutation = _write_mutated(s["video"], video, rng, binary=True)
        return ["live", str(video), "--calib", str(s["calib-yaml"]), *track, "--no-viewer",
                "-o", str(out), "--repeats", "1"], mutation
    raise ValueError(command)


# --------------------------------------------------------------------------- running


def classify(rc: object, err: str, command: str) -> str:
    """``"0"``, ``"2"`` or ``"other"`` (see the module docstring)."""
    if rc == 0:
        return "0" if "Traceback" not in err else "other"
    if rc != 2 or "Traceback" in err:
        return "other"
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith(OWN_LINES)]
    ok = len(lines) == 1 and lines[0].startswith(f"vision-artic {command}: ")
    return "2" if ok else "other"


def worker(cases_file: Path, results_file: Path) -> None:
    """Run the cases of ``cases_file`` not yet in ``results_file``, appending results."""
    import logging

    from vision_artic.cli.main import main

    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    cases = json.loads(cases_file.read_text())
    done = set()
    if results_file.exists():
        done = {json.loads(ln)["id"] for ln in results_file.read_text().splitlines() if ln}
    with open(results_file, "a") as res:
        for c in cases:
            if c["id"] in done or c.get("skip"):
                continue
            d = Path(c["dir"])
            sys.stdout.flush()
            sys.stderr.flush()
            saved = os.dup(1), os.dup(2)
            fo = os.open(d / "stdout", os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
            fe = os.open(d / "stderr", os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
            os.dup2(fo, 1)
            os.dup2(fe, 2)
            t0 = time.perf_counter()
            try:
                rc: object = main(c["argv"])
            except SystemExit as exc:
                rc = exc.code
            except BaseException:  # noqa: BLE001 - counted as "other"
                import traceback

                traceback.print_exc()
                rc = "exception"
            finally:
                sys.stdout.flush()
                sys.stderr.flush()
                os.dup2(saved[0], 1)
                os.dup2(saved[1], 2)
                for f in (fo, fe, *saved):
                    os.close(f)
            err = (d / "stderr").read_text(errors="replace")
            res.write(json.dumps({"id": c["id"], "rc": rc, "err": err[-3000:],
                                  "s": round(time.perf_counter() - t0, 2)}) + "\n")
            res.flush()
            shutil.rmtree(d / "out", ignore_errors=True)


def run_all(cases: list[dict], root: Path, baseline: str | None, timeout: float) -> dict:
    """Run the cases in worker processes (restarted after a crash or a timeout)."""
    cases_file, results_file = root / "cases.json", root / "results.jsonl"
    cases_file.write_text(json.dumps(cases))
    extra: dict[int, dict] = {}
    env = dict(ENV)
    cmd = [sys.executable, __file__, "--worker", str(cases_file), str(results_file)]
    if baseline:
        cmd += ["--code", str(Path(baseline).resolve())]
    while True:
        n_before = _count(results_file)
        proc = subprocess.Popen(cmd, env=env, start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        last, t_last = n_before, time.monotonic()
        while proc.poll() is None:
            time.sleep(0.5)
            n = _count(results_file)
            if n != last:
                last, t_last = n, time.monotonic()
            elif time.monotonic() - t_last > timeout:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
                break
        done = _done_ids(results_file) | set(extra)
        pending = [c for c in cases if c["id"] not in done]
        if not pending:
            break
        if proc.returncode == 0:
            break
        stuck = pending[0]  # the case the worker was on
        why = ("timeout" if proc.returncode == -signal.SIGKILL
               else f"worker died (status {proc.returncode})")
        extra[stuck["id"]] = {"id": stuck["id"], "rc": why, "err": ""}
        with open(results_file, "a") as res:
            res.write(json.dumps(extra[stuck["id"]]) + "\n")
        # processes the case started (a Dask cluster) die with the session
        with _suppress():
            os.killpg(proc.pid, signal.SIGKILL)
    return {r["id"]: r for r in (json.loads(ln) for ln in
                                 results_file.read_text().splitlines() if ln)}


class _suppress:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> bool:
        return exc[0] is not None and issubclass(exc[0], OSError)  # type: ignore[arg-type]


def _count(path: Path) -> int:
    return path.read_text().count("\n") if path.exists() else 0


def _done_ids(path: Path) -> set[int]:
    return {json.loads(ln)["id"] for ln in path.read_text().splitlines() if ln} if (
        path.exists()) else set()


def report(cases: list[dict], results: dict) -> int:
    """Print the table per command and the first ``other`` cases; returns their count."""
    from common import table

    by_cmd: dict[str, dict[str, int]] = {}
    others = []
    for c in cases:
        r = results.get(c["id"], {"rc": "missing", "err": ""})
        cmd = c["argv"][0]
        k = classify(r["rc"], r["err"], cmd)
        row = by_cmd.setdefault(c["group"], {"0": 0, "2": 0, "other": 0})
        row[k] += 1
        if k == "other":
            others.append((c, r))
    rows = [[g, sum(v.values()), v["0"], v["2"], v["other"]] for g, v in by_cmd.items()]
    tot = [sum(r[i] for r in rows) for i in range(1, 5)]
    print(table([*rows, ["total", *tot]], ["command:input", "cases", "exit 0", "exit 2",
                                           "other"]))
    for c, r in others[:15]:
        tail = " | ".join(r["err"].strip().splitlines()[-3:])[:300]
        print(f"\nother: {c['group']} {c['mutation']} -> {r['rc']}: {c['dir']}\n  {tail}")
    return len(others)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", type=int, default=2200, help="about how many cases (default 2200)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--only", help="commands to fuzz, comma-separated (default all)")
    p.add_argument("--timeout", type=float, default=120.0,
                   help="seconds a case may run (default 120)")
    p.add_argument("--baseline", metavar="DIR",
                   help="run the commands with the vision_artic package of another checkout")
    p.add_argument("--keep", metavar="DIR", help="work in DIR and keep it (default: a temp dir)")
    add_write_flag(p)
    args = p.parse_args()
    page = Section("fuzz_inputs", args)
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="fuzz_inputs_"))
    if root.exists() and any(root.iterdir()):
        shutil.rmtree(root)
    root.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    try:
        seeds = make_seeds(root / "seeds")
        only = set(args.only.split(",")) if args.only else None
        cases = make_cases(seeds, root, args.cases, args.seed, only)
        print(f"{len(cases)} cases (seed {args.seed}) of "
              f"{args.baseline or 'this working tree'}'s code", flush=True)
        results = run_all(cases, root, args.baseline, args.timeout)
        n_other = report(cases, results)
        print(f"\n{time.perf_counter() - t0:.0f} s")
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
    page.write()
    return 1 if n_other else 0


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        if "--code" in sys.argv:  # another checkout's package instead of the installed one
            code = sys.argv[sys.argv.index("--code") + 1]
            sys.meta_path[:] = [f for f in sys.meta_path if not str(
                getattr(f, "__module__", "")).startswith("__editable__")]
            sys.path.insert(0, code)
        worker(Path(sys.argv[2]), Path(sys.argv[3]))
        sys.exit(0)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.exit(main())
