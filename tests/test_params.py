"""Declared settings constraints (core.params): one check, one message form, CLI flags."""

from __future__ import annotations

import dataclasses
import importlib
import pkgutil
from dataclasses import dataclass
from numbers import Integral, Real
from typing import ClassVar

import pytest

import vision_artic
from vision_artic.core.params import (
    POSITIVE,
    Interval,
    Options,
    ParameterError,
    Validated,
)


@dataclass
class _Toy(Validated):
    rate: float = 1.0
    mode: str = "a"
    count: int | None = None

    _parameter_constraints: ClassVar = {
        "rate": [POSITIVE], "mode": [Options(("a", "b"))],
        "count": [None, Interval(Integral, 1, 10)],
    }


@pytest.mark.parametrize("kw, message", [
    (dict(rate=0.0), "_Toy.rate must be a number > 0, got 0.0"),
    (dict(rate=float("nan")), "_Toy.rate must be a number > 0, got nan"),
    (dict(rate=True), "_Toy.rate must be a number > 0, got True"),
    (dict(mode="c"), "_Toy.mode must be one of 'a', 'b', got 'c'"),
    (dict(count=11), "_Toy.count must be an integer in [1, 10] or None, got 11"),
    (dict(count=2.0), "_Toy.count must be an integer in [1, 10] or None, got 2.0"),
])
def test_one_message_form(kw, message):
    _Toy().validate()
    _Toy(count=3).validate()
    with pytest.raises(ParameterError) as info:
        _Toy(**kw).validate()
    assert str(info.value) == message
    assert info.value.owner == "_Toy" and info.value.field == next(iter(kw))


def test_a_field_without_a_constraint_is_a_bug():
    @dataclass
    class Bad(Validated):
        x: float = 1.0
        y: float = 2.0
        _parameter_constraints: ClassVar = {"x": [Interval(Real, 0, None)]}

    with pytest.raises(TypeError, match="Bad.y declares no constraint"):
        Bad().validate()


def _settings_classes() -> list[type]:
    for info in pkgutil.walk_packages(vision_artic.__path__, "vision_artic."):
        if info.name.startswith(("vision_artic.cli", "vision_artic.__main__")):
            continue
        importlib.import_module(info.name)

    def subclasses(c):
        for s in c.__subclasses__():
            yield s
            yield from subclasses(s)
    return [c for c in subclasses(Validated) if c.__module__.startswith("vision_artic.")]


def test_every_settings_field_is_declared_and_defaults_pass():
    """Every settings dataclass of the package declares each of its fields, and its
    defaults pass its own check."""
    classes = _settings_classes()
    assert len(classes) >= 6, classes
    for cls in classes:
        names = {f.name for f in dataclasses.fields(cls)}
        declared = set(cls._parameter_constraints)
        nested = {f.name for f in dataclasses.fields(cls)
                  if f.name not in declared and f.default_factory is not dataclasses.MISSING}
        assert names - declared <= nested, (cls.__name__, names - declared - nested)
        assert declared <= names, (cls.__name__, declared - names)
        if not names & {"track", "process", "marker_size_m"}:  # those need a marker size
            cls().validate()


def test_the_cli_names_the_option_of_a_bad_setting(capsys, tmp_path):
    """A library ParameterError reaches the user as the subcommand's option."""
    from vision_artic.cli.main import main

    tracks = tmp_path / "t.csv"
    tracks.write_text("frame,timestamp,marker_id,x,y,z,qx,qy,qz,qw\n")
    code = main(["learn", str(tracks), "-o", str(tmp_path / "m.json"), "--folds", "1"])
    err = capsys.readouterr().err
    assert code == 2 and "--folds must be an integer >= 2, got 1" in err, err
