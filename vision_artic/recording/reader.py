"""Read a saved recording back without a viewer (rerun 0.41's ``rerun.chunk.RrdReader``).

:func:`read_recording_summary` says what a recording holds (recording id, timelines and
their ranges, entities with their archetypes and row counts, the model and its markdown
summary; :func:`vision_artic.report.recording_text` prints it); :func:`export_tracks`
turns the exact marker poses written by :mod:`vision_artic.recording.tracks`
(``vision_artic.MarkerPose`` components at ``camera/markers/<id>``) back into the
contract's tracks CSV. Paths and archetype names: :mod:`vision_artic.recording.schema`.
"""

from __future__ import annotations

import json
import logging
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError, first_line
from vision_artic.io.tracks import BASE_COLUMNS, QUAT_COLUMNS, write_tracks
from vision_artic.recording import schema
from vision_artic.recording.schema import (
    MODEL_ARCHETYPE,
    POSE_ARCHETYPE,
    TRACKS_INFO_ARCHETYPE,
    component,
    marker_of_path,
    stored,
)

MARKERS_PATH = stored(schema.MARKERS)
MODEL_PATH = stored(schema.MODEL)
SUMMARY_PATH = stored(schema.SUMMARY)
FRAME = schema.FRAME_TIMELINE

log = logging.getLogger(__name__)
#: Footer-less recordings already warned about in this process (each is opened often).
_WARNED_NO_FOOTER: set[Path] = set()


def _info(name: str) -> str:
    """Column of a component of the tracks metadata at ``camera/markers``."""
    return component(TRACKS_INFO_ARCHETYPE, name)


def _marker_names(rb: pa.RecordBatch) -> dict[int, str]:
    """Body names by marker id from a tracks-metadata batch (empty when none were stored)."""
    ids, names = _info(schema.INFO_NAMED_MARKERS), _info(schema.INFO_MARKER_NAMES)
    if ids not in rb.schema.names or names not in rb.schema.names:
        return {}
    return {int(m): str(n) for m, n in zip(rb.column(ids).to_pylist()[-1],
                                           rb.column(names).to_pylist()[-1], strict=True)}


def _open(path: str | os.PathLike) -> tuple[Any, Any, Any]:
    """(reader, recording StoreEntry, store) of ``path``: the store a ``LazyStore``, or a
    ``ChunkStore`` read whole when the file has no footer; VisionArticError if unreadable."""
    from rerun.chunk import RrdReader

    path = Path(path)
    if not path.is_file():
        raise VisionArticError(f"{path}: recording file not found")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            reader = RrdReader(path)
            recordings = reader.recordings()
        except (RuntimeError, ValueError, OSError) as exc:
            what = ("the recording is truncated" if "exceeds file size" in first_line(exc)
                    else "not a readable rerun recording (.rrd), or truncated")
            raise VisionArticError(f"{path}: {what}") from None
    if not recordings:
        raise VisionArticError(f"{path}: the .rrd file holds no recording (only a blueprint?)")
    try:
        if any("no footer" in str(w.message) for w in caught):
            # what `rerun --save` leaves when it is stopped, or a writer that was
            # interrupted after its last whole message: no index, but every message
            # there (a message cut short fails above); read it all eagerly
            if path.resolve() not in _WARNED_NO_FOOTER:
                _WARNED_NO_FOOTER.add(path.resolve())
                log.warning("%s: the recording has no footer (its writer was stopped); "
                            "read as a stream", path)
            store = reader.stream(store=recordings[0]).collect()
        else:
            store = reader.store(store=recordings[0])
    except (RuntimeError, ValueError):
        raise VisionArticError(f"{path}: cannot open the recording: the file is probably "
                               "truncated or corrupt") from None
    return reader, recordings[0], store


def _chunks(store: Any, path: Path, **filters: Any) -> list[Any]:
    try:
        stream = store.stream()
        if filters:
            stream = stream.filter(**filters)
        return stream.to_chunks()
    except (RuntimeError, ValueError):
        raise VisionArticError(f"{path}: the recording's data cannot be read, the file is "
                               "probably truncated or corrupt") from None


def _meta(field: pa.Field, key: str) -> str | None:
    md = field.metadata or {}
    v = md.get(key.encode())
    return None if v is None else v.decode()


def _entity(batch: pa.RecordBatch) -> str:
    md = batch.schema.metadata or {}
    return md.get(b"rerun:entity_path", b"?").decode()


def _first(values: pa.Array) -> list[Any]:
    """First element of each row of a list column (None for null or empty rows)."""
    out = []
    for v in values.to_pylist():
        out.append(v[0] if v else None)
    return out


