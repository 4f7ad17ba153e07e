"""The tracker's observations resolved into tracks as they come, in bounded memory.

Each marker's observations (both pose candidates, corners) go through, in blocks of
:data:`BLOCK` consecutive observations of that marker:

1. the corner noise (:func:`~vision_artic.tracking.poses.corner_noise` with the block's
   own reprojection errors; the image speed looks one observation beyond either end)
   times ``sqrt`` of :func:`~vision_artic.tracking.poses.repeated_views` (the block is
   one of its counting blocks);
2. the ambiguity resolution (:class:`~vision_artic.tracking.poses.OnlineViterbi`, across
   blocks: an observation's choice is committed once the two survivor paths merged
   before it, as in the whole-sequence Viterbi; :data:`MAX_LAG` bounds the wait);
3. with ``smoothing="cv"``, :func:`~vision_artic.tracking.smoothing.smooth_track` of the
   block, its window chosen on the block, its neighbours within a half-window as
   context;
4. the rows: invalid and too oblique poses dropped, the rest in (frame, marker) order
   once no marker can still add an earlier row.

A block also ends when its marker has not been seen for :data:`CLOSE_AFTER_FRAMES`
frames, when it spans :data:`SPAN_FRAMES` frames, and at the end of the input. A track
of at most :data:`BLOCK` observations within :data:`SPAN_FRAMES` frames comes out exactly
as resolved over the whole sequence; a longer one differs only in that the noise level
and the smoothing window are chosen per block (the Viterbi across blocks is the
whole-sequence one unless :data:`MAX_LAG` forced it).
"""

from __future__ import annotations

import copy
import logging
from collections.abc import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.core.track_config import TrackConfig
from vision_artic.core.tracks import CORNER_COLUMNS, Tracks, empty_tracks
from vision_artic.geometry import view_angles
from vision_artic.tracking.poses import (
    REPEAT_BLOCK,
    OnlineViterbi,
    corner_noise,
    is_valid_pose,
    repeated_views,
)
from vision_artic.tracking.smoothing import HALF_WINDOWS, smooth_context, smooth_track

log = logging.getLogger(__name__)

#: Observations per block of a marker (those of :func:`repeated_views`).
BLOCK = REPEAT_BLOCK
#: A marker's open block ends after it has not been seen for this many frames.
CLOSE_AFTER_FRAMES = REPEAT_BLOCK
#: A marker's open block ends once it spans this many frames (a marker seen now and then
#: must not hold the other markers' finished rows back for long).
SPAN_FRAMES = 2 * REPEAT_BLOCK
#: Most observations of a marker whose ambiguity is left unresolved while the survivor
#: paths have not merged (then the older half follows the best path so far).
MAX_LAG = 2 * REPEAT_BLOCK
#: Observations kept before the first unfinished one: the speed's and the smoothing's
#: look-back.
KEEP_BEHIND = max(HALF_WINDOWS) + 1
#: Columns of the finished rows beyond the contract's.
EXTRA_COLUMNS = CORNER_COLUMNS + ["reproj_err", "ambiguity"]

#: Field -> (shape of one row, dtype) of a marker's buffered observations: frame, time
#: (s), both ``cam_T_marker`` candidates (metres), their errors (px), the corners (px),
#: the ambiguity ratio, the corner noise (px), the chosen candidate, its pose and the
#: smoothed pose.
OBS_FIELDS: dict[str, tuple[tuple[int, ...], type]] = {
    "frame": ((), np.int64), "time": ((), np.float64), "cand": ((2, 4, 4), np.float64),
    "err": ((2,), np.float64), "corners": ((4, 2), np.float64),
    "ambiguity": ((), np.float64), "sigma": ((), np.float64), "choice": ((), np.int64),
    "pose": ((4, 4), np.float64), "smooth": ((4, 4), np.float64)}
#: Key prefix of the unsmoothed rows beside the finished ones (:class:`Collector`'s
#: ``raw_sink``).
RAW_PREFIX = "raw_"
#: Field -> (shape, dtype) of a finished row.
ROW_FIELDS: dict[str, tuple[tuple[int, ...], type]] = {
    "frame": ((), np.int64), "time": ((), np.float64), "marker": ((), np.int64),
    "position": ((3,), np.float64), "quat": ((4,), np.float64),
    "corners": ((8,), np.float64), "reproj_err": ((), np.float64),
    "ambiguity": ((), np.float64)}


