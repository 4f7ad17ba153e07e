"""The markers of pyproject.toml hold: a test on a whole shipped video is marked ``slow``,
a test on the real data of tests/data is marked ``real``.

Checked on the tests collected with this one (all of them under the README's
``python -m pytest``), through the fixtures each test uses, indirect ones included."""

from __future__ import annotations

#: fixture -> the marker every test using it carries
NEEDS = {"shipped_tracks": "slow", "batch_videos": "slow", "data_dir": "real"}


def unmarked(items) -> list[str]:
    """``"<test id>: <marker>"`` for each item using a fixture of NEEDS without its marker."""
    return [f"{item.nodeid}: {marker}" for item in items
            for fixture, marker in NEEDS.items()
            if fixture in getattr(item, "fixturenames", ()) and
            item.get_closest_marker(marker) is None]


def test_tests_on_whole_videos_and_real_data_are_marked(request):
    assert unmarked(request.session.items) == []
