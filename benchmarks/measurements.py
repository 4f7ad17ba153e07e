"""The measurements page (docs/measurements.md): each benchmark writes its own section.

A section is the text between ``<!-- begin NAME -->`` and ``<!-- end NAME -->``; a
benchmark replaces it at the end of its run with what it printed, the command line, the
date and the commit, unless run with ``--no-write``. The page is replaced atomically.
"""

from __future__ import annotations

import argparse
import datetime
import fcntl
import hashlib
import io
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

#: The repository root and the page the benchmarks write.
REPO = Path(__file__).resolve().parents[1]
PAGE = REPO / "docs" / "measurements.md"


def begin_marker(name: str) -> str:
    """The line that opens section ``name``."""
    return f"<!-- begin {name} -->"


def end_marker(name: str) -> str:
    """The line that closes section ``name``."""
    return f"<!-- end {name} -->"


def replace_section(page: str, name: str, body: str) -> str:
    """``page`` with the text between section ``name``'s markers replaced by ``body``;
    a page without that section gets it appended under a heading ``## name``.

    Raises ValueError when the markers are there but out of order or repeated.
    """
    begin, end = begin_marker(name), end_marker(name)
    block = f"{begin}\n{body.strip()}\n{end}"
    n_begin, n_end = page.count(begin), page.count(end)
    if n_begin == 0 and n_end == 0:
        return f"{page.rstrip()}\n\n## {name}\n\n{block}\n"
    if n_begin != 1 or n_end != 1 or page.index(begin) > page.index(end):
        raise ValueError(f"{name}: the page's section markers are repeated or out of order")
    head, rest = page.split(begin, 1)
    _, tail = rest.split(end, 1)
    return head + block + tail


def commit_label(repo: Path = REPO) -> str:
    """The short commit of ``repo``'s HEAD, with ``+ changes`` when the package or the
    benchmarks differ from it; ``unknown commit`` outside a git checkout."""
    try:
        sha = subprocess.run(["git", "-C", str(repo), "rev-parse", "--short", "HEAD"],
                             check=True, capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(repo), "status", "--porcelain", "--",
                                "vision_artic", "benchmarks"],
                               check=True, capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown commit"
    return f"{sha} + changes" if dirty else sha


def write_section(name: str, markdown: str, command: str, *, page: Path = PAGE,
                  when: datetime.datetime | None = None, commit: str | None = None) -> None:
    """Replace section ``name`` of ``page`` by ``markdown`` under a line naming the
    command that produced it, the UTC date and the commit (atomic; concurrent writers
    of one page are serialised by a lock)."""
    from vision_artic.io.atomic import write_text_atomic  # not at import: fuzz_inputs' ENV

    when = when or datetime.datetime.now(datetime.UTC)
    commit = commit or commit_label()
    stamp = (f"Measured {when:%Y-%m-%d %H:%M} UTC at commit {commit} by "
             f"`{command}`:")
    body = f"{stamp}\n\n{markdown.strip()}\n"
    key = hashlib.sha1(str(page.resolve()).encode()).hexdigest()[:12]
    lock_path = Path(tempfile.gettempdir()) / f"vision_artic_measurements_{key}.lock"
    with open(lock_path, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        text = page.read_text(encoding="utf-8") if page.exists() else "# Measurements\n"
        write_text_atomic(page, replace_section(text, name, body))


def fenced(text: str) -> str:
    """``text`` as a markdown code block (a benchmark's plain text tables)."""
    return f"```\n{text.strip()}\n```"


def add_write_flag(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add ``--no-write`` (do not rewrite the benchmark's section of the page)."""
    p.add_argument("--no-write", action="store_true",
                   help=f"do not write this run's tables into {PAGE.relative_to(REPO)}")
    return p


def command_line(argv: list[str] | None = None) -> str:
    """The command that ran this benchmark, as typed from the repository root."""
    argv = sys.argv if argv is None else argv
    script = Path(argv[0])
    try:
        script = script.resolve().relative_to(REPO)
    except ValueError:
        pass
    return shlex.join(["python", str(script), *argv[1:]])


class _Tee(io.TextIOBase):
    """A text stream writing to ``stream`` and keeping a copy."""

    def __init__(self, stream) -> None:
        self.stream = stream
        self.copy = io.StringIO()

    def write(self, s: str) -> int:
        self.copy.write(s)
        return self.stream.write(s)

    def flush(self) -> None:
        self.stream.flush()


class Section:
    """What a benchmark prints from now on, kept for its section of the page.

    Start it after parsing the arguments (``Section("track_speed", args)``) and call
    :meth:`write` at the end of the run: the printed text goes into the page, as a code
    block unless ``markdown`` (the script prints markdown itself), unless
    ``args.no_write``.
    """

    def __init__(self, name: str, args: argparse.Namespace, *, page: Path = PAGE,
                 markdown: bool = False) -> None:
        self.name = name
        self.markdown = markdown
        self.enabled = not getattr(args, "no_write", False)
        self.page = page
        self._tee = _Tee(sys.stdout)
        sys.stdout = self._tee

    def text(self) -> str:
        """Everything printed since the section started."""
        return self._tee.copy.getvalue()

    def write(self) -> None:
        """Stop keeping the output and write it into the page (unless disabled)."""
        if sys.stdout is self._tee:
            sys.stdout = self._tee.stream
        if self.enabled:
            text = self.text() if self.markdown else fenced(self.text())
            write_section(self.name, text, command_line(), page=self.page)
            print(f"(section {self.name} written to {self.page})", file=sys.stderr)
