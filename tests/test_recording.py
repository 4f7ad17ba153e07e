"""The .rrd recording holds the video, camera, detections, marker and part poses, the
model's graph, drawings, costs and summary, checked by reading it back with rerun's own
reader (``rerun.chunk.RrdReader``), not by trusting the writer."""

from __future__ import annotations

import functools
import io
import logging
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import rerun.chunk as rr_chunk
from scipy.spatial.transform import Rotation

from vision_artic.cli.main import main
from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.candidates import CandidateResult
from vision_artic.core.learn_config import LearnConfig
from vision_artic.core.model import KinematicModel, Link, PairResult
from vision_artic.core.part_tracks import CAMERA_PART, PartTracks
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError
from vision_artic.geometry import make_transforms, to_pq
from vision_artic.learning.learn import learn
from vision_artic.learning.models import LleGpLink, PrismaticLink, RigidLink, RotationalLink
from vision_artic.recording.reader import read_recording_summary, read_tracks_from_recording
from vision_artic.recording.style import FIXED_FRAME_COLOUR
from vision_artic.recording.tracks import TRAIL_FRAMES
from vision_artic.recording.writer import (
    write_learn_recording,
    write_process_recording,
    write_track_recording,
)

N_FRAMES = 40
FPS = 10.0
K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
INTRINSICS = CameraIntrinsics(K, np.zeros(5), 320, 240)
HALF = 0.015  # half marker side, metres
GAP = range(10, 15)  # frames in which marker 5 is unseen
ROT_RADIUS = 0.2


# ----------------------------------------------------------------------- scene


def make_video(path: Path, n: int = 10) -> None:
    """A small H.264 mp4 (libx264, yuv420p, 320x240, no B-frames) encoded with PyAV."""
    import av
    with av.open(str(path), "w") as c:
        s = c.add_stream("libx264", rate=int(FPS))
        s.width, s.height, s.pix_fmt = 320, 240, "yuv420p"
        s.options = {"bf": "0"}
        for i in range(n):
            img = np.full((240, 320, 3), 20 * i, np.uint8)
            for p in s.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                c.mux(p)
        for p in s.encode():
            c.mux(p)


def child_poses(q: np.ndarray) -> dict[int, np.ndarray]:
    """parent_T_marker (n, 4, 4) of each marker for latent values q (n,)."""
    n = len(q)
    zero = np.zeros(n)
    return {
        1: make_transforms(None, np.zeros((n, 3))),
        2: make_transforms(None, np.tile([0.05, 0, 0], (n, 1))),  # rigid with 1
        3: make_transforms(Rotation.from_rotvec(np.outer(q, [0, 0, 1])),
                           np.c_[ROT_RADIUS * np.cos(q), ROT_RADIUS * np.sin(q), zero]),
        5: make_transforms(None, np.c_[zero - 0.1, 0.05 * q, zero]),
        7: make_transforms(Rotation.from_rotvec(np.outer(q, [1, 0, 0])),
                           np.c_[zero, zero - 0.1, 0.02 * q]),
    }


def make_tracks(seed: int = 0) -> Tracks:
    """Five markers over N_FRAMES frames, seen by a camera 1 m away, with corners."""
    rng = np.random.default_rng(seed)
    cam_T_base = make_transforms(Rotation.from_euler("x", 160, degrees=True), [0, 0, 1.0])[0]
    q = np.arange(N_FRAMES) / N_FRAMES
    obj = np.array([[-1, 1, 0], [1, 1, 0], [1, -1, 0], [-1, -1, 0]]) * HALF
    rows = []
    for m, T in child_poses(q).items():
        for f in range(N_FRAMES):
            if m == 5 and f in GAP:
                continue
            cT = cam_T_base @ T[f]
            p, qq = to_pq(cT)
            pc = obj @ cT[:3, :3].T + cT[:3, 3]
            uv = (pc @ K.T)[:, :2] / pc[:, 2:]
            rows.append([f, f / FPS, m, *p[0], *qq[0], *uv.ravel(), rng.random()])
    a = np.array(rows)
    names = [f"c{i}{x}" for i in range(4) for x in "xy"] + ["reproj_err"]
    extra = {name: a[:, 10 + i] for i, name in enumerate(names)}
    return Tracks(a[:, 0], a[:, 1], a[:, 2], a[:, 3:6], a[:, 6:10], extra=extra,
                  source="synthetic").sorted()