class _Buffer:
    """Rows of fixed-size fields addressed by a global index; the oldest dropped."""

    def __init__(self, fields: dict[str, tuple[tuple[int, ...], type]]) -> None:
        self.fields = fields
        self.data = {k: np.empty((64, *s), d) for k, (s, d) in fields.items()}
        self.base = 0  # global index of row 0
        self.n = 0  # rows held

    @property
    def end(self) -> int:
        """Global index after the last row."""
        return self.base + self.n

    def append(self, **row) -> None:
        if self.n == len(self.data["frame"]):
            self.data = {k: np.concatenate([v, np.empty_like(v)]) for k, v in self.data.items()}
        for k, v in row.items():
            self.data[k][self.n] = v
        self.n += 1

    def get(self, name: str, lo: int, hi: int) -> np.ndarray:
        """Field ``name`` of the global rows ``[lo, hi)`` (a view)."""
        return self.data[name][lo - self.base:hi - self.base]

    def drop_before(self, g: int) -> None:
        """Forget the rows before global index ``g``."""
        k = g - self.base
        if k <= 0:
            return
        rest = self.n - k
        cap = max(64, 2 * rest)
        if cap < len(self.data["frame"]) // 2 or k > rest:  # shrink or move when worth it
            self.data = {key: np.concatenate([v[k:self.n], np.empty((max(cap - rest, 0),
                                                                     *v.shape[1:]), v.dtype)])
                         for key, v in self.data.items()}
        else:
            for v in self.data.values():
                v[:rest] = v[k:self.n]
        self.base, self.n = g, rest


