"""Every input OpenCV reads shows its frames in the recording: checked by reading the
.rrd back with rerun's own reader and decoding the embedded video stream with PyAV."""

from __future__ import annotations

import io
import logging
from pathlib import Path
from types import SimpleNamespace

import av
import cv2
import numpy as np
import pytest
import rerun as rr
import rerun.chunk as rr_chunk

from vision_artic.errors import VisionArticError
from vision_artic.io.h264 import h264_samples
from vision_artic.io.video import DEFAULT_IMAGE_FPS, open_frames
from vision_artic.recording import video as rv
from vision_artic.recording.video import log_video, playable_video

W, H = 320, 240
FPS = 10.0
N = 20  # 2 s at 10 fps


def frame_image(i: int, w: int = W, h: int = H) -> np.ndarray:
    """A BGR frame with texture and a square moving 8 px a frame (frames differ)."""
    y, x = np.mgrid[0:h, 0:w]
    img = np.stack([(x * 255 // w), (y * 255 // h), np.full_like(x, 90)], -1).astype(np.uint8)
    cv2.rectangle(img, (8 + 8 * i, 60), (68 + 8 * i, 140), (255, 255, 255), -1)
    cv2.putText(img, str(i), (20, 220), cv2.FONT_HERSHEY_SIMPLEX, 1.5, (0, 0, 0), 3)
    return img


def write_opencv(path: Path, fourcc: str) -> Path:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), FPS, (W, H))
    assert w.isOpened()
    for i in range(N):
        w.write(frame_image(i))
    w.release()
    return path


def write_images(folder: Path, w: int = W, h: int = H) -> Path:
    folder.mkdir()
    for i in range(N):
        cv2.imwrite(str(folder / f"{i:04d}.png"), frame_image(i, w, h))
    return folder


def write_h264(path: Path, b_frames: int = 0) -> Path:
    with av.open(str(path), "w") as c:
        s = c.add_stream("libx264", rate=int(FPS))
        s.width, s.height, s.pix_fmt = W, H, "yuv420p"
        s.options = {"bf": str(b_frames)}
        for i in range(N):
            for p in s.encode(av.VideoFrame.from_ndarray(frame_image(i), format="bgr24")):
                c.mux(p)
        c.mux(s.encode())
    return path


def stream_rows(path: Path) -> SimpleNamespace:
    """The video stream at camera/image of a saved .rrd: its codec, and its samples with
    their frames, times (s) and key-frame flags in frame order."""
    reader = rr_chunk.RrdReader(path)
    store = reader.store(store=reader.recordings()[0])
    out = SimpleNamespace(codec=None, frames=[], times=[], samples=[], keys=[], assets=0)
    for chunk in store.stream().to_chunks():
        rb = chunk.to_record_batch()
        if (rb.schema.metadata or {}).get(b"rerun:entity_path") != b"/camera/image":
            continue
        names = rb.schema.names
        out.assets += sum(n.startswith("AssetVideo:") for n in names)
        if "VideoStream:codec" in names:
            assert out.codec is None and "frame" not in names, "the codec, static, once"
            out.codec = rb.column("VideoStream:codec").to_pylist()[0][0]
        if "VideoStream:sample" in names:
            out.frames += rb.column("frame").to_pylist()
            out.times += list(rb.column("time").cast("int64").to_numpy() * 1e-9)
            out.samples += [bytes(v[0]) for v in rb.column("VideoStream:sample").to_pylist()]
            out.keys += [v[0] for v in rb.column("VideoStream:is_keyframe").to_pylist()]
    order = np.argsort(out.frames, kind="stable")
    for k in ("frames", "times", "samples", "keys"):
        setattr(out, k, [getattr(out, k)[i] for i in order])
    return out


def record(tmp_path: Path, source: Path | str, **kwargs) -> SimpleNamespace:
    """Log ``source``'s video into a saved .rrd and read the camera/image entity back."""
    path = tmp_path / "rec.rrd"
    rec = rr.RecordingStream("vision_artic_test")
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    rec.save(path)
    ts = log_video(rec, source, **kwargs)
    rec.flush()
    rec.disconnect()
    out = stream_rows(path)
    out.ts = ts
    out.blob = b"".join(out.samples) or None
    return out


def decode(blob: bytes, fmt: str = "h264") -> tuple[list[np.ndarray], list[int], str]:
    """BGR frames, their timestamps (ns; none from a raw H.264 stream) and the codec of a
    video held in memory: an Annex B H.264 stream (``fmt="h264"``) or an MP4 (None)."""
    with av.open(io.BytesIO(blob), format=fmt) as c:
        s = c.streams.video[0]
        codec = s.codec_context.name
        frames, ts = [], []
        for f in c.decode(s):
            frames.append(f.to_ndarray(format="bgr24"))
            if f.pts is not None and fmt is None:
                ts.append(round(float(f.pts * f.time_base) * 1e9))
    return frames, ts, codec


def source_frames(source: Path) -> list[np.ndarray]:
    return [img for _, _, img in open_frames(source)]


@pytest.fixture
def inputs(tmp_path) -> dict[str, Path]:
    return {"mp4v": write_opencv(tmp_path / "mp4v.mp4", "mp4v"),
            "mjpeg": write_opencv(tmp_path / "webcam.avi", "MJPG"),
            "images": write_images(tmp_path / "shots")}


@pytest.mark.parametrize("kind", ["mp4v", "mjpeg", "images"])
def test_unplayable_input_is_reencoded_to_h264_frame_for_frame(tmp_path, inputs, kind):
    source = inputs[kind]
    fps = DEFAULT_IMAGE_FPS if kind == "images" else FPS
    got = record(tmp_path, source)
    assert got.codec == rr.VideoCodec.H264.value and got.assets == 0
    frames, _, codec = decode(got.blob)
    assert codec == "h264" and len(frames) == N
    np.testing.assert_allclose(got.ts, np.arange(N) / fps * 1e9, atol=2e4)  # 90 kHz ticks
    # one sample per frame, each at its own time on both timelines; a key frame first
    assert got.frames == list(range(N)) and len(got.samples) == N
    assert got.keys[0] is True
    np.testing.assert_allclose(got.times, np.arange(N) / fps, atol=1e-4)
    # the pixels are the source's, frame for frame (not a neighbour's)
    src = source_frames(source)
    for k in (0, N // 2, N - 1):
        err = np.abs(frames[k].astype(float) - src[k]).mean()
        other = np.abs(frames[k].astype(float) - src[(k + 3) % N]).mean()
        assert err < 3.0, (k, err)
        assert other > 3 * err, (k, err, other)


def test_h264_mp4_is_kept_as_is(tmp_path):
    source = write_h264(tmp_path / "h264.mp4")
    workdir = tmp_path / "work"
    assert playable_video(source, workdir=workdir) == source
    assert not workdir.exists()  # nothing re-encoded
    got = record(tmp_path, source, workdir=workdir)
    # the source's own samples (re-framed to Annex B), decoding to the source's pixels
    assert got.samples == [b for b, _, _ in h264_samples(source)]
    assert got.frames == list(range(N))
    np.testing.assert_allclose(got.ts, np.arange(N) / FPS * 1e9, atol=1e3)
    with av.open(str(source)) as c:
        original = [f.to_ndarray(format="bgr24") for f in c.decode(video=0)]
    frames, _, _ = decode(got.blob)
    assert len(frames) == N
    assert all(np.array_equal(a, b) for a, b in zip(frames, original, strict=True))
    assert not workdir.exists()


def test_h264_with_b_frames_is_reencoded(tmp_path):
    """rerun's video streams have no B-frames: such an H.264 MP4 is re-encoded."""
    source = write_h264(tmp_path / "bframes.mp4", b_frames=2)
    with av.open(str(source)) as c:
        assert c.streams.video[0].codec_context.has_b_frames
    out = playable_video(source, workdir=tmp_path / "work")
    assert out == tmp_path / "work" / "bframes.h264.mp4"
    with av.open(str(out)) as c:
        assert not c.streams.video[0].codec_context.has_b_frames
    got = record(tmp_path, source)
    assert len(decode(got.blob)[0]) == N and got.frames == list(range(N))


def test_samples_are_sent_a_block_at_a_time(tmp_path, inputs, monkeypatch):
    """The video reaches the recording's sink in blocks of SAMPLES_PER_SEND frames while
    the MP4 is read, never as one asset holding the whole file."""
    monkeypatch.setattr(rv, "SAMPLES_PER_SEND", 6)
    sent: list[tuple[str, int]] = []
    n_read = 0

    def counting(path):
        nonlocal n_read
        for item in h264_samples(path):
            n_read += 1
            yield item

    class Rec:
        def log(self, entity, archetype, static=False):
            assert not isinstance(archetype, rr.AssetVideo)
            sent.append((type(archetype).__name__, n_read))

        def send_columns(self, entity, indexes, columns):
            sent.append(("samples", n_read))  # how many frames were read when it was sent

        def flush(self):
            sent.append(("flush", n_read))

    monkeypatch.setattr(rv, "h264_samples", counting)
    ts = log_video(Rec(), inputs["mp4v"])
    assert len(ts) == N
    assert sent[0] == ("VideoStream", 0)  # the codec, before any frame is read
    assert [n for k, n in sent if k == "samples"] == [6, 12, 18, 20]
    # and waits for each block to reach the file before reading on
    assert [k for k, _ in sent[1:]] == ["samples", "flush"] * 4


def test_reencoded_copy_is_kept_in_workdir(tmp_path, inputs):
    workdir = tmp_path / "work"
    out = playable_video(inputs["mp4v"], workdir=workdir)
    assert out == workdir / "mp4v.h264.mp4" and out.is_file()
    assert [p.name for p in workdir.iterdir()] == ["mp4v.h264.mp4"]  # atomic: no temp left
    frames, _, codec = decode(out.read_bytes(), fmt=None)
    assert codec == "h264" and len(frames) == N


def test_image_glob_is_reencoded_under_a_plain_name(tmp_path):
    write_images(tmp_path / "shots")
    out = playable_video(tmp_path / "shots" / "*.png", workdir=tmp_path / "work")
    assert out == tmp_path / "work" / "video.h264.mp4"
    assert len(decode(out.read_bytes(), fmt=None)[0]) == N


def test_odd_sized_images_are_padded_not_shifted(tmp_path):
    source = write_images(tmp_path / "odd", w=W + 1, h=H + 1)
    frames, _, _ = decode(record(tmp_path, source).blob)
    assert len(frames) == N and frames[0].shape == (H + 2, W + 2, 3)
    src = source_frames(source)
    err = np.abs(frames[5][:H + 1, :W + 1].astype(float) - src[5]).mean()
    assert err < 3.0


def test_time_timeline_follows_the_given_frame_times(tmp_path, inputs):
    times = 0.5 + np.arange(N) * 0.04
    got = record(tmp_path, inputs["mjpeg"], frame_times=times)
    np.testing.assert_allclose(got.times, times, atol=1e-6)
    np.testing.assert_allclose(got.ts, np.arange(N) / FPS * 1e9, atol=2e4)  # video's own
    got = record(tmp_path, inputs["mjpeg"], frame_times=lambda f: 2.0 * f)
    np.testing.assert_allclose(got.times, 2.0 * np.arange(N), atol=1e-6)
    got = record(tmp_path, inputs["mjpeg"], frame_times=lambda f: None)
    np.testing.assert_allclose(got.times, np.arange(N) / FPS, atol=1e-4)
    with pytest.raises(VisionArticError, match="frame_times holds 3 times"):
        record(tmp_path, inputs["mjpeg"], frame_times=times[:3])


def test_missing_source_raises_and_unreadable_one_logs_no_video(tmp_path, caplog):
    with pytest.raises(VisionArticError, match="video file not found"):
        record(tmp_path, tmp_path / "missing.mp4")
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"not a video at all" * 10)
    with caplog.at_level(logging.WARNING, logger="vision_artic.recording.video"):
        got = record(tmp_path, junk)
    assert got.ts is None and got.blob is None and got.samples == []
    assert any("no video" in r.getMessage() for r in caplog.records)


def test_truncated_video_keeps_the_frames_before(tmp_path, caplog):
    full = write_opencv(tmp_path / "full.avi", "MJPG").read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(full[: len(full) * 2 // 3])
    n_readable = 0
    cap = cv2.VideoCapture(str(cut))
    while cap.read()[0]:
        n_readable += 1
    cap.release()
    assert 0 < n_readable < N
    with caplog.at_level(logging.WARNING, logger="vision_artic.recording.video"):
        got = record(tmp_path, cut)
    frames, _, _ = decode(got.blob)
    assert len(frames) == n_readable and got.frames == list(range(n_readable))
    assert any("keeps the frames before" in r.getMessage() for r in caplog.records)


def test_track_cli_records_an_image_folder_with_its_video(tmp_path):
    """`vision-artic track FOLDER --rrd`: the recording shows the images as an H.264 video,
    a frame reference per image, under the detections."""
    from test_detect import pose

    from vision_artic.cli.main import main
    from vision_artic.io.calibration import write_calibration
    from vision_artic.recording.reader import read_recording_summary
    from vision_artic.render import Rasterizer, default_camera, render_markers_image

    cam = default_camera(W, H)
    folder = tmp_path / "shots"
    folder.mkdir()
    rast = Rasterizer(cam, 2)
    n = 6
    for i in range(n):
        img = render_markers_image(cam, [(1, 0.06, pose((0.02 * i, 0.0, 0.5), (20, 10, 5)))],
                                   supersample=2, seed=i, rasterizer=rast)
        cv2.imwrite(str(folder / f"{i:04d}.png"), img)
    calib = tmp_path / "calib.yaml"
    write_calibration(calib, cam.intrinsics)
    rrd = tmp_path / "rec.rrd"
    rc = main(["track", str(folder), "--calib", str(calib), "--dict", "DICT_APRILTAG_36h11",
               "--marker-size", "0.06", "-o", str(tmp_path / "t.csv"), "--rrd", str(rrd),
               "--no-progress"])
    assert rc == 0
    summary = read_recording_summary(rrd)
    assert summary["video"] is True and summary["markers"] == [1]
    got = stream_rows(rrd)
    blob, refs = b"".join(got.samples), got.frames
    frames, _, codec = decode(blob)
    assert codec == "h264" and len(frames) == n and refs == list(range(n))
    err = np.abs(frames[3].astype(float) - cv2.imread(str(folder / "0003.png"))).mean()
    assert err < 3.0


def test_long_recordings_are_sent_in_blocks_with_the_same_rows(tmp_path, monkeypatch):
    """Marker and part poses, trails and detections go out ROWS_PER_SEND rows at a time
    (what is built in memory at once), and the recording holds the same rows as in one
    send per entity."""
    from test_recording import (
        INTRINSICS,
        N_FRAMES,
        Rec,
        make_model,
        make_tracks,
        make_video,
    )

    import vision_artic.recording.tracks as rtracks
    from vision_artic.recording.stream import PacedRecordingStream
    from vision_artic.recording.writer import write_process_recording

    sends: list[str] = []
    send = PacedRecordingStream.send_columns

    def counted(self, entity, *args, **kwargs):
        sends.append(entity)
        send(self, entity, *args, **kwargs)

    monkeypatch.setattr(PacedRecordingStream, "send_columns", counted)

    video = tmp_path / "video.mp4"
    make_video(video)
    tracks, model = make_tracks(), make_model()

    def content(rows_per_send: int) -> tuple[dict, dict]:
        monkeypatch.setattr(rtracks, "ROWS_PER_SEND", rows_per_send)
        sends.clear()
        path = tmp_path / f"rec_{rows_per_send}.rrd"
        write_process_recording(path, video, INTRINSICS, tracks, model,
                                groups=[[1, 2], [3], [5], [7]], recording_id="r")
        rec = Rec(path)
        out = {}
        for ent, batches in rec.batches.items():
            if ent == "/__properties":  # the recording's start time
                continue
            for name in {n for b in batches for n in b.schema.names}:
                if name not in ("frame", "time", "rerun.controls.RowId"):
                    frames, values = rec.rows(ent, name)
                    out[ent, name] = sorted(zip(frames, map(repr, values), strict=True))
        return out, {e: sends.count(e) for e in ("camera/markers/1", "camera/trails/markers/1",
                                                 "camera/parts/p0", "camera/image/detections")}

    whole, n_whole = content(10_000)
    blocks, n_blocks = content(7)
    assert blocks == whole
    assert set(n_whole.values()) == {1}
    assert set(n_blocks.values()) == {-(-N_FRAMES // 7)}  # 40 frames, each seen