#: The latent values the tracks are made of; the links are fitted on their poses.
Q = np.arange(N_FRAMES) / N_FRAMES
#: The markers of the parts p0..p3 (p0's frame is marker 1's, the identity).
PART_MARKERS = {"p0": [1, 2], "p1": [3], "p2": [5], "p3": [7]}


@functools.cache
def fitted(kind: str) -> Link:
    """A link p0 -> child fitted on the exact poses of its marker: p1 rotational about z
    through the origin at radius ROT_RADIUS, p2 prismatic along y, p3 LLE/GP; ``early``:
    a rigid p0 -> p1."""
    child, marker, model = {"rotational": ("p1", 3, RotationalLink()),
                            "prismatic": ("p2", 5, PrismaticLink()),
                            "lle_gp": ("p3", 7, LleGpLink(n_components=1)),
                            "early": ("p1", 3, RigidLink())}[kind]
    T = child_poses(Q)[marker]
    with np.errstate(all="ignore"):
        model.fit(T)
    return Link(parent="p0", child=child, model=model, cost=np.nan, error={}, candidates=[],
                n=len(T), fit_poses=T)


def candidates(*specs: tuple[str, int, float]) -> list[CandidateResult]:
    return [CandidateResult(type=t, dof=d, cost=c) for t, d, c in specs]


def link(kind: str, cost: float, error: dict, cands: list[CandidateResult]) -> Link:
    lk = fitted(kind)
    return Link(parent=lk.parent, child=lk.child, model=lk.model, cost=cost, error=error,
                candidates=cands, n=lk.n, fit_poses=lk.fit_poses)


def make_model(with_pairs: bool = True) -> KinematicModel:
    links = [
        link("rotational", -120.5, {"position": 0.001, "orientation": 0.002},
             candidates(("rigid", 0, 300.0), ("prismatic", 1, 80.0),
                        ("rotational", 1, -120.5), ("lle_gp", 1, -100.0))),
        link("prismatic", -200.0, {"position": 0.0005, "orientation": 0.001},
             candidates(("rigid", 0, 10.0), ("prismatic", 1, -200.0))),
        link("lle_gp", -50.0, {"position": 0.002, "orientation": 0.01},
             candidates(("rotational", 1, -40.0), ("lle_gp", 1, -50.0))),
    ]
    pairs = []
    if with_pairs:
        for a, b, t, d, c in [("p0", "p1", "rotational", 1, -120.5),
                              ("p0", "p2", "prismatic", 1, -200.0),
                              ("p0", "p3", "lle_gp", 1, -50.0), ("p1", "p2", "lle_gp", 1, 30.0),
                              ("p1", "p3", "rigid", 0, 90.0), ("p2", "p3", "prismatic", 1, 45.0)]:
            best = CandidateResult(type=t, dof=d, cost=c)
            pairs.append(PairResult(a=a, b=b, best=best, tree_weight=c, in_tree=a == "p0",
                                    candidates=[best]))
    return KinematicModel(parts=list(PART_MARKERS), markers=dict(PART_MARKERS), root="p0",
                          links=links, pairs=pairs, source="synthetic")


def early_model() -> KinematicModel:
    """What the learner might give on the first 25% of the frames: one rigid link."""
    return KinematicModel(parts=["p0", "p1"], markers={"p0": [1, 2], "p1": [3]}, root="p0",
                          links=[link("early", 5.0, {}, candidates(("rigid", 0, 5.0),
                                                                   ("rotational", 1, 7.0)))])


# ----------------------------------------------------------------------- reading back


