"""MODEL.json: the one place a KinematicModel becomes JSON and back (docs/formats.md,
"Model file"); written atomically, read and validated.

Besides the contract's keys each link carries the project's own: ``n`` (common frames),
``sigma_position``, ``sigma_orientation``, ``outlier_ratio``, ``position_only``,
``likelihood``, ``samples`` (``q``: the latent values of
:func:`vision_artic.core.model.latent_grid` over the range, 25 for 1-DOF, a
7 x 7 grid for 2-DOF; ``poses``: their ``parent_T_child`` as [tx, ty, tz, qx, qy, qz,
qw]), ``fit`` (``poses``: the observations the final model was fitted on: :func:`read_model`
restores the parametric models from ``params`` and refits the non-parametric ones on
them, deterministically, without pickles) and
``hyper_params`` (the model's constructor arguments beyond the four above, as
``get_params()`` gives them: RANSAC sizes and seeds, the GP's restarts...; lists stand
for tuples; a file without them rebuilds the models with the learner's defaults). A part
may carry a ``name`` (its bodies' names, see
:func:`vision_artic.core.part_tracks.part_name`); a part without markers (``camera``, a
static camera) is the tracks' fixed frame. Top level:
``settings`` (the learner's configuration), ``source`` (the tracks file) and ``pairs``
(every candidate pair: ``a``, ``b``, the best candidate's ``best`` type, ``dof`` and
``cost``, ``tree_weight``, ``in_tree``, ``candidates``). A closed chain (contract
addition): ``links`` holds more than parts - 1 links; each link that closes a loop has
``"loop": true`` (the others form the spanning tree rooted at ``root``, parents pointing
away from it), and the top-level ``dof`` states the whole mechanism's degrees of freedom
(written for every model; a file without it is read as a tree whose DOF is the sum of
its links'). Numbers of ``range``,
``samples`` and ``fit`` are rounded to 9 significant digits; NaN and infinities are
written as null.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path

import networkx as nx
import numpy as np

from vision_artic.core.candidates import CandidateResult
from vision_artic.core.families import families
from vision_artic.core.json_values import is_number, is_vector
from vision_artic.core.link_model import LinkModel
from vision_artic.core.model import KinematicModel, Link, PairResult
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.errors import VisionArticError
from vision_artic.geometry import from_pq, to_pq
from vision_artic.io.atomic import read_text, write_text_atomic

MODEL_FORMAT = "vision-artic/model"
MODEL_VERSION = 1


# --------------------------------------------------------------------------- writing


def write_model(path: str | os.PathLike, model: KinematicModel) -> None:
    """Write a KinematicModel as MODEL.json, atomically (validated first)."""
    d = model_to_dict(model)
    validate_model_dict(d, str(path))
    write_text_atomic(path, json.dumps(d, indent=1, allow_nan=False) + "\n")


def model_to_dict(model: KinematicModel) -> dict:
    """The MODEL.json dict of CONTRACT.md ("Model file") plus the project's keys."""
    return {
        "format": MODEL_FORMAT, "version": MODEL_VERSION,
        "parts": [part_to_dict(model, p) for p in model.parts],
        "root": model.root,
        "links": [link_to_dict(lk) for lk in model.links],
        "dof": int(model.dof),
        "settings": _jsonable(model.settings),
        "source": model.source,
        "pairs": [pair_to_dict(p) for p in model.pairs],
    }


def part_to_dict(model: KinematicModel, part: str) -> dict:
    """The MODEL.json ``parts`` entry of one part: ``id``, ``markers``, and ``name`` when
    the part has one."""
    d: dict = {"id": part, "markers": [int(m) for m in model.markers[part]]}
    if part in model.names:
        d["name"] = model.names[part]
    return d


#: Constructor arguments every link model has, stored as link keys of their own.
_LINK_KEYS = ("sigma_position", "sigma_orientation", "outlier_ratio", "position_only")


