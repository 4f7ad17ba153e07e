"""Pose tracks from ROS 1 bags and ROS 2 bags (sqlite3, mcap), without a ROS install.

Read with the pure-Python ``rosbags`` package. Supported topics:

- ``geometry_msgs/PoseStamped``, ``geometry_msgs/PoseWithCovarianceStamped`` and
  ``geometry_msgs/TransformStamped``: one body per topic, named by the topic, its pose
  ``frame_id_T_body`` (``header.frame_id``);
- ``tf2_msgs/TFMessage`` (``/tf``, ``/tf_static`` and any other topic of that type): each
  ``child_frame_id`` is a body named by that frame, its pose ``parent_T_child``. Topics
  named ``tf_static`` hold static transforms, valid for all times; choosing ``/tf`` with
  ``topics`` brings ``/tf_static`` along.

All bodies are expressed in one fixed frame: the frames form a tree (each pose topic and
transform an edge ``header.frame_id -> body``) and each body's pose is chained down from
the root of its tree, the one frame that is nobody's child (``world``, ``map``, the
camera...). A parent's dynamic transform is interpolated at the child's stamp (linear in
position, slerp in rotation, as tf2 does, no extrapolation beyond the tolerance). When the
bodies form several trees, the tree with the most bodies is kept and the others dropped
with a warning. Times are the message header stamps in seconds (a topic whose stamps are
all zero falls back to the bag's receive times, with a warning); bodies are then matched
by timestamp as for TUM files (:func:`match_bodies`).
"""

from __future__ import annotations

import logging
import os
import sqlite3
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from vision_artic.core.tracks import BodySeries, Tracks, default_tolerance, match_bodies
from vision_artic.errors import VisionArticError, first_line
from vision_artic.geometry import from_pq, to_pq
from vision_artic.io.tracks import clean_poses

logger = logging.getLogger(__name__)

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_WITH_COVARIANCE = "geometry_msgs/msg/PoseWithCovarianceStamped"
TRANSFORM_STAMPED = "geometry_msgs/msg/TransformStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
#: Message types read, as ``rosbags`` names them for ROS 1 and ROS 2 alike.
SUPPORTED_TYPES = (POSE_STAMPED, POSE_WITH_COVARIANCE, TRANSFORM_STAMPED, TF_MESSAGE)
#: Names of a pose's values, for messages.
MESSAGE_COLUMNS = ["position.x", "position.y", "position.z", "orientation.x",
                   "orientation.y", "orientation.z", "orientation.w"]


def is_ros2_bag(path: str | os.PathLike) -> bool:
    """True for a ROS 2 bag: a directory with ``metadata.yaml``, or a .db3 / .mcap file."""
    path = Path(path)
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix in (".db3", ".mcap") and path.is_file()


@dataclass
class _Edge:
    """The poses ``parent_T_child`` of one body, as read (before cleaning)."""

    parent: str
    child: str
    topic: str
    rank: int
    static: bool
    stamp: list[float] = field(default_factory=list)
    receive: list[float] = field(default_factory=list)
    values: list[list[float]] = field(default_factory=list)
    labels: list[str] = field(default_factory=list)
    time: np.ndarray | None = None
    position: np.ndarray | None = None
    quat: np.ndarray | None = None

    def matrices(self) -> np.ndarray:
        return from_pq(self.position, self.quat)


def _frame_id(name: str) -> str:
    return name.lstrip("/")  # ROS 1's "/world" is tf2's "world"


def _pose_values(pose) -> list[float]:
    p, q = pose.position, pose.orientation
    return [p.x, p.y, p.z, q.x, q.y, q.z, q.w]


def _transform_values(transform) -> list[float]:
    p, q = transform.translation, transform.rotation
    return [p.x, p.y, p.z, q.x, q.y, q.z, q.w]


def _stamp(header) -> float:
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def _is_static_topic(topic: str) -> bool:
    return topic.rstrip("/").rsplit("/", 1)[-1] == "tf_static"


def _select_topics(available: dict[str, str], topics: list[str] | None,
                   src: str) -> list[str]:
    supported = [t for t in sorted(available) if available[t] in SUPPORTED_TYPES]
    listing = ", ".join(f"{t} ({available[t]})" for t in sorted(available)) or "none"
    if topics is None:
        chosen = supported
    else:
        chosen = []
        for t in topics:
            if t not in available:
                raise VisionArticError(f"{src}: no topic {t!r} in the bag; its topics: "
                                       f"{listing}")
            if available[t] not in SUPPORTED_TYPES:
                raise VisionArticError(
                    f"{src}: topic {t!r} is a {available[t]}; supported: "
                    f"{', '.join(SUPPORTED_TYPES)}")
            chosen.append(t)
        if any(available[t] == TF_MESSAGE and not _is_static_topic(t) for t in chosen):
            chosen += [t for t in supported if _is_static_topic(t) and t not in chosen
                       and available[t] == TF_MESSAGE]
    if not chosen:
        raise VisionArticError(f"{src}: no pose topics in the bag (PoseStamped, "
                               f"PoseWithCovarianceStamped, TransformStamped, TFMessage); "
                               f"its topics: {listing}")
    return chosen