class Rec:
    """All chunks of a recording, grouped by entity path, as pyarrow record batches."""

    def __init__(self, path: Path) -> None:
        reader = rr_chunk.RrdReader(path)
        self.reader = reader
        self.entry = reader.recordings()[0]
        self.store = reader.store()
        self.schema = self.store.schema()
        self.batches: dict[str, list] = {}
        for ch in self.store.stream().to_chunks():
            rb = ch.to_record_batch()
            ent = rb.schema.metadata[b"rerun:entity_path"].decode()
            self.batches.setdefault(ent, []).append(rb)

    def rows(self, entity: str, component: str) -> tuple[list, list]:
        """(frames, values) of every row of one component, ordered by frame (-1: static)."""
        frames, values = [], []
        for rb in self.batches.get(entity, []):
            if component not in rb.schema.names:
                continue
            fr = rb.column("frame").to_pylist() if "frame" in rb.schema.names \
                else [-1] * rb.num_rows
            for f, v in zip(fr, rb.column(component).to_pylist(), strict=True):
                if v is not None:
                    frames.append(f)
                    values.append(v)
        order = np.argsort(frames, kind="stable")
        return [frames[i] for i in order], [values[i] for i in order]

    def at(self, entity: str, component: str, frame: int):
        """Latest value of a component at or before ``frame``."""
        frames, values = self.rows(entity, component)
        ok = [i for i, f in enumerate(frames) if f <= frame]
        assert ok, f"no {component} at {entity} up to frame {frame}"
        return values[ok[-1]]


@pytest.fixture(scope="module")
def scene(tmp_path_factory) -> SimpleNamespace:
    d = tmp_path_factory.mktemp("rec")
    video = d / "video.mp4"
    make_video(video)
    tracks = make_tracks()
    model = make_model()
    growth = [(9, early_model()), (N_FRAMES - 1, model)]
    path = d / "out" / "recording.rrd"
    write_process_recording(path, video, INTRINSICS, tracks, model,
                            groups=[[1, 2], [3], [5], [7]], growth=growth)
    return SimpleNamespace(path=path, video=video, tracks=tracks, model=model,
                           rec=Rec(path), dir=d)


# ----------------------------------------------------------------------- tests


def test_timelines_frame_and_video_time(scene):
    names = sorted(str(c.name) for c in scene.rec.schema.index_columns())
    assert {"frame", "time"} <= set(names)
    frames, _ = scene.rec.rows("/camera/markers/1", "Transform3D:translation")
    assert frames == list(range(N_FRAMES))
    rb = scene.rec.batches["/camera/markers/1"][0]
    t = rb.column("time").cast("int64").to_numpy() * 1e-9
    np.testing.assert_allclose(t, np.arange(N_FRAMES) / FPS, atol=1e-9)
    assert scene.path.is_file() and not list(scene.path.parent.glob(".*rrd"))  # atomic


def test_video_is_a_stream_of_the_files_own_samples(scene):
    from vision_artic.io.h264 import h264_samples

    frames, samples = scene.rec.rows("/camera/image", "VideoStream:sample")
    assert frames == list(range(10))
    # the file's own samples (Annex B framing), not re-encoded
    assert [bytes(v[0]) for v in samples] == [b for b, _, _ in h264_samples(scene.video)]
    assert len(scene.rec.rows("/camera/image", "VideoStream:codec")[1]) == 1
    rb = next(b for b in scene.rec.batches["/camera/image"]
              if "VideoStream:sample" in b.schema.names)
    np.testing.assert_allclose(rb.column("time").cast("int64").to_numpy() * 1e-9,
                               np.arange(rb.num_rows) / FPS, atol=1e-9)
    assert not any("Image:" in n for b in scene.rec.batches["/camera/image"]
                   for n in b.schema.names)


def test_camera_is_a_pinhole_with_rdf_coordinates(scene):
    _, mats = scene.rec.rows("/camera/image", "Pinhole:image_from_camera")
    K_back = np.asarray(mats[-1][0]).reshape(3, 3).T  # stored column-major
    np.testing.assert_allclose(K_back, K)
    _, res = scene.rec.rows("/camera/image", "Pinhole:resolution")
    np.testing.assert_allclose(res[-1][0], [320, 240])
    _, vc = scene.rec.rows("/camera", "ViewCoordinates:xyz")
    assert len(vc) == 1  # static RDF