def hyper_params(model: LinkModel) -> dict:
    """A link model's ``get_params()`` without the keys of ``_LINK_KEYS``, JSON-ready."""
    return _jsonable({k: v for k, v in model.get_params(deep=False).items()
                      if k not in _LINK_KEYS})


def link_to_dict(link: Link) -> dict:
    """The MODEL.json entry of one link (contract keys plus ``samples``, ``fit``...)."""
    m = link.model
    q, poses = link.sample_grid()
    loop = {"loop": True} if link.loop else {}
    return {
        "parent": link.parent, "child": link.child, "type": link.type, "dof": link.dof,
        **loop,
        "params": _jsonable(m.params_dict()),
        "range": [[_r(lo), _r(hi)] for lo, hi in link.latent_range],
        "cost": _jsonable(link.cost),
        "error": _jsonable(link.error),
        "candidates": [candidate_to_dict(c) for c in link.candidates],
        "n": int(link.n),
        "sigma_position": float(m.sigma_position),
        "sigma_orientation": float(m.sigma_orientation),
        "outlier_ratio": float(m.outlier_ratio),
        "position_only": bool(m.position_only),
        "likelihood": link.likelihood,
        "samples": {"q": [[_r(v) for v in row] for row in q], "poses": pose_rows(poses)},
        "fit": {"poses": pose_rows(link.fit_poses)},
        "hyper_params": hyper_params(m),
        **uncertainty_keys(link),
    }


def uncertainty_keys(link: Link) -> dict:
    """The link's ``uncertainty`` (when computed), ``margin_se`` and ``close_call`` (when
    there was a runner-up), JSON-ready."""
    from vision_artic.core.candidates import is_close_call
    out: dict = {}
    if link.uncertainty:
        out["uncertainty"] = _jsonable(link.uncertainty)
    if link.margin_se is not None and math.isfinite(link.margin_se):
        out["margin_se"] = round(float(link.margin_se), 3)
        out["close_call"] = is_close_call(link.margin_se)
    return out


def candidate_to_dict(c: CandidateResult) -> dict:
    """The MODEL.json ``candidates`` entry of one cross-validated candidate."""
    d = {"type": c.type, "dof": c.dof, "cost": _finite(c.cost), "nll": _finite(c.nll),
         "penalty": _finite(c.penalty), "cost_se": _finite(c.cost_se),
         "error": {"position": _finite(c.error_position),
                   "orientation": _finite(c.error_orientation)}}
    if c.n_params is not None:
        d["n_params"] = round(float(c.n_params), 3)
    if c.failed is not None:
        d["failed"] = c.failed
    if c.pruned:
        d["pruned"] = True
        d["bound"] = _finite(c.bound)
    return d


def pair_to_dict(p: PairResult) -> dict:
    """The MODEL.json ``pairs`` entry of one candidate pair."""
    b = p.best
    return _jsonable({"a": p.a, "b": p.b, "best": b.type if b else None,
                      "dof": b.dof if b else None, "cost": b.cost if b else None,
                      "tree_weight": p.tree_weight, "in_tree": p.in_tree,
                      "candidates": [candidate_to_dict(c) for c in p.candidates]})


def pose_rows(T: np.ndarray) -> list[list[float]]:
    """(n, 4, 4) -> [[tx, ty, tz, qx, qy, qz, qw], ...] rounded to 9 significant digits."""
    p, q = to_pq(T)
    return [[_r(v) for v in row] for row in np.hstack([p, q])]


def poses_from_rows(rows: list) -> np.ndarray:
    """Inverse of :func:`pose_rows`: (n, 4, 4), quaternions normalised."""
    a = np.asarray(rows, dtype=np.float64).reshape(-1, 7)
    return from_pq(a[:, :3], a[:, 3:] / np.linalg.norm(a[:, 3:], axis=1, keepdims=True))


def _r(x: float, nd: int = 9) -> float:
    return float(f"{float(x):.{nd}g}")


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _jsonable(x):
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


# --------------------------------------------------------------------------- reading