def _read_edges(paths: list[Path], topics: list[str] | None, src: str) -> list[_Edge]:
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error
    from rosbags.typesys import Stores, get_typestore

    ros1 = all(p.suffix == ".bag" for p in paths)
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    edges: dict[str, _Edge] = {}

    def edge(parent: str, child: str, topic: str, rank: int, static: bool) -> _Edge:
        e = edges.get(child)
        if e is None:
            e = edges[child] = _Edge(parent, child, topic, rank, static)
        elif e.parent != parent:
            raise VisionArticError(f"{src}: {child!r} has two parents, {e.parent!r} and "
                                   f"{parent!r} ({e.topic}, {topic})")
        return e

    try:
        with AnyReader(paths, default_typestore=store) as reader:
            available = {t: info.msgtype for t, info in reader.topics.items()}
            chosen = _select_topics(available, topics, src)
            rank = {t: i for i, t in enumerate(chosen)}
            connections = [c for c in reader.connections if c.topic in rank]
            count = dict.fromkeys(chosen, 0)
            for con, receive_ns, raw in reader.messages(connections=connections):
                msg = reader.deserialize(raw, con.msgtype)
                topic = con.topic
                count[topic] += 1
                label = f"{topic} message {count[topic]}"
                if con.msgtype == TF_MESSAGE:
                    items = [(_frame_id(ts.header.frame_id), _frame_id(ts.child_frame_id),
                              ts.header, _transform_values(ts.transform))
                             for ts in msg.transforms]
                    static = _is_static_topic(topic)
                elif con.msgtype == TRANSFORM_STAMPED:
                    items = [(_frame_id(msg.header.frame_id), topic, msg.header,
                              _transform_values(msg.transform))]
                    static = False
                else:
                    pose = msg.pose if con.msgtype == POSE_STAMPED else msg.pose.pose
                    items = [(_frame_id(msg.header.frame_id), topic, msg.header,
                              _pose_values(pose))]
                    static = False
                for parent, child, header, values in items:
                    e = edge(parent, child, topic, rank[topic], static)
                    e.stamp.append(_stamp(header))
                    e.receive.append(1e-9 * receive_ns)
                    e.values.append(values)
                    e.labels.append(label if child == topic else f"{label} ({child})")
    except VisionArticError:
        raise
    except (AnyReaderError, Reader1Error, Reader2Error, OSError) as exc:
        raise VisionArticError(f"{src}: not a readable ROS bag ({_short(exc)})") from None
    # damaged bytes met by the deserialisers
    except (ValueError, KeyError, IndexError, TypeError, AttributeError, AssertionError,
            struct.error, sqlite3.Error, RecursionError, *_database_errors()) as exc:
        raise VisionArticError(f"{src}: not a readable ROS bag (damaged: "
                               f"{type(exc).__name__}: {_short(exc)})") from None
    return list(edges.values())


def _database_errors() -> tuple[type[BaseException], ...]:
    """The error type of ``apsw`` (the SQLite binding rosbags may use), when installed."""
    try:
        import apsw
    except ImportError:
        return ()
    return (apsw.Error,)


def _short(exc: BaseException) -> str:
    """The first line of a library's message, at most 160 characters."""
    return first_line(exc)[:160]


def _clean(edges: list[_Edge], src: str, strict: bool) -> list[_Edge]:
    zero_stamps: dict[str, list[str]] = {}
    out = []
    for e in edges:
        values = np.asarray(e.values, dtype=np.float64)
        keep, quat = clean_poses(values[:, :3], values[:, 3:], e.labels, source=src,
                                 strict=strict, columns=MESSAGE_COLUMNS)
        if not keep.any():
            logger.warning("%s: %s (%s): no usable pose, dropped", src, e.child, e.topic)
            continue
        t = np.asarray(e.stamp)
        if e.static:  # the last transform published holds
            last = np.flatnonzero(keep)[-1:]
            e.time, e.position, e.quat = t[last], values[last, :3], quat[last]
        else:
            if not np.any(t):
                zero_stamps.setdefault(e.topic, []).append(e.child)
                t = np.asarray(e.receive)
            idx = np.flatnonzero(keep)
            idx = idx[np.argsort(t[idx], kind="stable")]
            idx = idx[np.concatenate([[True], np.diff(t[idx]) > 0])]  # first of equal stamps
            e.time, e.position, e.quat = t[idx], values[idx, :3], quat[idx]
        out.append(e)
    for topic, children in zero_stamps.items():
        logger.warning("%s: %s: header stamps all zero (%s); using the bag's receive times",
                       src, topic, ", ".join(children))
    return out