def test_detected_corners_and_ids_over_the_image(scene):
    t = scene.tracks
    for f in (0, 12, 39):
        strips = scene.rec.at("/camera/image/detections", "LineStrips2D:strips", f)
        labels = scene.rec.at("/camera/image/detections", "LineStrips2D:labels", f)
        here = t.select(t.frame == f)
        assert sorted(labels) == sorted(str(m) for m in here.marker)
        assert ("5" in labels) == (f not in GAP)
        for m, strip in zip(labels, strips, strict=True):
            row = here.select(here.marker == int(m))
            corners = np.stack([row.extra[f"c{i}{a}"] for i in range(4) for a in "xy"])
            np.testing.assert_allclose(np.asarray(strip)[:4].ravel(), corners.ravel(),
                                       atol=1e-3)
        pts = scene.rec.at("/camera/image/detections/corners", "Points2D:positions", f)
        assert len(pts) == 4 * len(here)


def test_marker_poses_clear_in_gaps_and_trails(scene):
    t = scene.tracks.of_marker(3)
    _, trans = scene.rec.rows("/camera/markers/3", "Transform3D:translation")
    np.testing.assert_allclose(np.asarray(trans)[:, 0], t.position, atol=1e-6)
    _, quat = scene.rec.rows("/camera/markers/3", "Transform3D:quaternion")
    np.testing.assert_allclose(np.asarray(quat)[:, 0], t.quat_xyzw, atol=1e-6)
    clear_frames, _ = scene.rec.rows("/camera/markers/5", "Clear:is_recursive")
    assert clear_frames == [GAP.start]
    assert scene.rec.rows("/camera/markers/3", "Clear:is_recursive")[0] == []
    strip = np.asarray(scene.rec.at("/camera/trails/markers/3", "LineStrips3D:strips", 39)[0])
    assert len(strip) == min(TRAIL_FRAMES, N_FRAMES)
    np.testing.assert_allclose(strip[-1], t.position[-1], atol=1e-6)


def test_part_poses_with_trails(scene):
    m3 = scene.tracks.of_marker(3)
    _, trans = scene.rec.rows("/camera/parts/p1", "Transform3D:translation")
    np.testing.assert_allclose(np.asarray(trans)[:, 0], m3.position, atol=1e-6)
    _, mats = scene.rec.rows("/camera/parts/p1", "Transform3D:mat3x3")
    R_back = np.asarray(mats[5][0]).reshape(3, 3).T  # column-major
    np.testing.assert_allclose(R_back, Rotation.from_quat(m3.quat_xyzw[5]).as_matrix(),
                               atol=1e-6)
    labels = scene.rec.at("/camera/parts/p0", "Points3D:labels", 0)
    assert labels == ["p0 [1, 2]"]
    strip = np.asarray(scene.rec.at("/camera/trails/parts/p1", "LineStrips3D:strips", 20)[0])
    np.testing.assert_allclose(strip, m3.position[:21], atol=1e-6)


def test_super_marker_grouping_by_colour(scene):
    colour = {m: scene.rec.at(f"/camera/markers/{m}", "Points3D:colors", 20)[0]
              for m in (1, 2, 3, 5, 7)}
    assert colour[1] == colour[2]
    assert len({colour[m] for m in (1, 3, 5, 7)}) == 4
    labels = scene.rec.at("/camera/image/detections", "LineStrips2D:labels", 20)
    cols = scene.rec.at("/camera/image/detections", "LineStrips2D:colors", 20)
    by_id = dict(zip(labels, cols, strict=True))
    assert by_id["1"] == by_id["2"] != by_id["3"]


def test_kinematic_graph_candidates_and_tree(scene):
    edges = scene.rec.at("/graph/candidates", "GraphEdges:edges", 39)
    pairs = {frozenset((e["first"], e["second"])) for e in edges}
    for a, b in [("p0", "p1"), ("p1", "p2"), ("p2", "p3")]:
        assert frozenset((a, f"{a}-{b}")) in pairs and frozenset((f"{a}-{b}", b)) in pairs
    nodes = scene.rec.at("/graph/candidates", "GraphNodes:node_ids", 39)
    assert len(nodes) == 4 + 6  # the parts plus one label node per candidate pair
    tree_type = scene.rec.at("/graph/tree", "GraphEdges:graph_type", 39)
    assert tree_type == [2]  # GraphType.Directed (candidates: 1, undirected)
    assert scene.rec.at("/graph/candidates", "GraphEdges:graph_type", 39) == [1]
    tree = scene.rec.at("/graph/tree", "GraphEdges:edges", 39)
    assert len(tree) == 2 * 3
    tl = scene.rec.at("/graph/tree", "GraphNodes:labels", 39)
    assert {"rotational (-120)", "prismatic (-200)", "lle_gp (-50)"} <= set(tl)
    early = scene.rec.at("/graph/tree", "GraphNodes:labels", 9)
    assert "rigid (5)" in early and len(scene.rec.at("/graph/tree", "GraphEdges:edges", 9)) == 2


