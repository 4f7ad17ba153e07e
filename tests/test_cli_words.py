"""The command line's own words: "did you mean" for dictionary names and subcommands,
each dictionary listed once, required options marked in --help, calibration views
named by their file."""

from __future__ import annotations

import pytest

from vision_artic.cli.main import main
from vision_artic.core.dictionaries import dictionary_names, get_dictionary
from vision_artic.errors import VisionArticError


def test_dictionary_names_list_each_dictionary_once():
    names = dictionary_names()
    assert len({n.upper() for n in names}) == len(names)
    assert "DICT_APRILTAG_36h11" in names and "DICT_APRILTAG_36H11" not in names
    assert "DICT_4X4_50" in names
    # both spellings are still accepted
    get_dictionary("DICT_APRILTAG_36H11")
    get_dictionary("apriltag_36h11")


def test_unknown_dictionary_suggests_the_closest():
    with pytest.raises(VisionArticError, match="did you mean DICT_4X4_50") as exc:
        get_dictionary("DICT_4X4_5O")
    text = str(exc.value)
    assert "\n" not in text and text.upper().count("APRILTAG_36H11") == 1
    with pytest.raises(VisionArticError) as exc:
        get_dictionary("qwertyuiop")
    assert "did you mean" not in str(exc.value)


def test_unknown_dictionary_on_the_command_line(tmp_path, capsys):
    rc = main(["track", "x.mp4", "--calib", "c.yaml", "--dict", "DICT_APRILTAG_36h1",
               "--marker-size", "0.05", "-o", str(tmp_path / "t.csv")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert "did you mean DICT_APRILTAG_36h11?" in err[0]


def test_unknown_subcommand_suggests_the_closest(capsys):
    assert main(["proces", "video.mp4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "did you mean 'process'?" in err[0]
    assert main(["-v", "evalute"]) == 2
    assert "did you mean 'evaluate'?" in capsys.readouterr().err
    assert main(["zzzz"]) == 2
    err = capsys.readouterr().err
    assert "did you mean" not in err and "commands: calibrate" in err


def test_help_marks_required_options(capsys):
    assert main(["process", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "output folder (required)" in out
    assert "(required unless --marker-sizes" in out       # --marker-size
    assert main(["calibrate", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "side of a chessboard square, metres (required)" in out


@pytest.mark.real
def test_views_named_by_their_file(data_dir, tmp_path, capsys):
    imgs = str(data_dir / "opencv_aruco" / "img_0[0-3].jpg")
    rc = main(["calibrate", imgs, "-o", str(tmp_path / "c.yaml"), "--square-size", "0.04",
               "--marker-size", "0.02", "--dict", "DICT_6X6_250"])
    out = capsys.readouterr().out
    assert rc == 0
    (line,) = [s for s in out.splitlines() if s.startswith("per-view RMS")]
    assert "img_00.jpg" in line and "frame " not in line


def test_unknown_option_suggests_the_closest(capsys):
    assert main(["process", "v.mp4", "--calib", "c.yaml", "-o", "out",
                 "--marker-szie", "0.05"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--marker-szie" in err[0]
    assert "did you mean --marker-size?" in err[0]
    assert main(["learn", "t.csv", "-o", "m.json", "--zzzzzz"]) == 2
    err = capsys.readouterr().err
    assert "unrecognized arguments: --zzzzzz" in err and "did you mean" not in err
