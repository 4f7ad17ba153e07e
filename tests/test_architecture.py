"""The package's layout holds: floors of the import graph, no cycles, small modules,
file access only in ``io/``, short README (issue 25)."""

from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "vision_artic"

#: Floors of the import graph, bottom first: a module imports only from its own floor
#: or a lower one (and never in a cycle).
FLOORS = [
    {"vision_artic", "errors", "geometry", "progress"},
    {"core"},
    {"io"},
    {"tracking"},
    {"parts"},
    {"learning"},
    {"refine"},
    {"export", "sim", "checks"},
    {"report", "render"},
    {"recording", "printing"},
    {"pipeline"},
    {"batch", "live"},
    {"cli", "__main__"},
]
FLOOR = {p: i for i, names in enumerate(FLOORS) for p in names}
MAX_LINES = 500
README_LINES = 250

#: Calls that open, create, move or delete files: only ``io/`` makes them.
FILE_ACCESS = re.compile(
    r"(?<![\w.])open\(|\.open\(|\.read_text\(|\.write_text\(|\.read_bytes\(|\.write_bytes\("
    r"|cv2\.(imread|imwrite|VideoCapture|VideoWriter|FileStorage)\b|np\.(save|savez|load)\("
    r"|json\.(dump|load)\(|\brr\.save\(|\.save\(|os\.replace\(|\bshutil\.|\.unlink\("
    r"|\.mkdir\(|os\.remove\(|\.touch\(|\.rename\(")
#: Where a file call outside io/ is right, and why.
ALLOWED = {
    ("vision_artic/cli/main.py", "open(os.devnull"),  # silencing a closed pipe
}


def _modules() -> dict[str, Path]:
    out = {}
    for p in PKG.rglob("*.py"):
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


@functools.cache
def _graph() -> nx.DiGraph:
    """The package's import graph, built once (the tests only read it)."""
    mods = _modules()
    G = nx.DiGraph()
    for m, p in mods.items():
        G.add_node(m)
        pkg = m if p.name == "__init__.py" else m.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                subs = [f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in mods]
                targets = subs if len(subs) == len(node.names) else [mod, *subs]
            else:
                continue
            for t in targets:
                if t in mods and t != m:
                    G.add_edge(m, t)
    return G


def _docstring_lines(text: str) -> set[int]:
    """Line numbers of the bare string statements (docstrings) of a module."""
    out: set[int] = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) \
                and isinstance(node.value.value, str):
            out.update(range(node.lineno, node.end_lineno + 1))
    return out


def _package(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "vision_artic"


def test_no_import_cycles():
    """Also imports under TYPE_CHECKING and inside functions count."""
    cycles = list(nx.simple_cycles(_graph()))
    assert cycles == [], cycles[:5]


def test_every_package_has_a_floor_and_imports_only_below_it():
    G = _graph()
    assert {_package(m) for m in G} <= set(FLOOR), {_package(m) for m in G} - set(FLOOR)
    up = [(a, b) for a, b in G.edges
          if FLOOR[_package(b)] > FLOOR[_package(a)]]
    assert up == [], up


def test_shared_types_import_no_stage():
    G = _graph()
    core = [m for m in G if _package(m) == "core"]
    below = {p for f in FLOORS[:2] for p in f}
    bad = [(a, b) for a in core for b in G.successors(a) if _package(b) not in below]
    assert bad == [], bad


def test_no_module_is_over_the_size_limit():
    sizes = {str(p.relative_to(ROOT)): len(p.read_text().splitlines())
             for p in PKG.rglob("*.py")}
    big = {p: n for p, n in sizes.items() if n > MAX_LINES}
    assert big == {}, big


def test_only_io_opens_files():
    found = []
    for p in PKG.rglob("*.py"):
        rel = str(p.relative_to(ROOT))
        if rel.startswith("vision_artic/io/"):
            continue
        text = p.read_text()
        prose = _docstring_lines(text)
        for i, line in enumerate(text.splitlines(), 1):
            code = line.split("#", 1)[0]
            if i not in prose and FILE_ACCESS.search(code) and not any(rel == a and s in code
                                                    for a, s in ALLOWED):
                found.append(f"{rel}:{i}: {line.strip()}")
    assert found == [], "\n".join(found)


def test_the_readme_is_a_short_users_page():
    assert len((ROOT / "README.md").read_text().splitlines()) < README_LINES


@pytest.mark.parametrize("pattern", [
    r"\d+(\.\d+)?\s*(ms|s)\b.*\b(against|vs\.?|→|->)\s*\d",  # before -> after timings
    r"\bmeasured\b.*\d+(\.\d+)?\s*(%|ms|x\b|mm|°)",
])
def test_no_benchmark_figures_in_docstrings_or_comments(pattern):
    rx = re.compile(pattern)
    found = []
    for p in PKG.rglob("*.py"):
        for i, line in enumerate(p.read_text().splitlines(), 1):
            if rx.search(line):
                found.append(f"{p.relative_to(ROOT)}:{i}: {line.strip()}")
    assert found == [], "\n".join(found)
