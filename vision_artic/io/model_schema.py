"""The shape of a MODEL.json checked before anything is built from it.

:func:`check_model_schema` walks the parsed JSON once, before
:func:`vision_artic.io.model_file.validate_model_dict` (which checks the parts, the root,
the links' contract keys, types, ``dof``, ``range`` and ``params`` through each family's
``validate_params``, and the tree, in its own words): every other key the reader uses has
the right JSON type, every number is finite (``null`` only where the writer writes it for
an unknown value), arrays have their shapes (``samples.q``: rows of ``dof`` values;
``samples.poses`` and ``fit.poses``: rows of 7 values, ``[tx, ty, tz, qx, qy, qz, qw]``
with a unit quaternion), ``hyper_params`` have the JSON types of the family's defaults,
and the contract's ``params`` of a type whose family is not installed (``helical``:
``axis``, ``center``, ``pitch``; ``spherical``: ``center``) are checked here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from vision_artic.core.families import families
from vision_artic.errors import VisionArticError

#: Link types this file may name: the contract's, whatever families are installed.
KNOWN_TYPES = ("rigid", "prismatic", "rotational", "helical", "spherical", "lle_gp")
#: Per type, the ``params`` keys the contract requires: "unit3" (a unit 3-vector),
#: "vec3" (a 3-vector, metres) or "number".
REQUIRED_PARAMS: dict[str, dict[str, str]] = {
    "rigid": {},
    "prismatic": {"axis": "unit3"},
    "rotational": {"axis": "unit3", "center": "vec3"},
    "helical": {"axis": "unit3", "center": "vec3", "pitch": "number"},
    "spherical": {"center": "vec3"},
    "lle_gp": {},
}
#: Largest deviation from 1 of a stored unit vector's or quaternion's norm (the writer
#: rounds to 9 significant digits).
UNIT_TOLERANCE = 1e-5
#: Largest whole-number hyper-parameter (RANSAC trials, seeds...) a file may set.
MAX_HYPER_INT = 1_000_000


class ModelSchemaError(VisionArticError):
    """A MODEL.json whose content does not have the shape of the format."""


def check_model_schema(d: object, source: str = "<model>") -> None:
    """Check the types, shapes and numbers of a parsed MODEL.json.

    Parameters
    ----------
    d : object
        What ``json.loads`` gave (NaN and infinities included, as Python's reader lets
        them through).
    source : str
        The file, named first in the message.

    Raises
    ------
    ModelSchemaError
        One line: the file, the JSON path of the first bad value (``links[0].fit.poses[3]``)
        and what it must be.
    """
    _Checker(source).model(d)


def _is_int(x: object) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_number(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


class _Checker:
    def __init__(self, source: str) -> None:
        self.source = source

    def bad(self, where: str, what: str) -> ModelSchemaError:
        return ModelSchemaError(f"{self.source}: {where}: {what}")

    # ---- leaves --------------------------------------------------------------------
    def mapping(self, x: object, where: str) -> Mapping:
        if not isinstance(x, Mapping):
            raise self.bad(where, f"must be an object, got {_kind(x)}")
        return x

    def seq(self, x: object, where: str, n: int | None = None) -> list:
        if not isinstance(x, list):
            raise self.bad(where, f"must be a list, got {_kind(x)}")
        if n is not None and len(x) != n:
            raise self.bad(where, f"must hold {n} values, got {len(x)}")
        return x

    def string(self, x: object, where: str) -> str:
        if not isinstance(x, str):
            raise self.bad(where, f"must be a string, got {_kind(x)}")
        return x

    def integer(self, x: object, where: str, lo: int = 0) -> int:
        if not _is_int(x) or x < lo:
            raise self.bad(where, f"must be a whole number >= {lo}, got {_short(x)}")
        return x

    def number(self, x: object, where: str, null: bool = False) -> None:
        if null and x is None:
            return
        if not _is_number(x):
            what = "a finite number" + (" or null" if null else "")
            raise self.bad(where, f"must be {what}, got {_short(x)}")

    def vector(self, x: object, where: str, n: int, unit: bool = False) -> None:
        v = self.seq(x, where, n)
        for i, e in enumerate(v):
            self.number(e, f"{where}[{i}]")
        if unit and abs(math.sqrt(sum(e * e for e in v)) - 1.0) > UNIT_TOLERANCE:
            raise self.bad(where, f"must have norm 1, got {math.sqrt(sum(e * e for e in v)):.6g}")

    def finite_tree(self, x: object, where: str, depth: int = 0) -> None:
        """Any JSON value whose numbers are finite (nulls allowed), nested at most 8 deep."""
        if depth > 8:
            raise self.bad(where, "nested too deep")
        if isinstance(x, float) and not math.isfinite(x):
            raise self.bad(where, f"must be finite, got {x}")
        if isinstance(x, list):
            for i, e in enumerate(x):
                self.finite_tree(e, f"{where}[{i}]", depth + 1)
        elif isinstance(x, Mapping):
            for k, e in x.items():
                self.finite_tree(e, f"{where}.{k}", depth + 1)

    def boolean(self, x: object, where: str) -> None:
        if not isinstance(x, bool):
            raise self.bad(where, f"must be true or false, got {_short(x)}")

    def poses(self, x: object, where: str, n: int | None = None) -> None:
        rows = self.seq(x, where, n)
        for i, row in enumerate(rows):
            w = f"{where}[{i}]"
            self.vector(row, w, 7)
            q = row[3:]
            norm = math.sqrt(sum(e * e for e in q))
            if abs(norm - 1.0) > UNIT_TOLERANCE:
                raise self.bad(w, f"quaternion (qx, qy, qz, qw) must have norm 1, got {norm:.6g}")

    # ---- the file ------------------------------------------------------------------
    # What validate_model_dict checks (the parts, root, the links' keys, parents, types,
    # dof, range, contract params, cost, error, hyper_params' keys, loop, the tree) is
    # left to it, in its words; here only what it does not check, and what would make it
    # fail other than in our words (a type that cannot be looked up).
    def model(self, d: object) -> None:
        if not isinstance(d, Mapping):
            return
        if "settings" in d:
            s = self.mapping(d["settings"], "settings")
            self.finite_tree(s, "settings")
            if "seed" in s:
                self.integer(s["seed"], "settings.seed")
        if d.get("source") is not None:
            self.string(d["source"], "source")
        links = d.get("links")
        if isinstance(links, list):
            for i, lk in enumerate(links):
                self.link(lk, f"links[{i}]")
        for i, p in enumerate(self.seq(d.get("pairs", []), "pairs")):
            self.pair(p, f"pairs[{i}]")

    def link(self, lk: object, w: str) -> None:
        if not isinstance(lk, Mapping):
            return
        kind = lk.get("type")
        if kind is not None and not isinstance(kind, str):
            raise self.bad(f"{w}.type", f"must be a string, got {_kind(kind)}")
        if kind not in KNOWN_TYPES:
            return
        dof = lk.get("dof")
        dof = dof if _is_int(dof) and 0 <= dof <= 16 else None
        params = lk.get("params")
        if isinstance(params, Mapping):
            required = REQUIRED_PARAMS[kind]
            for key, v in params.items():
                if key not in required:
                    self.finite_tree(v, f"{w}.params.{key}")
            if "quat_xyzw" in params:
                self.vector(params["quat_xyzw"], f"{w}.params.quat_xyzw", 4, unit=True)
            if not _has_family(kind):  # else the family's validate_params checks them
                for key, shape in required.items():
                    if key not in params:
                        raise self.bad(f"{w}.params", f"a {kind} link needs {key!r}")
                    if shape == "number":
                        self.number(params[key], f"{w}.params.{key}")
                    else:
                        self.vector(params[key], f"{w}.params.{key}", 3,
                                    unit=shape == "unit3")
        for j, c in enumerate(self.seq(lk.get("candidates", []), f"{w}.candidates")):
            self.candidate(c, f"{w}.candidates[{j}]")
        if "n" in lk:
            self.integer(lk["n"], f"{w}.n")
        for key in ("sigma_position", "sigma_orientation"):
            if key in lk:
                self.number(lk[key], f"{w}.{key}")
                if lk[key] <= 0:
                    raise self.bad(f"{w}.{key}", f"must be positive, got {lk[key]}")
        if "outlier_ratio" in lk:
            self.number(lk["outlier_ratio"], f"{w}.outlier_ratio")
            if not 0 <= lk["outlier_ratio"] < 1:
                raise self.bad(f"{w}.outlier_ratio", f"must be in [0, 1), got "
                                                     f"{lk['outlier_ratio']}")
        if "position_only" in lk:
            self.boolean(lk["position_only"], f"{w}.position_only")
        if "likelihood" in lk:
            self.string(lk["likelihood"], f"{w}.likelihood")
        if "samples" in lk and dof is not None:
            s = self.mapping(lk["samples"], f"{w}.samples")
            q = self.seq(s.get("q"), f"{w}.samples.q")
            for j, row in enumerate(q):
                self.vector(row, f"{w}.samples.q[{j}]", dof)
            self.poses(s.get("poses"), f"{w}.samples.poses", len(q))
        if "fit" in lk:
            f = self.mapping(lk["fit"], f"{w}.fit")
            if "poses" in f:
                self.poses(f["poses"], f"{w}.fit.poses")
        if isinstance(lk.get("hyper_params"), Mapping):
            self.hyper_params(kind, lk["hyper_params"], f"{w}.hyper_params")
        if lk.get("uncertainty") is not None:
            u = self.mapping(lk["uncertainty"], f"{w}.uncertainty")
            self.finite_tree(u, f"{w}.uncertainty")
        self.number(lk.get("margin_se"), f"{w}.margin_se", null=True)

    def hyper_params(self, kind: str, hp: object, w: str) -> None:
        """Each value of the JSON type of the family's default (an int a whole number in
        ``[0, MAX_HYPER_INT]``, a float positive); keys the family lacks are
        validate_model_dict's."""
        hp = self.mapping(hp, w)
        self.finite_tree(hp, w)

        cls = families().get(kind)
        if cls is None:
            return
        defaults = cls().get_params(deep=False)
        for key, v in hp.items():
            if key not in defaults:
                continue
            d, where = defaults[key], f"{w}.{key}"
            if isinstance(d, bool):
                self.boolean(v, where)
            elif d is None or isinstance(d, int):
                if not (d is None and v is None):
                    self.integer(v, where)
                    if v > MAX_HYPER_INT:
                        raise self.bad(where, f"{v} is beyond {MAX_HYPER_INT}")
            elif isinstance(d, float):  # n_sigma, tolerances: scales, positive
                self.number(v, where)
                if v <= 0:
                    raise self.bad(where, f"must be positive, got {v}")
            elif isinstance(d, tuple | list):
                self.seq(v, where)
            elif isinstance(d, str):
                self.string(v, where)

    def error(self, e: object, w: str) -> None:
        e = self.mapping(e, w)
        for key in ("position", "orientation"):
            self.number(e.get(key), f"{w}.{key}", null=True)

    def candidate(self, c: object, w: str) -> None:
        c = self.mapping(c, w)
        self.string(c.get("type"), f"{w}.type")
        self.integer(c.get("dof"), f"{w}.dof")
        for key in ("cost", "nll", "penalty", "cost_se", "bound", "n_params"):
            self.number(c.get(key), f"{w}.{key}", null=True)
        if c.get("error") is not None:
            self.error(c["error"], f"{w}.error")
        if c.get("failed") is not None:
            self.string(c["failed"], f"{w}.failed")
        if "pruned" in c:
            self.boolean(c["pruned"], f"{w}.pruned")

    def pair(self, p: object, w: str) -> None:
        p = self.mapping(p, w)
        self.string(p.get("a"), f"{w}.a")
        self.string(p.get("b"), f"{w}.b")
        if p.get("best") is not None:
            self.string(p["best"], f"{w}.best")
        if p.get("dof") is not None:
            self.integer(p["dof"], f"{w}.dof")
        for key in ("cost", "tree_weight"):
            self.number(p.get(key), f"{w}.{key}", null=True)
        if "in_tree" in p:
            self.boolean(p["in_tree"], f"{w}.in_tree")
        for j, c in enumerate(self.seq(p.get("candidates", []), f"{w}.candidates")):
            self.candidate(c, f"{w}.candidates[{j}]")


def _has_family(kind: str) -> bool:
    """The link family ``kind`` is installed (its ``validate_params`` checks its params)."""

    return kind in families()


def _kind(x: object) -> str:
    names = {dict: "an object", list: "a list", str: "a string", bool: "true/false",
             int: "a number", float: "a number", type(None): "null"}
    return names.get(type(x), type(x).__name__)


def _short(x: object) -> str:
    text = repr(x)
    return text if len(text) <= 40 else text[:37] + "..."
