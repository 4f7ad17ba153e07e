"""Declared constraints on settings, checked one way with one message form.

Every settings dataclass of the package derives from :class:`Validated` and declares a
constraint for each of its fields in ``_parameter_constraints`` (modelled on
scikit-learn's estimators)::

    @dataclass
    class Config(Validated):
        fps: float | None = None
        _parameter_constraints: ClassVar = {"fps": [None, Interval(Real, 0, None, "neither")]}

``validate()`` checks every field against its constraints (a field passes if any one of
its constraints accepts it) and raises :class:`ParameterError`, naming the settings
class and field in the library's terms: ``TrackConfig.fps must be a number > 0 or None,
got -1``. The command line maps the field to its option (``cli.main``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping
from numbers import Integral, Real
from typing import Any, ClassVar

from vision_artic.errors import VisionArticError


class ParameterError(VisionArticError):
    """A setting outside its constraints.

    Attributes
    ----------
    owner : str
        Name of the settings class, e.g. ``"TrackConfig"``.
    field : str
        The field, e.g. ``"fps"``.
    requirement : str
        What the field must be and what it was: ``"must be a number > 0, got -1"``.
    """

    def __init__(self, owner: str, field: str, requirement: str) -> None:
        self.owner, self.field, self.requirement = owner, field, requirement
        super().__init__(f"{owner}.{field} {requirement}")


class Constraint:
    """One accepted kind of value; ``describe()`` reads after "must be"."""

    def accepts(self, value: Any) -> bool:  # pragma: no cover - interface
        raise NotImplementedError

    def describe(self) -> str:  # pragma: no cover - interface
        raise NotImplementedError


@dataclasses.dataclass(frozen=True)
class Interval(Constraint):
    """A finite number of ``kind`` (``Integral`` or ``Real``) between ``lo`` and ``hi``
    (None: unbounded); ``closed`` is "both", "left", "right" or "neither"."""

    kind: type
    lo: float | None
    hi: float | None
    closed: str = "both"

    def accepts(self, value: Any) -> bool:
        if isinstance(value, bool) or not isinstance(value, self.kind):
            return False
        if not math.isfinite(value):
            return False
        left = self.closed in ("both", "left")
        right = self.closed in ("both", "right")
        if self.lo is not None and (value < self.lo or (not left and value == self.lo)):
            return False
        return not (self.hi is not None
                    and (value > self.hi or (not right and value == self.hi)))

    def describe(self) -> str:
        noun = "an integer" if self.kind is Integral else "a number"
        lo_op = ">=" if self.closed in ("both", "left") else ">"
        hi_op = "<=" if self.closed in ("both", "right") else "<"
        if self.lo is not None and self.hi is not None:
            lb = "[" if lo_op == ">=" else "("
            rb = "]" if hi_op == "<=" else ")"
            return f"{noun} in {lb}{self.lo:g}, {self.hi:g}{rb}"
        if self.lo is not None:
            return f"{noun} {lo_op} {self.lo:g}"
        if self.hi is not None:
            return f"{noun} {hi_op} {self.hi:g}"
        return noun


@dataclasses.dataclass(frozen=True)
class Options(Constraint):
    """One of a fixed set of values."""

    values: tuple

    def accepts(self, value: Any) -> bool:
        return isinstance(value, (str, int, float, bool)) and value in self.values

    def describe(self) -> str:
        return "one of " + ", ".join(repr(v) for v in self.values)


@dataclasses.dataclass(frozen=True)
class InstanceOf(Constraint):
    """An instance of ``kind`` (bool counts as bool only)."""

    kind: type | tuple[type, ...]
    name: str = ""

    def accepts(self, value: Any) -> bool:
        if isinstance(value, bool) and self.kind not in (bool, object):
            return False
        return isinstance(value, self.kind)

    def describe(self) -> str:
        if self.name:
            return self.name
        kinds = self.kind if isinstance(self.kind, tuple) else (self.kind,)
        return " or ".join(f"a {k.__name__}" for k in kinds)


@dataclasses.dataclass(frozen=True)
class Satisfies(Constraint):
    """Any value for which ``check`` returns True, described by ``description``."""

    check: Callable[[Any], bool]
    description: str

    def accepts(self, value: Any) -> bool:
        try:
            return bool(self.check(value))
        except (TypeError, ValueError, KeyError, AttributeError):
            return False

    def describe(self) -> str:
        return self.description


#: Shorthands used across the package.
BOOL = InstanceOf(bool, "True or False")
POSITIVE = Interval(Real, 0, None, "neither")
NON_NEGATIVE = Interval(Real, 0, None, "left")
FRACTION = Interval(Real, 0, 1, "both")
POSITIVE_INT = Interval(Integral, 1, None, "left")
NON_NEGATIVE_INT = Interval(Integral, 0, None, "left")
INT = Interval(Integral, None, None)
TEXT = InstanceOf(str, "a text")


def describe(constraints: Iterable[Constraint | None]) -> str:
    """``"a number > 0 or None"`` for a field's list of constraints."""
    parts = ["None" if c is None else c.describe() for c in constraints]
    nones = [p for p in parts if p == "None"]
    return " or ".join([p for p in parts if p != "None"] + nones[:1])


def check_value(owner: str, field: str, value: Any,
                constraints: Iterable[Constraint | None]) -> None:
    """Raise :class:`ParameterError` unless one of ``constraints`` accepts ``value``
    (``None`` in the list accepts None)."""
    constraints = list(constraints)
    for c in constraints:
        if (c is None and value is None) or (c is not None and c.accepts(value)):
            return
    raise ParameterError(owner, field, f"must be {describe(constraints)}, got {value!r}")


class Validated:
    """Mixin of the settings dataclasses: ``validate()`` checks each field against
    ``_parameter_constraints`` and then ``_check_together()`` (relations between fields);
    nested settings (a field holding a :class:`Validated`) are validated too."""

    _parameter_constraints: ClassVar[Mapping[str, list]] = {}

    def validate(self) -> None:
        """Check every setting; :class:`ParameterError` naming the first bad one."""
        owner = type(self).__name__
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if f.name not in self._parameter_constraints and callable(
                    getattr(value, "validate", None)):
                value.validate()  # nested settings check themselves
                continue
            if f.name not in self._parameter_constraints:
                raise TypeError(f"{owner}.{f.name} declares no constraint")
            check_value(owner, f.name, value, self._parameter_constraints[f.name])
        self._check_together()

    def _check_together(self) -> None:
        """Checks across fields; subclasses raise :meth:`fail`."""

    def fail(self, field: str, requirement: str) -> ParameterError:
        """A :class:`ParameterError` for ``field`` of this settings class."""
        return ParameterError(type(self).__name__, field, requirement)
