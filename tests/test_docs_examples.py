"""The Python example of docs/api.md runs as printed and learns what its text says."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_api_page_example_runs(tmp_path, monkeypatch, capsys):
    page = (ROOT / "docs" / "api.md").read_text()
    code = re.search(r"```python\n(.*?)```", page, re.S).group(1)
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(code, "docs/api.md", "exec"), namespace)
    model = namespace["model"]
    assert [lk.type for lk in model.links] == ["rotational"] and model.dof == 1
    assert {p.name for p in tmp_path.iterdir()} == {"tracks.csv", "model.json", "door.urdf"}
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("p0-p1 rotational") and out[1].startswith("1 {")