def test_link_models_drawn_in_the_parent_frame(scene):
    base = "/model/links"
    # placed with the parent's pose over time
    _, trans = scene.rec.rows(f"{base}/p0-p1", "Transform3D:translation")
    np.testing.assert_allclose(np.asarray(trans)[:, 0], scene.tracks.of_marker(1).position,
                               atol=1e-6)
    # rotation axis along z through the centre, path (arc) at the radius over the range
    vec = np.asarray(scene.rec.at(f"{base}/p0-p1/model/axis", "Arrows3D:vectors", 39)[0])
    np.testing.assert_allclose(np.abs(vec / np.linalg.norm(vec)), [0, 0, 1], atol=1e-6)
    start = np.asarray(scene.rec.at(f"{base}/p0-p1/model/axis", "Arrows3D:origins", 39)[0])
    np.testing.assert_allclose((start + 0.5 * vec)[:2], [0, 0], atol=1e-5)
    arc = np.asarray(scene.rec.at(f"{base}/p0-p1/model/path", "LineStrips3D:strips", 39)[0])
    np.testing.assert_allclose(np.linalg.norm(arc[:, :2], axis=1), ROT_RADIUS, atol=1e-5)
    ang = np.arctan2(arc[:, 1], arc[:, 0])
    q_max = Q[-1]
    assert ang.min() == pytest.approx(0.0, abs=1e-5) and ang.max() == pytest.approx(q_max, 1e-4)
    # prismatic axis and path: along y, from 0 to q_max * 0.05 m
    seg = np.asarray(scene.rec.at(f"{base}/p0-p2/model/path", "LineStrips3D:strips", 39)[0])
    np.testing.assert_allclose(seg[[0, -1]], [[-0.1, 0, 0], [-0.1, 0.05 * q_max, 0]],
                               atol=1e-6)
    np.testing.assert_allclose(seg[:, [0, 2]], np.tile([-0.1, 0], (len(seg), 1)), atol=1e-6)
    vec = np.asarray(scene.rec.at(f"{base}/p0-p2/model/axis", "Arrows3D:vectors", 39)[0])
    np.testing.assert_allclose(vec / np.linalg.norm(vec), [0, 1, 0], atol=1e-6)
    # LLE/GP ghost poses: the model over its latent grid (25 values), 3 axis strips each,
    # on the marker's true path (0, -0.1, 0.02 q)
    ghosts = scene.rec.at(f"{base}/p0-p3/model/ghosts", "LineStrips3D:strips", 39)
    assert len(ghosts) == 3 * 25
    origins = np.asarray(scene.rec.at(f"{base}/p0-p3/model/ghost_origins",
                                      "Points3D:positions", 39))
    _, S = fitted("lle_gp").sample_grid()
    np.testing.assert_allclose(origins, S[:, :3, 3], atol=1e-6)
    np.testing.assert_allclose(origins[:, :2], np.tile([0, -0.1], (25, 1)), atol=2e-3)
    assert np.all((origins[:, 2] > -2e-3) & (origins[:, 2] < 0.02 * q_max + 2e-3))
    # the early (rigid) model had no p0-p2 link: nothing drawn there before frame 39
    assert min(scene.rec.rows(f"{base}/p0-p2/model/path", "LineStrips3D:strips")[0]) == 39