def _blueprint_views(reader: Any, entry: Any) -> list[dict]:
    """The views of a stored blueprint: {"kind", "name", "origin"}, sorted by name."""
    views = []
    for ch in reader.store(store=entry).stream().to_chunks():
        rb = ch.to_record_batch()
        if "ViewBlueprint:class_identifier" not in rb.schema.names:
            continue
        kinds = _first(rb.column("ViewBlueprint:class_identifier"))
        n = rb.num_rows
        names = (_first(rb.column("ViewBlueprint:display_name"))
                 if "ViewBlueprint:display_name" in rb.schema.names else [None] * n)
        origins = (_first(rb.column("ViewBlueprint:space_origin"))
                   if "ViewBlueprint:space_origin" in rb.schema.names else [None] * n)
        views += [{"kind": k, "name": nm, "origin": o}
                  for k, nm, o in zip(kinds, names, origins, strict=True) if k is not None]
    return sorted(views, key=lambda v: str(v["name"]))


def read_recording_summary(path: str | os.PathLike) -> dict:
    """What a recording holds.

    Returns
    -------
    dict
        ``path``, ``application_id``, ``recording_id``, ``blueprint`` (bool: a layout is
        stored), ``views`` (the stored layout's views: {"kind", "name", "origin"}),
        ``timelines`` ({name: {"kind": "sequence"|"duration"|"timestamp",
        "min", "max"}}; durations in seconds), ``entities`` (list of {"path", "static",
        "rows", "archetypes": {name: rows}}), ``n_chunks``, ``markers`` (marker ids with
        exact poses), ``marker_names`` ({id as text: body name} of the named
        markers), ``n_track_rows``, ``video`` (bool), ``model`` (the MODEL.json dict
        or None) and ``summary`` (the latest markdown summary or None).
    """
    path = Path(path)
    reader, entry, store = _open(path)
    try:
        blueprints = reader.blueprints()
        views = _blueprint_views(reader, blueprints[-1]) if blueprints else []
    except (RuntimeError, ValueError):
        blueprints, views = [], []
    chunks = _chunks(store, path)
    timelines: dict[str, dict] = {}
    entities: dict[str, dict] = {}
    model = None
    summary_rows: list[tuple[int, str]] = []
    markers: set[int] = set()
    marker_names: dict[int, str] = {}
    n_track_rows = 0
    model_json = component(MODEL_ARCHETYPE, schema.MODEL_JSON)
    for ch in chunks:
        rb = ch.to_record_batch()
        ent = _entity(rb)
        if ent.startswith("/__"):
            continue
        index_fields = [f for f in rb.schema if _meta(f, "rerun:kind") == "index"]
        static = not index_fields
        e = entities.setdefault(ent, {"path": ent, "static": static, "rows": 0,
                                      "archetypes": {}})
        e["static"] = e["static"] and static
        e["rows"] += rb.num_rows
        for f in index_fields:
            col = rb.column(f.name)
            if len(col) == 0:
                continue
            if pa.types.is_duration(f.type):
                kind, vals = "duration", col.cast(pa.int64()).to_numpy() * 1e-9
            elif pa.types.is_timestamp(f.type):
                kind, vals = "timestamp", col.cast(pa.int64()).to_numpy() * 1e-9
            else:
                kind, vals = "sequence", col.to_numpy()
            tl = timelines.setdefault(f.name, {"kind": kind, "min": None, "max": None})
            lo, hi = vals.min().item(), vals.max().item()
            tl["min"] = lo if tl["min"] is None else min(tl["min"], lo)
            tl["max"] = hi if tl["max"] is None else max(tl["max"], hi)
        per_arch: dict[str, np.ndarray] = {}
        for f in rb.schema:
            arch = _meta(f, "rerun:archetype")
            if _meta(f, "rerun:kind") != "data" or arch is None:
                continue
            valid = rb.column(f.name).is_valid().to_numpy(zero_copy_only=False)
            per_arch[arch] = per_arch.get(arch, np.zeros(rb.num_rows, bool)) | valid
        for arch, valid in per_arch.items():
            short = arch.removeprefix("rerun.archetypes.")
            e["archetypes"][short] = e["archetypes"].get(short, 0) + int(valid.sum())
        names = rb.schema.names
        if ent == MARKERS_PATH:
            marker_names.update(_marker_names(rb))
        if ent == MODEL_PATH and model_json in names:
            txt = _first(rb.column(model_json))[-1]
            model = json.loads(txt) if txt else None
        if ent == SUMMARY_PATH and "TextDocument:text" in names:
            frames = (rb.column(FRAME).to_pylist() if FRAME in names
                      else [-1] * rb.num_rows)
            for fr, txt in zip(frames, _first(rb.column("TextDocument:text")), strict=True):
                if txt is not None:
                    summary_rows.append((fr, txt))
        if ent.startswith(MARKERS_PATH + "/") and component(POSE_ARCHETYPE, "tx") in names:
            marker = marker_of_path(ent)
            if marker is not None:
                markers.add(marker)
            n_track_rows += rb.num_rows
    summary_text = max(summary_rows, key=lambda r: r[0])[1] if summary_rows else None
    video = any(a in e["archetypes"] for e in entities.values()
                for a in ("AssetVideo", "VideoStream"))
    return {
        "path": str(path),
        "application_id": entry.application_id,
        "recording_id": entry.recording_id,
        "blueprint": bool(blueprints),
        "views": views,
        "n_chunks": len(chunks),
        "timelines": dict(sorted(timelines.items())),
        "entities": [entities[k] for k in sorted(entities)],
        "video": video,
        "markers": sorted(markers),
        "marker_names": {str(m): marker_names[m] for m in sorted(marker_names)},
        "n_track_rows": n_track_rows,
        "model": model,
        "summary": summary_text,
    }