def read_model_dict(path: str | os.PathLike) -> dict:
    """Read and validate MODEL.json; returns the dict. VisionArticError on bad input."""
    p = Path(path)
    text = read_text(p, "model file")
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise VisionArticError(f"{p}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    from vision_artic.io.model_schema import check_model_schema

    check_model_schema(d, str(p))  # types, shapes, finite numbers: before anything is built
    validate_model_dict(d, str(p))
    return d


def read_model(path: str | os.PathLike) -> KinematicModel:
    """Read MODEL.json and rebuild the KinematicModel: each parametric link restored from
    its ``params`` (:meth:`LinkModel.from_params`), the others refitted on the stored
    ``fit`` poses; no pickles."""
    return model_from_dict(read_model_dict(path), source=str(path))


def model_from_dict(d: Mapping, source: str = "<model>") -> KinematicModel:
    """Rebuild a KinematicModel from a validated MODEL.json dict: each link model its
    family can restore from ``params`` is restored exactly (its ``range`` as written, to
    9 digits), the others (LLE/GP) refitted, deterministically, on the observations
    stored under ``fit``; ``source`` names the file in error messages."""
    seed = int(d.get("settings", {}).get("seed", 0))
    links = [_link_from_dict(ld, i, seed, source) for i, ld in enumerate(d["links"])]
    return KinematicModel(parts=[p["id"] for p in d["parts"]],
                          markers={p["id"]: [int(m) for m in p["markers"]] for p in d["parts"]},
                          root=d["root"], links=links, settings=dict(d.get("settings", {})),
                          source=str(d.get("source", "")),
                          pairs=[_pair_from_dict(p) for p in d.get("pairs", [])],
                          names={p["id"]: p["name"] for p in d["parts"] if "name" in p},
                          dof=d.get("dof"))


def _link_from_dict(ld: Mapping, i: int, seed: int, source: str) -> Link:
    if "fit" not in ld or "poses" not in ld["fit"]:
        raise VisionArticError(
            f"{source}: link {i} ({ld['parent']}->{ld['child']}): no 'fit' poses "
            "stored; the model cannot be rebuilt")
    cfg = SelectionConfig(sigma_position=ld.get("sigma_position", 0.01),
                          sigma_orientation=ld.get("sigma_orientation", 0.05),
                          outlier_ratio=ld.get("outlier_ratio", 0.05),
                          position_only=bool(ld.get("position_only", False)), seed=seed)
    cls = families()[ld["type"]]
    model = cls.from_config(int(ld["dof"]), cfg)
    if "hyper_params" in ld:
        model.set_params(**{k: tuple(v) if isinstance(v, list) else v
                            for k, v in ld["hyper_params"].items()})
    T = poses_from_rows(ld["fit"]["poses"])
    restored = cls.from_params(ld["params"], np.asarray(ld["range"], dtype=np.float64),
                               len(T), init=model.get_params(deep=False))
    if restored is not None:
        model = restored
    else:
        with np.errstate(all="ignore"):
            model.fit(T)
    return Link(parent=ld["parent"], child=ld["child"], model=model,
                cost=_number(ld.get("cost")), error=dict(ld.get("error", {})),
                candidates=[candidate_from_dict(c) for c in ld.get("candidates", [])],
                n=int(ld.get("n", len(T))), fit_poses=T, likelihood=ld.get("likelihood", "max"),
                loop=bool(ld.get("loop", False)),
                uncertainty=dict(ld["uncertainty"]) if ld.get("uncertainty") else None,
                margin_se=(None if ld.get("margin_se") is None else float(ld["margin_se"])))


def candidate_from_dict(c: Mapping) -> CandidateResult:
    """A CandidateResult from its MODEL.json entry (null numbers become NaN)."""
    err = c.get("error") or {}
    return CandidateResult(type=str(c["type"]), dof=int(c["dof"]), cost=_number(c.get("cost")),
                           nll=_number(c.get("nll")), penalty=_number(c.get("penalty")),
                           error_position=_number(err.get("position")),
                           error_orientation=_number(err.get("orientation")),
                           n_params=c.get("n_params"), failed=c.get("failed"),
                           pruned=bool(c.get("pruned", False)), bound=_number(c.get("bound")),
                           cost_se=_number(c.get("cost_se")))


def _pair_from_dict(p: Mapping) -> PairResult:
    candidates = [candidate_from_dict(c) for c in p.get("candidates", [])]
    best = None
    if p.get("best") is not None:
        best = next((c for c in candidates if (c.type, c.dof) == (p["best"], p.get("dof"))),
                    None)
        if best is None:  # a file without the pair's candidates
            best = CandidateResult(type=str(p["best"]), dof=int(p.get("dof") or 0),
                                   cost=_number(p.get("cost")))
    tw = p.get("tree_weight")
    return PairResult(a=str(p["a"]), b=str(p["b"]), best=best,
                      tree_weight=None if tw is None else float(tw),
                      in_tree=bool(p.get("in_tree", False)), candidates=candidates)


def _number(x: object) -> float:
    return math.nan if x is None else float(x)


# --------------------------------------------------------------------------- validation


def validate_model_dict(d: object, source: str = "<model>") -> None:
    """Check a MODEL.json dict against the contract; VisionArticError naming the problem.

    Link types are those of :data:`vision_artic.core.families.LINK_MODELS`; each
    family checks its ``dof`` (``cls.dofs``) and ``params`` (``cls.validate_params``).
    The links without ``"loop": true`` must form a spanning tree pointing away from the
    root; loop links join two parts by a pair no other link joins, and need ``dof``.
    """
    def bad(msg: str) -> VisionArticError:
        return VisionArticError(f"{source}: {msg}")

    if not isinstance(d, Mapping):
        raise bad("top level must be a JSON object")
    if d.get("format") != MODEL_FORMAT:
        raise bad(f"'format' must be {MODEL_FORMAT!r}, got {d.get('format')!r}")
    if d.get("version") != MODEL_VERSION:
        raise bad(f"unsupported 'version' {d.get('version')!r} "
                  f"(this reads version {MODEL_VERSION})")
    for key in ("parts", "root", "links"):
        if key not in d:
            raise bad(f"missing key {key!r}")
    parts = d["parts"]
    if not isinstance(parts, list) or not parts:
        raise bad("'parts' must be a non-empty list")
    ids, seen_markers, fixed_frame = [], set(), None
    for i, p in enumerate(parts):
        if not isinstance(p, Mapping) or not isinstance(p.get("id"), str):
            raise bad(f"parts[{i}] must be an object with a string 'id'")
        ms = p.get("markers")
        if not isinstance(ms, list) or not all(
                isinstance(m, int) and not isinstance(m, bool) for m in ms):
            raise bad(f"parts[{i}] ({p['id']}): 'markers' must be a list of ints")
        if not ms:
            if fixed_frame is not None:
                raise bad(f"parts[{i}] ({p['id']}): no markers, like {fixed_frame}; only "
                          "one part (the tracks' fixed frame) may have none")
            fixed_frame = p["id"]
        if "name" in p and not isinstance(p["name"], str):
            raise bad(f"parts[{i}] ({p['id']}): 'name' must be a string")
        dup = seen_markers.intersection(ms)
        if dup:
            raise bad(f"parts[{i}] ({p['id']}): marker(s) {sorted(dup)} in two parts")
        seen_markers.update(ms)
        if p["id"] in ids:
            raise bad(f"parts[{i}]: duplicate part id {p['id']!r}")
        ids.append(p["id"])
    if d["root"] not in ids:
        raise bad(f"root {d['root']!r} is not one of the parts")
    links = d["links"]
    if not isinstance(links, list):
        raise bad("'links' must be a list")
    G = nx.Graph()
    G.add_nodes_from(ids)
    pairs_seen: set[frozenset] = set()
    n_loops = 0
    for i, lk in enumerate(links):
        where = f"links[{i}]"
        if not isinstance(lk, Mapping):
            raise bad(f"{where} must be an object")
        for key in ("parent", "child", "type", "dof", "params", "range"):
            if key not in lk:
                raise bad(f"{where}: missing key {key!r}")
        if lk["parent"] not in ids or lk["child"] not in ids:
            raise bad(f"{where}: parent/child {lk['parent']!r}/{lk['child']!r} not in parts")
        cls = families().get(lk["type"])
        if cls is None:
            raise bad(f"{where}: unknown type {lk['type']!r} (one of {', '.join(families())})")
        dof = lk["dof"]
        if not isinstance(dof, int) or isinstance(dof, bool) or dof < 0:
            raise bad(f"{where}: 'dof' must be a non-negative int")
        if dof not in cls.dofs:
            allowed = (str(cls.dofs[0]) if len(cls.dofs) == 1
                       else f"one of {', '.join(map(str, cls.dofs))}")
            raise bad(f"{where}: a {lk['type']} link has dof {allowed}, not {dof}")
        rng = lk["range"]
        if not isinstance(rng, list) or len(rng) != dof or not all(
                is_vector(r, 2) and r[0] <= r[1] for r in rng):
            raise bad(f"{where}: 'range' must hold {dof} [min, max] pairs")
        try:
            cls.validate_params(lk["params"])
        except VisionArticError as exc:
            raise bad(f"{where}: {exc}") from None
        if "cost" in lk and lk["cost"] is not None and not is_number(lk["cost"]):
            raise bad(f"{where}: 'cost' must be a number")
        err = lk.get("error")
        if err is not None and not (isinstance(err, Mapping) and all(
                err.get(k) is None or is_number(err.get(k)) for k in ("position", "orientation"))):
            raise bad(f"{where}: 'error' must be {{'position': m, 'orientation': rad}}")
        hp = lk.get("hyper_params")
        if hp is not None:
            allowed = set(cls._get_param_names()) - set(_LINK_KEYS)
            if not isinstance(hp, Mapping) or not set(hp) <= allowed:
                raise bad(f"{where}: 'hyper_params' must be an object with keys among "
                          f"{', '.join(sorted(allowed))}")
        unc = lk.get("uncertainty")
        if unc is not None and not (isinstance(unc, Mapping) and all(
                v is None or is_number(v) or (k == "method" and isinstance(v, str))
                or (isinstance(v, list) and all(x is None or is_number(x) for x in v))
                for k, v in unc.items())):
            raise bad(f"{where}: 'uncertainty' must be an object of numbers")
        if lk.get("margin_se") is not None and not is_number(lk["margin_se"]):
            raise bad(f"{where}: 'margin_se' must be a number")
        loop = lk.get("loop", False)
        if not isinstance(loop, bool):
            raise bad(f"{where}: 'loop' must be true or false")
        pair = frozenset((lk["parent"], lk["child"]))
        if pair in pairs_seen or lk["parent"] == lk["child"]:
            raise bad(f"{where}: repeated or self link {lk['parent']}->{lk['child']}")
        pairs_seen.add(pair)
        if loop:
            n_loops += 1
        else:
            G.add_edge(lk["parent"], lk["child"])
    if len(links) - n_loops != len(ids) - 1 or not nx.is_tree(G):
        raise bad("the links without 'loop': true do not form a spanning tree over 'parts'")
    dof = d.get("dof")
    if dof is None and n_loops:
        raise bad("a model with loop links needs the mechanism's 'dof'")
    if dof is not None and (not isinstance(dof, int) or isinstance(dof, bool) or dof < 0):
        raise bad("'dof' must be a non-negative int")
    # parents point away from the root
    depth = nx.single_source_shortest_path_length(G, d["root"])
    for i, lk in enumerate(links):
        if not lk.get("loop", False) and depth[lk["child"]] != depth[lk["parent"]] + 1:
            raise bad(f"links[{i}]: {lk['parent']}->{lk['child']} points towards the root")