def test_candidate_costs_over_time_as_plots(scene):
    frames, vals = scene.rec.rows("/plots/cost/p0-p1/rigid", "Scalars:scalars")
    assert frames == [9, 39]
    np.testing.assert_allclose(np.ravel(vals), [5.0, 300.0])
    frames, vals = scene.rec.rows("/plots/cost/p0-p1/rotational", "Scalars:scalars")
    assert frames == [9, 39] and np.ravel(vals).tolist() == [7.0, -120.5]
    for kind in ("prismatic", "lle_gp_1d"):
        assert scene.rec.rows(f"/plots/cost/p0-p1/{kind}", "Scalars:scalars")[0] == [39]
    assert scene.rec.rows("/plots/cost/p0-p2/prismatic", "Scalars:scalars")[1] == [[-200.0]]


def test_markdown_summary_and_blueprint(scene):
    _, media = scene.rec.rows("/summary", "TextDocument:media_type")
    assert all("markdown" in m[0] for m in media)
    text = scene.rec.at("/summary", "TextDocument:text", 39)[0]
    for word in ("rotational", "prismatic", "lle_gp", "| p0 | 1, 2 |", "turns 0.0° to 55.9°"):
        assert word in text
    assert "rigid" in scene.rec.at("/summary", "TextDocument:text", 9)[0]
    bps = scene.rec.reader.blueprints()
    assert bps
    kinds = set()
    for ch in scene.rec.reader.store(store=bps[-1]).stream().to_chunks():
        rb = ch.to_record_batch()
        if "ViewBlueprint:class_identifier" in rb.schema.names:
            kinds |= {v[0] for v in rb.column("ViewBlueprint:class_identifier").to_pylist()}
    assert {"3D", "2D", "Graph", "TimeSeries", "TextDocument"} <= kinds


def test_mp4v_video_is_reencoded_to_h264_with_a_sample_per_frame(tmp_path):
    import av
    video = tmp_path / "mp4v.mp4"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), FPS, (320, 240))
    for i in range(5):
        w.write(np.full((240, 320, 3), 40 * i, np.uint8))
    w.release()
    path = tmp_path / "t.rrd"
    write_track_recording(path, video, INTRINSICS, make_tracks(), recording_id="r-1")
    rec = Rec(path)
    assert rec.entry.recording_id == "r-1"
    frames, samples = rec.rows("/camera/image", "VideoStream:sample")
    assert frames == list(range(5))
    with av.open(io.BytesIO(b"".join(bytes(v[0]) for v in samples)), format="h264") as c:
        assert c.streams.video[0].codec_context.name == "h264"
        assert len(list(c.decode(video=0))) == 5
    assert len(rec.rows("/camera/markers/7", "Transform3D:translation")[0]) == N_FRAMES
    assert read_recording_summary(path)["video"] is True


def test_junk_video_writes_the_rest_with_a_warning(tmp_path, caplog):
    video = tmp_path / "junk.mp4"
    video.write_bytes(b"not a video at all" * 10)
    path = tmp_path / "t.rrd"
    with caplog.at_level(logging.WARNING, logger="vision_artic.recording.video"):
        write_track_recording(path, video, INTRINSICS, make_tracks(), recording_id="r-2")
    assert any("junk.mp4" in r.getMessage() and "no video" in r.getMessage()
               for r in caplog.records)
    rec = Rec(path)
    assert rec.entry.recording_id == "r-2"
    assert rec.rows("/camera/image", "VideoStream:sample")[1] == []
    assert rec.rows("/camera/image", "VideoStream:codec")[1] == []
    assert len(rec.rows("/camera/markers/7", "Transform3D:translation")[0]) == N_FRAMES
    assert read_recording_summary(path)["video"] is False


def test_learn_recording_without_pairs_or_part_tracks(tmp_path):
    path = tmp_path / "learn.rrd"
    model = make_model(with_pairs=False)
    write_learn_recording(path, make_tracks(), model)
    rec = Rec(path)
    assert "/camera/image" not in rec.batches  # no camera, no video
    edges = rec.at("/graph/candidates", "GraphEdges:edges", 0)
    assert len(edges) == 2 * 3  # the tree's links stand in for the missing pairs
    _, trans = rec.rows("/camera/parts/p2", "Transform3D:translation")
    assert len(trans) == N_FRAMES - len(GAP)
    assert "| p0-p2 | prismatic |" in rec.at("/summary", "TextDocument:text", 0)[0]