class MarkerStream:
    """One marker's observations on their way to finished rows (the module's steps)."""

    def __init__(self, marker: int, config: TrackConfig, kind: str) -> None:
        self.marker = marker
        self.config = config
        self.kind = kind
        self.obs = _Buffer(OBS_FIELDS)
        self.block_start = 0  # first observation without its noise
        self.blocks: list[tuple[int, int]] = []  # noise done, not yet smoothed
        self.viterbi = OnlineViterbi(config.sigma_rot_rad, config.max_gap_frames, MAX_LAG)
        self.n_fed = 0  # observations fed to the Viterbi
        self.n_final = 0  # observations with their final pose
        self.n_out = 0  # observations turned into rows (or dropped)
        self.invalid = 0
        self.grazing = 0
        self.with_raw = False  # rows carry the unsmoothed ones too (RAW_PREFIX keys)

    @property
    def first_pending_frame(self) -> int | None:
        """Frame of the oldest observation not yet a row (None: none)."""
        if self.n_out == self.obs.end:
            return None
        return int(self.obs.get("frame", self.n_out, self.n_out + 1)[0])

    def add(self, frame: int, t: float, cand, corners: np.ndarray) -> None:
        """One observation: ``cand`` its :class:`~vision_artic.tracking.poses.PoseCandidates`
        of the image ``corners`` (4, 2) pixels."""
        self.obs.append(frame=frame, time=t, cand=cand.cam_T_marker, err=cand.reproj_err,
                        corners=corners, ambiguity=cand.ambiguity)

    def _last_frame(self, end: int) -> int:
        return int(self.obs.get("frame", end - 1, end)[0])

    def advance(self, frame: int, final: bool = False) -> dict[str, np.ndarray] | None:
        """Go on as far as the input up to ``frame`` (the latest frame read) allows;
        ``final``: the input ended. The rows finished now (:data:`ROW_FIELDS`), or None."""
        gap = self.config.max_gap_frames
        end = self.obs.end
        if end == 0:
            return None
        while end > self.block_start:
            count = end - self.block_start
            idle = frame - self._last_frame(end)
            if count > BLOCK:
                hi = self.block_start + BLOCK
            elif final or idle >= CLOSE_AFTER_FRAMES or (count == BLOCK and idle >= gap):
                hi = end
            elif count >= 2 and (self._last_frame(end - 1) - self._last_frame(
                    self.block_start + 1) >= SPAN_FRAMES):
                hi = end - 1  # the latest observation is the next block's, its look-ahead
            else:
                break
            self._noise(self.block_start, hi)
            self.blocks.append((self.block_start, hi))
            self.block_start = hi
        # no later observation can be linked to the last: its path ends here
        self._resolve(final or frame - self._last_frame(end) >= gap)
        self._smooth(frame, final)
        return self._rows()

    def _noise(self, lo: int, hi: int) -> None:
        c = self.config
        a, b = max(lo - 1, self.obs.base), min(hi + 1, self.obs.end)
        frames, corners = self.obs.get("frame", a, b), self.obs.get("corners", a, b)
        err = self.obs.get("err", lo, hi)[:, 0]
        # the noise level from the block's errors alone, the speed from its neighbours
        # too: sqrt(s^2 + 0) is s exactly, so the two calls give corner_noise's values
        floor = corner_noise(frames[:1], corners[:1], c.sigma_px, 0.0, c.max_gap_frames,
                             reproj_err=err)[0]
        sigma = corner_noise(frames, corners, floor,
                             c.sigma_blur if self.kind == "video" else 0.0,
                             c.max_gap_frames)[lo - a:hi - a]
        # a view repeated n times is one piece of evidence: each copy weighs 1 / n
        sigma = sigma * np.sqrt(repeated_views(self.obs.get("corners", lo, hi)))
        self.obs.get("sigma", lo, hi)[:] = sigma

    def _resolve(self, flush: bool) -> None:
        lo, hi = self.n_fed, self.block_start
        if hi > lo:
            self.viterbi.push(self.obs.get("frame", lo, hi), self.obs.get("cand", lo, hi),
                              self.obs.get("err", lo, hi), self.obs.get("sigma", lo, hi))
            self.n_fed = hi
        start = self.viterbi.n_committed
        choice = self.viterbi.flush() if flush and hi == self.obs.end \
            else self.viterbi.commit()
        if len(choice):
            self.obs.get("choice", start, start + len(choice))[:] = choice
            cand = self.obs.get("cand", start, start + len(choice))
            self.obs.get("pose", start, start + len(choice))[:] = \
                cand[np.arange(len(choice)), choice]
        if self.config.smoothing != "cv":
            self.n_final = self.viterbi.n_committed

    def _smooth(self, frame: int, final: bool) -> None:
        if self.config.smoothing != "cv":
            self.blocks.clear()
            return
        reach = max(HALF_WINDOWS)
        committed = self.viterbi.n_committed
        while self.blocks:
            lo, hi = self.blocks[0]
            last = int(self.obs.get("frame", hi - 1, hi)[0])
            # every observation within reach after the block is in and committed
            later = self.obs.get("frame", hi, committed)
            if not (final and committed == self.obs.end
                    or (len(later) and later[-1] > last + reach)
                    or (committed == self.obs.end and frame >= last + reach)):
                break
            a = self.obs.base
            frames = self.obs.get("frame", a, committed)
            ca, cb = smooth_context(frames, lo - a, hi - a)
            self.obs.get("smooth", lo, hi)[:] = smooth_track(
                frames[ca:cb], self.obs.get("pose", a + ca, a + cb).copy(),
                own=slice(lo - a - ca, hi - a - ca))
            self.blocks.pop(0)
            self.n_final = hi

    def _rows(self) -> dict[str, np.ndarray] | None:
        lo, hi = self.n_out, self.n_final
        if hi <= lo:
            return None
        smoothed = self.config.smoothing == "cv"
        rows = self._rows_of(self.obs.get("smooth" if smoothed else "pose", lo, hi), lo, hi,
                             count=True)
        if self.with_raw:  # the unsmoothed poses too, dropped by their own checks
            raw = self._rows_of(self.obs.get("pose", lo, hi), lo, hi) if smoothed else rows
            rows = {**rows, **{RAW_PREFIX + k: v for k, v in raw.items()}}
        self.n_out = hi
        self.obs.drop_before(min(hi - KEEP_BEHIND, self.block_start - 1))
        return rows

    def _rows_of(self, T: np.ndarray, lo: int, hi: int, count: bool = False
                 ) -> dict[str, np.ndarray]:
        """The rows of observations ``lo .. hi - 1`` with poses ``T``, without the invalid
        and too oblique ones (counted with ``count``)."""
        err = self.obs.get("err", lo, hi)[np.arange(hi - lo), self.obs.get("choice", lo, hi)]
        ok = is_valid_pose(T) & np.isfinite(err)
        grazing = ok & (view_angles(T) > np.deg2rad(self.config.max_view_angle_deg))
        if count:
            self.invalid += int((~ok).sum())
            self.grazing += int(grazing.sum())
        quat = Rotation.from_matrix(np.where(ok[:, None, None], T[:, :3, :3],
                                             np.eye(3))).as_quat()
        keep = ok & ~grazing
        return {"frame": self.obs.get("frame", lo, hi)[keep].copy(),
                "time": self.obs.get("time", lo, hi)[keep].copy(),
                "marker": np.full(int(keep.sum()), self.marker, np.int64),
                "position": T[keep, :3, 3].copy(), "quat": quat[keep],
                "corners": self.obs.get("corners", lo, hi).reshape(-1, 8)[keep].copy(),
                "reproj_err": err[keep],
                "ambiguity": self.obs.get("ambiguity", lo, hi)[keep].copy()}

    @property
    def held(self) -> int:
        """Observations held."""
        return self.obs.n