def read_tracks_from_recording(path: str | os.PathLike) -> Tracks:
    """The marker tracks stored in a recording (exact float64 copies of the CSV values),
    with their body names when the recording has them."""
    path = Path(path)
    _, _, store = _open(path)
    chunks = _chunks(store, path, content=[MARKERS_PATH, MARKERS_PATH + "/**"])
    columns: list[str] | None = None
    position_only = False
    marker_names: dict[int, str] = {}
    rows: dict[str, list] = {}
    frames: list[np.ndarray] = []
    markers: list[np.ndarray] = []
    for ch in chunks:
        rb = ch.to_record_batch()
        ent = _entity(rb)
        names = rb.schema.names
        if ent == MARKERS_PATH and _info(schema.INFO_COLUMNS) in names:
            columns = rb.column(_info(schema.INFO_COLUMNS)).to_pylist()[-1]
            po = rb.column(_info(schema.INFO_POSITION_ONLY)).to_pylist()[-1]
            position_only = bool(po and po[0])
            marker_names = _marker_names(rb)
            continue
        prefix = component(POSE_ARCHETYPE, "")
        comps = [n.removeprefix(prefix) for n in names if n.startswith(prefix)]
        if not comps or FRAME not in names:
            continue
        marker = marker_of_path(ent)
        if marker is None:
            continue
        frames.append(np.asarray(rb.column(FRAME).to_pylist(), dtype=np.int64))
        markers.append(np.full(rb.num_rows, marker, dtype=np.int64))
        for c in comps:
            vals = [np.nan if v is None else float(v) for v in _first(rb.column(prefix + c))]
            rows.setdefault(c, []).append((len(frames) - 1, np.asarray(vals)))
    if columns is None:
        raise VisionArticError(
            f"{path}: the recording holds no marker tracks (no {TRACKS_INFO_ARCHETYPE} at "
            f"{MARKERS_PATH}); it was not written by vision-artic's track/learn/process")
    n_chunks = len(frames)

    def column(name: str) -> np.ndarray:
        parts = [None] * n_chunks
        for ci, v in rows.get(name, []):
            parts[ci] = v
        for ci in range(n_chunks):
            if parts[ci] is None:
                parts[ci] = np.full(len(frames[ci]), np.nan)
        return np.concatenate(parts) if parts else np.zeros(0)

    for needed in ["time", "tx", "ty", "tz"] + ([] if position_only else QUAT_COLUMNS):
        if n_chunks and needed not in rows:
            raise VisionArticError(f"{path}: marker tracks lack the {needed!r} component")
    frame = np.concatenate(frames) if frames else np.zeros(0, np.int64)
    marker = np.concatenate(markers) if markers else np.zeros(0, np.int64)
    known = set(BASE_COLUMNS) | set(QUAT_COLUMNS)
    extra = {c: column(c) for c in columns if c not in known}
    tracks = Tracks(frame=frame, time=column("time"), marker=marker,
                    position=np.stack([column(c) for c in ("tx", "ty", "tz")], axis=1)
                    if n_chunks else np.zeros((0, 3)),
                    quat_xyzw=None if position_only else (
                        np.stack([column(c) for c in QUAT_COLUMNS], axis=1) if n_chunks
                        else np.zeros((0, 4))),
                    extra=extra, source=str(path), names=marker_names)
    return tracks.sorted()


def export_tracks(path: str | os.PathLike, out_csv: str | os.PathLike) -> Tracks:
    """Write the recording's marker tracks to ``out_csv`` (the contract's CSV); returns them."""
    tracks = read_tracks_from_recording(path)
    write_tracks(out_csv, tracks)
    return tracks