def test_bad_input_leaves_no_file(tmp_path):
    path = tmp_path / "bad.rrd"
    with pytest.raises(VisionArticError, match="model must be a KinematicModel, got dict"):
        write_learn_recording(path, make_tracks(), {"links": "nope"})
    with pytest.raises(VisionArticError, match="video file not found"):
        write_process_recording(path, tmp_path / "missing.mp4", INTRINSICS, make_tracks(),
                                make_model())
    assert list(tmp_path.iterdir()) == []


def test_failed_candidates_and_two_lle_gp_dofs_are_kept_apart():
    from vision_artic.report import model_markdown

    cands = candidates(("rigid", 0, 9.0), ("lle_gp", 1, np.nan), ("lle_gp", 2, -3.0))
    cands[1].failed = "ValueError: too few samples"
    lk = link("lle_gp", -3.0, {}, cands)
    text = model_markdown(KinematicModel(parts=["p0", "p3"], markers={"p0": [0], "p3": [1]},
                                         root="p0", links=[lk]))
    cands = text.split("Candidate costs")[1]
    # cheapest first, the failed candidate last, saying why
    assert cands.index("lle_gp/2 -3") < cands.index("rigid 9") < cands.index(
        "lle_gp/1 failed (ValueError: too few samples)")


# ----------------------------------------------------------------------- static camera, names

FAST = LearnConfig(selection=SelectionConfig(repeats=1, max_dof=1), n_jobs=1, progress=False)


@pytest.fixture(scope="module")
def camera_scene(tmp_path_factory) -> SimpleNamespace:
    """Markers 3 (named "door") and 5 seen from a static camera, learned with the camera as
    the part ``camera`` (no markers, the identity pose, the root); recorded with the part
    tracks (process) and without them (learn: the parts rebuilt from the model)."""
    d = tmp_path_factory.mktemp("camrec")
    video = d / "video.mp4"
    make_video(video)
    tracks = make_tracks()
    tracks = tracks.select(np.isin(tracks.marker, [3, 5]))
    tracks.names = {3: "door"}
    parts = PartTracks.from_tracks(tracks).with_static_camera()
    model = learn(parts, FAST)
    process, learned = d / "process.rrd", d / "learn.rrd"
    write_process_recording(process, video, INTRINSICS, tracks, model, part_tracks=parts)
    write_learn_recording(learned, tracks, model)
    return SimpleNamespace(tracks=tracks, model=model, path=process, rec=Rec(process),
                           learned=Rec(learned))


def test_static_camera_part_is_drawn_at_the_identity(camera_scene):
    assert camera_scene.model.root == CAMERA_PART and camera_scene.model.markers["camera"] == []
    for rec in (camera_scene.rec, camera_scene.learned):
        frames, trans = rec.rows("/camera/parts/camera", "Transform3D:translation")
        assert frames == list(range(N_FRAMES))
        np.testing.assert_array_equal(np.asarray(trans)[:, 0], 0.0)
        _, mats = rec.rows("/camera/parts/camera", "Transform3D:mat3x3")
        np.testing.assert_array_equal(np.asarray(mats)[:, 0],
                                      np.tile(np.eye(3).ravel(), (N_FRAMES, 1)))
        assert rec.at("/camera/parts/camera", "Points3D:labels", 0) == ["camera"]
        assert rec.at("/camera/parts/camera", "Points3D:colors", 0) == [
            int.from_bytes(bytes(FIXED_FRAME_COLOUR), "big")]
        assert "/camera/trails/parts/camera" not in rec.batches  # the fixed frame stays put
        assert "/camera/trails/parts/p0" in rec.batches
        # links from the camera are placed with its pose: the identity
        for lk in camera_scene.model.links:
            if lk.parent == CAMERA_PART:
                _, t = rec.rows(f"/model/links/{lk.name}", "Transform3D:translation")
                assert len(t) == N_FRAMES and not np.any(np.asarray(t))