class RowStore:
    """Finished rows kept compactly: :data:`ROW_FIELDS` in numpy blocks (no Python
    objects per row)."""

    def __init__(self) -> None:
        self.chunks: list[dict[str, np.ndarray]] = []

    def __len__(self) -> int:
        return sum(len(c["frame"]) for c in self.chunks)

    def add(self, rows: dict[str, np.ndarray]) -> None:
        self.chunks.append(rows)

    def take(self) -> dict[str, np.ndarray]:
        """All rows as one array per field, the chunks emptied field by field (the copy
        costs one field more than the rows)."""
        out = {}
        for k, (s, d) in ROW_FIELDS.items():
            out[k] = np.concatenate([c.pop(k) for c in self.chunks]) if self.chunks \
                else np.empty((0, *s), d)
        self.chunks = []
        return out


def _finished(ready: list[dict[str, np.ndarray]], mark: int, final: bool
              ) -> tuple[list[dict[str, np.ndarray]], dict[str, np.ndarray] | None]:
    """(rows still to wait for, rows before frame ``mark`` (all with ``final``) in (frame,
    marker) order or None)."""
    if not ready:
        return [], None
    rows = _concat(ready)
    out = np.ones(len(rows["frame"]), bool) if final else rows["frame"] < mark
    rest = [{k: v[~out] for k, v in rows.items()}] if not out.all() else []
    if not out.any():
        return rest, None
    order = np.lexsort((rows["marker"][out], rows["frame"][out]))
    return rest, {k: v[out][order] for k, v in rows.items()}


