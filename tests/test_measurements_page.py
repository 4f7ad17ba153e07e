"""The benchmarks' page writer (benchmarks/measurements.py): a section's text is replaced
between its markers, the rest of the page kept, a missing section appended."""

from __future__ import annotations

import datetime
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import measurements  # noqa: E402

WHEN = datetime.datetime(2026, 1, 2, 3, 4, tzinfo=datetime.UTC)

PAGE = """# Measurements

## a
Notes on a, kept.

<!-- begin a -->
old a
<!-- end a -->

## b
<!-- begin b -->
old b
<!-- end b -->
tail
"""


def test_replaces_only_its_own_section(tmp_path):
    page = tmp_path / "measurements.md"
    page.write_text(PAGE)
    measurements.write_section("a", "| x |\n|---|\n| 1 |", "python benchmarks/a.py --fast",
                               page=page, when=WHEN, commit="abc1234")
    text = page.read_text()
    assert "old a" not in text and "old b" in text
    assert text.endswith("old b\n<!-- end b -->\ntail\n")
    assert "Notes on a, kept." in text
    assert ("<!-- begin a -->\nMeasured 2026-01-02 03:04 UTC at commit abc1234 by "
            "`python benchmarks/a.py --fast`:\n\n| x |\n|---|\n| 1 |\n<!-- end a -->") in text
    measurements.write_section("a", "second", "cmd", page=page, when=WHEN, commit="c")
    again = page.read_text()
    assert again.count("<!-- begin a -->") == 1 and "second" in again and "| 1 |" not in again
    assert list(tmp_path.iterdir()) == [page]          # no temporary left beside it


def test_missing_section_is_appended(tmp_path):
    page = tmp_path / "measurements.md"
    page.write_text(PAGE)
    measurements.write_section("c", "new", "cmd", page=page, when=WHEN, commit="c")
    text = page.read_text()
    assert text.startswith(PAGE.rstrip()) and text.rstrip().endswith(
        "## c\n\n<!-- begin c -->\nMeasured 2026-01-02 03:04 UTC at commit c by `cmd`:\n\n"
        "new\n<!-- end c -->")


def test_broken_markers_are_refused(tmp_path):
    page = tmp_path / "measurements.md"
    page.write_text("<!-- end a -->\n<!-- begin a -->\n")
    with pytest.raises(ValueError, match="a: the page's section markers"):
        measurements.write_section("a", "x", "cmd", page=page, when=WHEN, commit="c")
    assert page.read_text() == "<!-- end a -->\n<!-- begin a -->\n"


def test_section_keeps_what_the_benchmark_printed(tmp_path, monkeypatch, capsys):
    import argparse

    page = tmp_path / "measurements.md"
    page.write_text(PAGE)
    monkeypatch.setattr(sys, "argv", [str(measurements.REPO / "benchmarks" / "b.py"), "--fast"])
    section = measurements.Section("b", argparse.Namespace(no_write=False), page=page)
    print("row 1\nrow 2")
    section.write()
    assert capsys.readouterr().out == "row 1\nrow 2\n"
    text = page.read_text()
    assert "by `python benchmarks/b.py --fast`:\n\n```\nrow 1\nrow 2\n```\n<!-- end b -->" in text
    off = measurements.Section("a", argparse.Namespace(no_write=True), page=page)
    print("not written")
    off.write()
    assert page.read_text() == text


def test_every_benchmark_writes_its_own_section():
    """Each script of benchmarks/ with a main() starts a Section named after itself and
    writes it, and the page holds that section's markers once."""
    bench = measurements.REPO / "benchmarks"
    page = measurements.PAGE.read_text()
    scripts = [p for p in sorted(bench.glob("*.py")) if "\ndef main(" in p.read_text()]
    assert len(scripts) >= 15
    for p in scripts:
        src = p.read_text()
        assert f'Section("{p.stem}", args' in src and "page.write()" in src, p.name
        assert page.count(measurements.begin_marker(p.stem)) == 1, p.stem
        assert page.count(measurements.end_marker(p.stem)) == 1, p.stem