def test_static_camera_in_the_graph_colours_and_summary(camera_scene):
    rec = camera_scene.rec
    nodes = rec.at("/graph/tree", "GraphNodes:node_ids", 39)
    labels = rec.at("/graph/tree", "GraphNodes:labels", 39)
    assert nodes[:3] == ["camera", "p0", "p1"]
    assert labels[:3] == ["camera", "p0 door [3]", "p1 [5]"]
    edges = rec.at("/graph/tree", "GraphEdges:edges", 39)
    assert any(e["first"] == "camera" for e in edges)
    assert len(rec.at("/graph/candidates", "GraphNodes:node_ids", 39)) == 3 + 3
    # markers keep their own colours (the camera has none); a part is its marker's colour
    c3 = rec.at("/camera/markers/3", "Points3D:colors", 20)
    assert c3 != rec.at("/camera/markers/5", "Points3D:colors", 20)
    assert rec.at("/camera/parts/p0", "Points3D:colors", 20) == c3
    text = rec.at("/summary", "TextDocument:text", 39)[0]
    assert "**root** `camera`" in text
    assert "| camera | - | none (the fixed frame) |" in text and "| p0 | door | 3 |" in text


def test_marker_names_label_markers_parts_and_detections(camera_scene):
    rec = camera_scene.rec
    assert rec.at("/camera/markers/3", "Points3D:labels", 0) == ["3 door"]
    assert rec.at("/camera/markers/5", "Points3D:labels", 0) == ["5"]
    assert rec.at("/camera/parts/p0", "Points3D:labels", 0) == ["p0 door [3]"]
    assert sorted(rec.at("/camera/image/detections", "LineStrips2D:labels", 20)) == [
        "3 door", "5"]
    assert read_tracks_from_recording(camera_scene.path).names == {3: "door"}


def test_inspect_shows_the_camera_part_and_the_names(camera_scene, capsys):
    assert main(["inspect", str(camera_scene.path)]) == 0
    out = capsys.readouterr().out
    assert "model: root camera, 3 parts" in out
    assert "    camera     no markers (the fixed frame)" in out
    assert "    p0 (door)  marker 3" in out and "    p1         marker 5" in out
    assert "rows of markers 3 (door), 5" in out
    assert read_recording_summary(camera_scene.path)["marker_names"] == {"3": "door"}


def test_a_screw_is_drawn_as_its_helix_and_axis_a_ball_as_its_centre():
    """The family's drawing: a helical link's path is the helix (advancing along the
    axis arrow as it turns), a spherical link marks its centre and labels it there."""
    from vision_artic.learning.models.helical import HelicalLink
    from vision_artic.learning.models.spherical import SphericalLink
    from vision_artic.recording.model import link_drawings

    axis, c = np.array([0.0, 0.0, 1.0]), np.array([0.05, 0.0, 0.0])
    T0 = make_transforms(None, np.array([[0.15, 0.0, 0.1]]))
    q = np.linspace(0.0, 5.0, 80)
    T = HelicalLink.sim_motion(q[:, None], axis, c, {"pitch": 0.01}) @ T0
    link = Link(parent="p0", child="p1", model=HelicalLink(sigma_position=0.001).fit(T),
                cost=0.0, error={}, candidates=[], n=len(T), fit_poses=T)
    d = link_drawings(link)
    path = d["path"].as_component_batches()[0].as_arrow_array().to_pylist()[0]
    path = np.asarray(path)
    assert np.ptp(path[:, 2]) == pytest.approx(0.05, abs=1e-3)  # 5 rad x 10 mm/rad
    radius = np.linalg.norm(path[:, :2] - c[:2], axis=1)
    np.testing.assert_allclose(radius, 0.1, atol=1e-6)
    assert "axis" in d and "centre" not in d
    qb = np.random.default_rng(0).uniform(-0.4, 0.4, (60, 3))
    B = SphericalLink.sim_motion(qb, None, c, {}) @ T0
    ball = Link(parent="p0", child="p1", model=SphericalLink().fit(B), cost=0.0, error={},
                candidates=[], n=len(B), fit_poses=B)
    d = link_drawings(ball)
    assert "centre" in d and "axis" not in d and "path" not in d
    centre = d["centre"].as_component_batches()[0].as_arrow_array().to_pylist()[0]
    np.testing.assert_allclose(centre, c, atol=1e-9)
