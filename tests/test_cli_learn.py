"""`vision-artic learn` and `evaluate` on the command line: bad inputs exit 2 with
their one-line message; a good run writes a MODEL.json valid per the contract."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vision_artic.cli.main import main
from vision_artic.core.tracks import Tracks
from vision_artic.io.model_file import read_model_dict, validate_model_dict
from vision_artic.io.tracks import write_tracks

HEADER = "frame,time,marker,tx,ty,tz,qx,qy,qz,qw\n"


def _drawer_tracks(n: int = 60, seed: int = 0, markers=(3, 7)) -> Tracks:
    """Marker ``markers[0]`` fixed, ``markers[1]`` sliding 0.3 m along a tilted axis."""
    rng = np.random.default_rng(seed)
    axis = np.array([1.0, 0.2, 0.1]) / np.linalg.norm([1.0, 0.2, 0.1])
    q = 0.15 - 0.15 * np.cos(np.linspace(0, 2 * np.pi, n))
    rot = Rotation.from_euler("xyz", [0.3, -0.2, 0.1])
    base = np.array([0.1, -0.05, 1.2])
    p_fixed = np.tile(base, (n, 1))
    p_move = base + rot.apply(np.array([0.0, 0.2, 0.0]) + q[:, None] * axis)
    pos = np.vstack([p_fixed, p_move]) + rng.normal(0, 0.001, (2 * n, 3))
    quat = np.tile(rot.as_quat(), (2 * n, 1))
    frame = np.tile(np.arange(n), 2)
    return Tracks(frame=frame, time=frame / 30.0, marker=np.repeat(markers, n), position=pos,
                  quat_xyzw=quat, source="synthetic")


def _run(argv, capsys):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("text, match, flags", [
    ("frame,time,marker,tx,ty\n0,0,1,0,0\n", "missing column.*tz", []),
    # tolerated by default (skipped, normalised; see the tracks reader), refused by --strict
    (HEADER + "0,0,1,nan,0,0,0,0,0,1\n0,0,2,0,0,0,0,0,0,1\n", "row 2.*tx.*NaN", ["--strict"]),
    (HEADER + "0,0,1,0,0,0,0,0,0,2\n0,0,2,0,0,0,0,0,0,1\n", "row 2.*quaternion.*norm 2",
     ["--strict"]),
    (HEADER + "0,0,1,0,0,0,0,0,0,1\n0,0,1,0,0,0,0,0,0,1\n", "duplicate.*frame 0, marker 1", []),
    (HEADER + "".join(f"{i},0,1,0,0,0,0,0,0,1\n" for i in range(10)), "only one marker", []),
    (HEADER + "".join(f"{i},0,{1 + i % 2},0,0,0,0,0,0,1\n" for i in range(10)),
     "only 0 frames where p0 and p1 are both seen; need at least 4", []),
    (HEADER + "".join(f"{i},0,{m},0,0,0,0,0,0,1\n" for i in range(3) for m in (1, 2)),
     "only 3 frames where p0 and p1 are both seen; need at least 4", []),
    (HEADER, "no observations", []),
])
def test_learn_bad_input_exits_2(tmp_path, capsys, text, match, flags):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    code, out, err = _run(["learn", str(p), "-o", str(tmp_path / "m.json"), *flags], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(p) in lines[0], err
    assert re.search(match, lines[0]), lines[0]
    assert not (tmp_path / "m.json").exists()


def test_learn_missing_file(tmp_path, capsys):
    code, _, err = _run(["learn", str(tmp_path / "nope.csv"), "-o", str(tmp_path / "m.json")],
                        capsys)
    assert code == 2 and "nope.csv: input not found" in err


def test_learn_bad_option(tmp_path, capsys):
    write_tracks(tmp_path / "t.csv", _drawer_tracks())
    code, _, err = _run(["learn", str(tmp_path / "t.csv"), "-o", str(tmp_path / "m.json"),
                         "--sigma-position", "0"], capsys)
    assert code == 2 and "--sigma-position must be a number > 0" in err
    for opt, value, msg in [("--folds", "1", "--folds must be an integer >= 2"),
                            ("--likelihood", "exact", "--likelihood must be one of 'max', 'mc'"),
                            ("--max-dof", "4", "--max-dof must be one of 0, 1, 2, 3"),
                            ("--jobs", "0", "--jobs must be")]:
        code, _, err = _run(["learn", str(tmp_path / "t.csv"), "-o", str(tmp_path / "m.json"),
                             opt, value], capsys)
        assert code == 2 and msg in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "m.json").exists()


def test_learn_help_shows_the_config_defaults(capsys):
    from vision_artic.core.selection_config import SelectionConfig

    assert main(["learn", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    d = SelectionConfig()
    assert f"radians (default {d.sigma_orientation})" in text
    assert f"K of the K-fold CV (default {d.folds})" in text
    assert f"(Eq. 2) (default {d.likelihood})" in text


def test_learn_then_evaluate(tmp_path, capsys):
    tr = tmp_path / "t.csv"
    write_tracks(tr, _drawer_tracks())
    model = tmp_path / "m.json"
    code, out, err = _run(["learn", str(tr), "-o", str(model), "--max-dof", "1"], capsys)
    assert code == 0, err
    assert "prismatic" in out and "wrote" in out
    d = read_model_dict(model)
    validate_model_dict(d)
    assert d["format"] == "vision-artic/model" and d["version"] == 1 and d["root"] == "p0"
    assert d["parts"] == [{"id": "p0", "markers": [3]}, {"id": "p1", "markers": [7]}]
    (lk,) = d["links"]
    assert (lk["parent"], lk["child"], lk["type"], lk["dof"]) == ("p0", "p1", "prismatic", 1)
    # the axis in p0's frame is the one the tracks were made with
    axis = np.array([1.0, 0.2, 0.1]) / np.linalg.norm([1.0, 0.2, 0.1])
    assert abs(np.dot(lk["params"]["axis"], axis)) > 0.999
    lo, hi = lk["range"][0]
    assert hi - lo == pytest.approx(0.3, abs=0.01)
    assert lk["error"]["position"] < 0.003
    assert {c["type"] for c in lk["candidates"]} >= {"rigid", "prismatic"}
    assert len(lk["samples"]["q"]) == 25 and len(lk["samples"]["poses"][0]) == 7
    assert "settings" in d and "source" in d

    # another recording of the same object (different noise), markers match
    tr2 = tmp_path / "t2.csv"
    write_tracks(tr2, _drawer_tracks(n=40, seed=5))
    code, out, err = _run(["evaluate", str(model), str(tr2), "--json"], capsys)
    assert code == 0, err
    res = json.loads(out)
    (row,) = res["links"]
    assert {"parent", "child", "n", "position_error", "orientation_error"} <= set(row)
    assert row["n"] == 40 and row["position_error"] < 0.003
    assert row["orientation_error"] < 0.01
    code, out, _ = _run(["evaluate", str(model), str(tr2)], capsys)
    assert code == 0 and "pos err [mm]" in out

    # mismatched markers
    tr3 = tmp_path / "t3.csv"
    write_tracks(tr3, _drawer_tracks(markers=(3, 9)))
    code, _, err = _run(["evaluate", str(model), str(tr3)], capsys)
    assert code == 2 and "p1 (marker 7)" in err and "t3.csv" in err


def test_evaluate_bad_model(tmp_path, capsys):
    tr = tmp_path / "t.csv"
    write_tracks(tr, _drawer_tracks())
    m = tmp_path / "m.json"
    m.write_text("{not json")
    code, _, err = _run(["evaluate", str(m), str(tr)], capsys)
    assert code == 2 and "not valid JSON" in err
    m.write_text(json.dumps({"format": "vision-artic/model", "version": 1,
                             "parts": [{"id": "p0", "markers": [3]}], "root": "p9",
                             "links": []}))
    code, _, err = _run(["evaluate", str(m), str(tr)], capsys)
    assert code == 2 and "root 'p9'" in err
    code, _, err = _run(["evaluate", str(tmp_path / "none.json"), str(tr)], capsys)
    assert code == 2 and "model file not found" in err


def _write_tum(path, t, pos, quat) -> None:
    path.write_text("# timestamp tx ty tz qx qy qz qw\n" + "".join(
        f"{ti:.6f} " + " ".join(f"{v:.6f}" for v in (*p, *q)) + "\n"
        for ti, p, q in zip(t, pos, quat, strict=True)))


def _tum_drawer(tmp_path, with_frame: bool = True):
    """TUM files of the drawer of :func:`_drawer_tracks`: ``frame.txt`` (the fixed body,
    sampled at 30 Hz) and ``drawer.txt`` (at 30 Hz, 4 ms later); stamps as from a bag."""
    tr = _drawer_tracks(n=60)
    paths = []
    for name, m, dt in [("frame", 3, 0.0), ("drawer", 7, 0.004)][0 if with_frame else 1:]:
        sel = tr.marker == m
        p = tmp_path / f"{name}.txt"
        _write_tum(p, 1.7e9 + tr.time[sel] + dt, tr.position[sel], tr.quat_xyzw[sel])
        paths.append(str(p))
    return paths


def test_learn_and_evaluate_tum_files(tmp_path, capsys):
    paths = _tum_drawer(tmp_path)
    model = tmp_path / "m.json"
    code, out, err = _run(["learn", *paths, "-o", str(model), "--max-dof", "1", "--repeats",
                           "1"], capsys)
    assert code == 0, err
    d = read_model_dict(model)
    # bodies become markers 0, 1 in input order; their names (the file stems) name the parts
    assert d["parts"] == [{"id": "p0", "markers": [0], "name": "frame"},
                          {"id": "p1", "markers": [1], "name": "drawer"}]
    (lk,) = d["links"]
    assert lk["type"] == "prismatic" and lk["n"] == 60
    axis = np.array([1.0, 0.2, 0.1]) / np.linalg.norm([1.0, 0.2, 0.1])
    assert abs(np.dot(lk["params"]["axis"], axis)) > 0.999
    code, out, err = _run(["evaluate", str(model), *paths, "--json"], capsys)
    assert code == 0, err
    (row,) = json.loads(out)["links"]
    assert row["n"] == 60 and row["position_error"] < 0.003
    # the same files in the other order: the bodies are found by name, not by input order
    code, out, err = _run(["evaluate", str(model), *paths[::-1], "--json"], capsys)
    assert code == 0, err
    (swapped,) = json.loads(out)["links"]
    assert swapped["position_error"] == pytest.approx(row["position_error"], abs=1e-9)
    # --tolerance below the 4 ms offset: no frame holds both bodies
    code, _, err = _run(["learn", *paths, "-o", str(tmp_path / "m2.json"), "--tolerance",
                         "0.001"], capsys)
    assert code == 2 and "only 0 frames where p0 and p1" in err and paths[0] in err, err
    code, _, err = _run(["learn", *paths, "-o", str(tmp_path / "m2.json"), "--topics", "/a"],
                        capsys)
    assert code == 2 and "--topics applies to ROS bags" in err


def test_learn_one_tum_body_with_static_camera(tmp_path, capsys):
    (drawer,) = _tum_drawer(tmp_path, with_frame=False)
    model = tmp_path / "m.json"
    code, _, err = _run(["learn", drawer, "-o", str(model)], capsys)
    assert code == 2 and drawer in err and "--static-camera" in err, err
    code, out, err = _run(["learn", drawer, "-o", str(model), "--static-camera",
                           "--max-dof", "1", "--repeats", "1"], capsys)
    assert code == 0, err
    d = read_model_dict(model)
    assert d["root"] == "camera"
    assert d["parts"] == [{"id": "camera", "markers": []},
                          {"id": "p0", "markers": [0], "name": "drawer"}]
    (lk,) = d["links"]
    assert (lk["parent"], lk["child"], lk["type"]) == ("camera", "p0", "prismatic")
    # the axis in the fixed frame: the tracks' rotation of the drawer's axis
    rot = Rotation.from_euler("xyz", [0.3, -0.2, 0.1])
    axis = rot.apply(np.array([1.0, 0.2, 0.1]) / np.linalg.norm([1.0, 0.2, 0.1]))
    assert abs(np.dot(lk["params"]["axis"], axis)) > 0.999
    code, out, err = _run(["evaluate", str(model), drawer, "--json"], capsys)
    assert code == 0, err
    (row,) = json.loads(out)["links"]
    assert row["parent"] == "camera" and row["n"] == 60 and row["position_error"] < 0.003