def _concat(chunks: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    if not chunks:
        return {k: np.empty((0, *s), d) for k, (s, d) in ROW_FIELDS.items()}
    return {k: np.concatenate([c[k] for c in chunks]) for k in ROW_FIELDS}


def rows_to_tracks(rows: dict[str, np.ndarray], source: str) -> Tracks:
    """Tracks of finished rows (:data:`ROW_FIELDS`)."""
    if len(rows["frame"]) == 0:
        return empty_tracks(source=source, extra_columns=EXTRA_COLUMNS)
    extra = {name: rows["corners"][:, j] for j, name in enumerate(CORNER_COLUMNS)}
    extra["reproj_err"] = rows["reproj_err"]
    extra["ambiguity"] = rows["ambiguity"]
    return Tracks(frame=rows["frame"], time=rows["time"], marker=rows["marker"],
                  position=rows["position"], quat_xyzw=rows["quat"], extra=extra,
                  source=source)


class Collector:
    """All markers' streams: observations in, finished rows out in (frame, marker) order,
    to ``sink`` (a :class:`Tracks` per batch) and/or kept (``keep``); with ``raw_sink``,
    the same rows unsmoothed go to it (each as the tracker without smoothing drops or
    keeps it), batch by batch beside them."""

    def __init__(self, config: TrackConfig, kind: str = "video", source: str = "",
                 sink: Callable[[Tracks], None] | None = None, keep: bool = True,
                 raw_sink: Callable[[Tracks], None] | None = None) -> None:
        self.config = config
        self.kind = kind
        self.source = source
        self.sink = sink
        self.raw_sink = raw_sink
        self.ready_raw: list[dict[str, np.ndarray]] = []  # the same, unsmoothed
        self.kept = RowStore() if keep else None
        self.streams: dict[int, MarkerStream] = {}
        self.ready: list[dict[str, np.ndarray]] = []  # finished, an earlier row may come
        self.n_added = 0
        self.last_frame = -1
        self._closed: Tracks | None = None

    def __len__(self) -> int:
        """Observations added so far."""
        return self.n_added

    @property
    def held(self) -> int:
        """Observations and finished rows held until they can go out (not those kept)."""
        return sum(s.held for s in self.streams.values()) + \
            sum(len(r["frame"]) for r in self.ready + self.ready_raw)

    def add(self, frame: int, t: float, marker: int, cand, corners: np.ndarray) -> None:
        """One observation (frames increasing)."""
        stream = self.streams.get(marker)
        if stream is None:
            stream = self.streams[marker] = MarkerStream(marker, self.config, self.kind)
            stream.with_raw = self.raw_sink is not None
        stream.add(frame, t, cand, corners)
        self.n_added += 1
        self.last_frame = max(self.last_frame, frame)

    def advance(self, frame: int, final: bool = False) -> None:
        """After ``frame`` was read (its observations added): send what is finished."""
        for s in self.streams.values():
            rows = s.advance(frame, final)
            if rows is not None and len(rows["frame"]):
                self.ready.append({k: rows[k] for k in ROW_FIELDS})
            if rows is not None and self.raw_sink is not None \
                    and len(rows[RAW_PREFIX + "frame"]):
                self.ready_raw.append({k: rows[RAW_PREFIX + k] for k in ROW_FIELDS})
        if not self.ready and not self.ready_raw:
            return
        pending = [f for f in (s.first_pending_frame for s in self.streams.values())
                   if f is not None]
        # no marker can still add a row before its oldest unfinished observation
        mark = min(pending, default=frame + 1)
        self.ready, done = _finished(self.ready, mark, final)
        if done is not None:
            if self.kept is not None:
                self.kept.add(done)
            if self.sink is not None:
                self.sink(rows_to_tracks(done, self.source))
        self.ready_raw, done = _finished(self.ready_raw, mark, final)
        if done is not None and self.raw_sink is not None:
            self.raw_sink(rows_to_tracks(done, self.source))

    def close(self) -> Tracks:
        """End the input: everything out; the kept rows (all of them) as tracks (the same
        on a second call)."""
        if self._closed is not None:
            return self._closed
        self.advance(self.last_frame, final=True)
        invalid = sum(s.invalid for s in self.streams.values())
        grazing = sum(s.grazing for s in self.streams.values())
        if invalid:
            log.warning("%d observations without a valid pose dropped", invalid)
        if grazing:
            log.info("%d observations seen more obliquely than %.0f deg dropped",
                     grazing, self.config.max_view_angle_deg)
        self._closed = empty_tracks(source=self.source, extra_columns=EXTRA_COLUMNS) \
            if self.kept is None else rows_to_tracks(self.kept.take(), self.source)
        return self._closed

    def packed(self) -> Collector:
        """A copy of the state so far, without the sink, to :meth:`finish` later or
        elsewhere (it pickles as a few buffers)."""
        sink, self.sink = self.sink, None
        raw_sink, self.raw_sink = self.raw_sink, None
        try:
            other = copy.deepcopy(self)
        finally:
            self.sink, self.raw_sink = sink, raw_sink
        if other.kept is None:
            other.kept = RowStore()
        return other

    def finish(self) -> Tracks:
        """The tracks as if the input ended here (the collector goes on)."""
        return self.packed().close()