def _interpolate(e: _Edge, t: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """``parent_T_child`` of a dynamic edge at times ``t``: (valid (k,), T (k, 4, 4))."""
    if len(e.time) == 1:
        return np.abs(t - e.time[0]) <= tol, np.broadcast_to(e.matrices(), (len(t), 4, 4))
    valid = (t >= e.time[0] - tol) & (t <= e.time[-1] + tol)
    tc = np.clip(t, e.time[0], e.time[-1])
    pos = np.column_stack([np.interp(tc, e.time, e.position[:, k]) for k in range(3)])
    rot = Slerp(e.time, Rotation.from_quat(e.quat))(tc)
    return valid, from_pq(pos, rot.as_quat())


def _bodies(edges: list[_Edge], tol: float | None, src: str) -> list[BodySeries]:
    by_child = {e.child: e for e in edges}

    def chain(child: str) -> list[_Edge]:
        out, seen = [], set()
        while child in by_child:
            if child in seen:
                raise VisionArticError(f"{src}: the transforms form a loop through {child!r}")
            seen.add(child)
            out.append(by_child[child])
            child = by_child[child].parent
        return out[::-1]

    chains = {c: chain(c) for c in by_child}
    trees: dict[str, list[str]] = {}
    for c in sorted(by_child, key=lambda c: (by_child[c].rank, c)):
        trees.setdefault(chains[c][0].parent, []).append(c)
    root = max(trees, key=lambda r: len(trees[r]))  # first of the largest: lowest topic rank
    dropped = [f"{c} (in {r!r})" for r, cs in trees.items() if r != root for c in cs]
    if dropped:
        logger.warning("%s: bodies expressed in %r; dropped those not connected to it: %s "
                       "(choose which with a topic selection)", src, root, ", ".join(dropped))
    if tol is None:
        tol = default_tolerance([e.time for e in edges if not e.static])
    bodies = []
    for c in trees[root]:
        links = chains[c]
        dynamic = [e for e in links if not e.static]
        if len(links) == 1 and dynamic:
            e = links[0]
            bodies.append(BodySeries(c, e.time, e.position, e.quat))
            continue
        t = dynamic[-1].time if dynamic else np.zeros(1)
        valid = np.ones(len(t), dtype=bool)
        T = np.broadcast_to(np.eye(4), (len(t), 4, 4))
        for e in links:
            if e.static or e is dynamic[-1]:
                M = e.matrices()
            else:
                ok, M = _interpolate(e, t, tol)
                valid &= ok
            T = T @ M
        if not valid.any():
            logger.warning("%s: %s: no time at which its parents' transforms are known, "
                           "dropped", src, c)
            continue
        position, quat = to_pq(T[valid])
        bodies.append(BodySeries(c, t[valid], position, quat, static=not dynamic))
    return bodies


def read_rosbag_bodies(paths: list[str | os.PathLike], *, topics: list[str] | None = None,
                       strict: bool = False,
                       tolerance_s: float | None = None) -> list[BodySeries]:
    """The bodies of ROS 1 bags (one or several ``.bag`` files, e.g. a split recording) or
    of one ROS 2 bag (its directory, or its ``.db3`` / ``.mcap`` file).

    Parameters
    ----------
    paths : list of path
        The bag(s).
    topics : list of str, optional
        Topics to read (default: every supported topic); an absent or unsupported one is
        an error.
    strict : bool
        Refuse NaN poses and non-unit quaternions instead of skipping / normalising them.
    tolerance_s : float, optional
        How far (seconds) a parent transform is extrapolated beyond the ends of its span;
        default :func:`default_tolerance` of the dynamic transforms.

    Returns
    -------
    list of BodySeries
        One per body, in topic order (tf frames by name within a topic), named by topic
        or frame, poses ``root_T_body`` in the common root frame, times in seconds.
    """
    paths = [Path(p) for p in paths]
    src = ", ".join(str(p) for p in paths)
    missing = [str(p) for p in paths if not p.exists()]
    if missing:
        raise VisionArticError(f"{missing[0]}: ROS bag not found")
    if len(paths) > 1 and not all(p.suffix == ".bag" for p in paths):
        raise VisionArticError(f"{src}: several bags can only be read together when they "
                               "are ROS 1 .bag files; give one ROS 2 bag at a time")
    edges = _clean(_read_edges(paths, topics, src), src, strict)
    bodies = _bodies(edges, tolerance_s, src) if edges else []
    if not bodies:
        raise VisionArticError(f"{src}: no usable poses on the chosen topics")
    return bodies


def read_rosbag(paths: list[str | os.PathLike], *, topics: list[str] | None = None,
                strict: bool = False, tolerance_s: float | None = None,
                position_only: bool = False) -> Tracks:
    """Tracks from ROS bags: :func:`read_rosbag_bodies` matched by :func:`match_bodies`.

    One marker per body (ids in the bodies' order), ``names`` the topics and frames, poses
    ``root_T_body``, ``time`` in seconds from the earliest stamp; ``tolerance_s`` is the
    matching tolerance (default half the fastest body's median interval).
    """
    bodies = read_rosbag_bodies(paths, topics=topics, strict=strict, tolerance_s=tolerance_s)
    return match_bodies(bodies, tolerance_s=tolerance_s,
                        source=", ".join(str(p) for p in paths), position_only=position_only)
