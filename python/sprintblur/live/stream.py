"""The streaming job: packets in arrival order -> background -> the runner -> 50 ms frames ->
the chain (any method) -> each frame as soon as it is complete.

Every decision depends only on the sequence of packets, never on the wall clock or on how they
were grouped on the way, so the same packets give the same frames bit for bit: the live command
feeds it from the UDP socket, ``run_lvx`` from the recording the live command kept (packets in
the order they arrived), and both write the same frames.

* Time: package timestamps in integer ns; frame k of a segment holds the points with
  ``origin + k * 50 ms <= t < origin + (k + 1) * 50 ms`` (``origin``: the segment's first packet).
  A frame closes once a packet ``lateness`` past its end has arrived (packets reordered on the
  wire within that still count); a packet for a frame already closed is counted late and left
  out. A timestamp that jumps back more than 1 s or forward more than 5 s starts a new segment (a
  sensor that stopped and restarted): open frames are closed, the runner's track starts again.
* Background: voxel occupancy over the first ``background_s`` seconds (the runner in the blocks,
  before the start), in windows of ``background_window``; a voxel occupied in at least
  ``static_fraction`` of them is static scene (``sprintblur.background``, with cells of the
  sensor's view for the far scene). Frames of that period are held and processed once the model
  exists.
* Runner: per frame, the points outside the static voxels (and inside the lane box, if any) are
  split into Euclidean clusters (the C++ core, over the occupied cells of a fifth of the
  tolerance: ``extraction.cell_clusters``) and followed with the constant-velocity prediction of
  ``extraction.follow_runner``, the file path's.
* Chain: SOR per frame (k = 10, l = 2.0) as each frame closes; then, over the last
  ``window_frames`` runner frames, the file path's own steps: ``pipeline.estimate_motion`` (r_t
  from the displacement curve, fitted from the last window's parameters; y_t, z_t from the head
  track; causal) and the method's registry entry (``methods.Method.apply``) for the frames not yet
  emitted. The first ``min_frames`` runner frames are held until the window can be fitted. The
  deskew methods run ``pipeline.process_frames`` over the window and take its newest frame.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from .. import extraction, filters
from ..background import BackgroundModel, OccupancyLearner
from ..config import METHODS, ChainConfig
from ..extraction import ExtractionConfig
from ..frames import Frame
from ..methods import DESKEW_METHODS, MethodInput
from ..methods import method as method_entry
from ..mounting import Mounting
from ..pipeline import estimate_motion, process_frames

RESTART_BACK_NS = 1_000_000_000
RESTART_GAP_NS = 5_000_000_000


@dataclass(frozen=True)
class StreamConfig:
    method: str = "proposed"
    chain: ChainConfig = field(default_factory=lambda: ChainConfig(drop_sparse_frames=True))
    extraction: ExtractionConfig = field(default_factory=ExtractionConfig)
    mount: Mounting = field(default_factory=Mounting)
    extract: bool = True
    background_s: float = 1.0
    background_window: float = 0.2
    background_angle_deg: float = 0.25
    lateness_s: float = 0.01
    window_frames: int = 10
    min_frames: int = 4

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        for name in ("background_s", "background_window"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if not (math.isfinite(self.lateness_s) and 0 <= self.lateness_s <= 1):
            raise ValueError(f"lateness_s must be in [0, 1] s, got {self.lateness_s!r}")
        if not (2 <= self.min_frames <= self.window_frames):
            raise ValueError("need 2 <= min_frames <= window_frames")
        if self.chain.curve == "sprint" and self.min_frames < 4:
            raise ValueError("the sprint curve needs min_frames >= 4 (3 displacements)")


@dataclass
class StreamFrame:
    """One corrected frame as it leaves the chain."""

    index: int
    t_ref: float
    points: np.ndarray           # corrected, track axes
    r_t: float
    y_t: float
    z_t: float
    n_raw: int
    n_sor: int
    centroid: np.ndarray
    head: np.ndarray
    speed: float                 # m/s from the last two centroids (NaN for the first)
    latency_s: float = float("nan")
    held: bool = False           # waited for the background model or the first window
    at_end: bool = False         # closed when the stream ended (no later packet showed it complete)

    @property
    def n_out(self) -> int:
        return int(self.points.shape[0])

    def __array__(self, dtype=None, copy=None):
        """The corrected points (so ``io.writers.write_frames`` takes a StreamFrame as a frame)."""
        return np.asarray(self.points, dtype=dtype)


class StreamJob:
    """Feed packets with ``add_packet`` (or points with ``add_points``), then ``finish``.

    ``on_frame(StreamFrame)`` is called for each frame as it completes. Counts: ``late`` (packets
    for frames already closed), ``segments`` (sensor restarts + 1), ``frames_closed``,
    ``frames_without_runner``, ``chain_fallbacks`` (windows the curve could not be fitted to; r_t
    from the median displacement instead).
    """

    def __init__(self, config: Optional[StreamConfig] = None, on_frame: Optional[Callable] = None,
                 clock=time.monotonic):
        self.cfg = config or StreamConfig()
        self.on_frame = on_frame
        self.clock = clock
        self.frame_ns = int(round(self.cfg.chain.frame_duration * 1e9))
        self.late_ns = int(round(self.cfg.lateness_s * 1e9))
        self.frames: list[StreamFrame] = []
        self.late = 0
        self.segments = 0
        self.frames_closed = 0
        self.frames_without_runner = 0
        self.chain_fallbacks = 0
        self.process_seconds = 0.0
        self.background: Optional[BackgroundModel] = None
        e = self.cfg.extraction
        self._learner = OccupancyLearner(e.voxel_size, self.cfg.background_window, e.static_fraction,
                                         self.cfg.background_angle_deg)
        self._held: list = []            # closed frames waiting for the background model
        self._open: dict = {}            # frame index -> [points list, times list]
        self._origin = None              # ns of the segment's first packet
        self._base = 0                   # frame index of the segment's frame 0
        self._closed_upto = -1           # highest frame index closed
        self._watermark = None
        self._t0_ns = None               # ns of the first packet ever: times are seconds from it
        self._clock_offset = math.inf    # min(wall - sensor) over packets: sensor time -> wall time
        self._finishing = False
        self._reset_track()
        if self.cfg.chain.curve == "sprint" or self.cfg.method in DESKEW_METHODS:
            import scipy.optimize  # noqa: F401  (about 1 s: paid here, not at the first runner frame)

    # ------------------------------------------------------------------ input
    def add_packet(self, packet, interval_ns: int, wall: Optional[float] = None) -> None:
        """One ``livox_sdk.DataPacket`` (IMU packets are ignored)."""
        self.add_packets([packet], interval_ns, [wall])

    def add_packets(self, packets, interval_ns: int, walls=None) -> None:
        """Packets in arrival order; the same packets give the same frames however they are grouped."""
        from ..io import livox_points as lp

        packets = [p for p in packets]
        walls = [None] * len(packets) if walls is None else list(walls)
        i = 0
        while i < len(packets):
            dt = packets[i].data_type
            j = i
            while j < len(packets) and packets[j].data_type == dt:
                j += 1
            if dt != lp.IMU_DATA_TYPE:
                rdt, n = lp.record_layout(dt)
                recs = np.frombuffer(b"".join(p.raw[lp.DATA_HEADER.size:] for p in packets[i:j]), dtype=rdt).reshape(j - i, n)
                dec = lp.decode_records(recs, dt)
                ts = np.array([p.timestamp_ns for p in packets[i:j]], dtype=np.int64)
                step = interval_ns(dt) if callable(interval_ns) else interval_ns
                tns = lp.point_times_ns(ts, n, lp.RETURNS[dt], step)
                self._add_block(dec["points"], tns, ts, n * lp.RETURNS[dt], walls[i:j])
            i = j

    def add_points(self, points_sensor, time_ns, package_ns: int, wall: Optional[float] = None) -> None:
        """The points of one packet (sensor axes, ns)."""
        pts = np.asarray(points_sensor, dtype=np.float64).reshape(-1, 3)
        self._add_block(pts, np.asarray(time_ns, np.int64).reshape(-1), np.array([int(package_ns)], np.int64),
                        len(pts), [wall])

    def _closed_upto_at(self, watermark):
        """Highest frame index closed once a packet stamped ``watermark`` arrived."""
        return self._base + (watermark - self.late_ns - self._origin) // self.frame_ns - 1

    def _add_block(self, pts, tns, ts, per_packet, walls):
        """Packets of equal size: points (P * per_packet, 3), point ns, package ns (P,)."""
        now = self.clock()
        walls = [now if w is None else w for w in walls]
        self._clock_offset = min(self._clock_offset, min(w - t * 1e-9 for w, t in zip(walls, ts.tolist())))
        p = 0
        while p < len(ts):
            if self._origin is None:
                self._start_segment(int(ts[p]))
            # Watermark before each packet; a restart splits the block.
            wm = np.maximum.accumulate(np.concatenate([[self._watermark], ts[p:]]))[:-1]
            jump = (ts[p:] < wm - RESTART_BACK_NS) | (ts[p:] > wm + RESTART_GAP_NS)
            q = p + (int(np.argmax(jump)) if jump.any() else len(ts) - p)
            if q == p:                                  # this packet starts a new segment
                self._close_all()
                self._start_segment(int(ts[p]))
                continue
            wm = wm[:q - p]
            if self.background is None:                 # stop at the packet that completes the model
                need = self._t0_ns + int(self.cfg.background_s * 1e9)
                after = np.maximum(wm, ts[p:q]) >= need
                if after.any():
                    q = p + int(np.argmax(after)) + 1
                    wm = wm[:q - p]
            a, b = p * per_packet, q * per_packet
            k = self._base + (tns[a:b] - self._origin) // self.frame_ns
            closed = np.maximum(self._closed_upto_at(wm), self._closed_upto)
            late = k <= np.repeat(closed, per_packet)
            self.late += int(late.reshape(q - p, per_packet).any(axis=1).sum())
            sp, st, kk = pts[a:b][~late], tns[a:b][~late], k[~late]
            valid = np.any(sp != 0.0, axis=1)
            sp, st, kk = sp[valid], st[valid], kk[valid]
            if sp.size:
                track = self.cfg.mount.to_track(sp)
                t = (st - self._t0_ns) * 1e-9
                if self.background is None:
                    self._learner.add(track, sp, t)
                order = np.argsort(kk, kind="stable")
                ks, first = np.unique(kk[order], return_index=True)
                bounds = np.append(first, len(order))
                for f, lo, hi in zip(ks.tolist(), bounds[:-1], bounds[1:]):
                    sel = order[lo:hi]
                    slot = self._open.setdefault(f, [[], [], []])
                    slot[0].append(track[sel])
                    slot[1].append(t[sel])
                    slot[2].append(sp[sel])
            self._watermark = max(self._watermark, int(ts[p:q].max()))
            self._closed_upto = max(self._closed_upto, self._closed_upto_at(self._watermark))
            if self.background is None:
                if self._watermark - self._t0_ns >= self.cfg.background_s * 1e9:
                    self._learn_background()
                else:
                    self._learner.reduce_before((self._watermark - self.late_ns - self._t0_ns) * 1e-9)
            self._close_due()
            p = q

    def finish(self) -> list:
        """Close every open frame and emit what is held; returns all frames."""
        self._finishing = True
        self._close_all()
        if self.background is None and not self._learner.empty:
            self._learn_background()
        self._flush_window(force=True)
        return self.frames

    # ------------------------------------------------------------------ frames
    def _start_segment(self, package_ns):
        if self._t0_ns is None:
            self._t0_ns = package_ns
            # Frame boundaries of the first segment at multiples of the frame from its first packet.
            self._base = 0
        else:
            self._base = self._closed_upto + 1
            self._reset_track()
        self._origin = package_ns
        self._watermark = package_ns
        self.segments += 1

    def _frame_end_ns(self, k):
        return self._origin + (k - self._base + 1) * self.frame_ns

    def _close_due(self):
        for k in sorted(self._open):
            if k > self._closed_upto:
                break
            self._close(k)

    def _close_all(self):
        for k in sorted(self._open):
            self._close(k)

    def _close(self, k):
        pts_l, t_l, sensor_l = self._open.pop(k)
        self._closed_upto = max(self._closed_upto, k)
        self.frames_closed += 1
        end_wall = self._frame_end_ns(k) * 1e-9 + self._clock_offset
        t_start = (self._frame_end_ns(k) - self.frame_ns - self._t0_ns) * 1e-9
        frame = (k, t_start, np.concatenate(pts_l), np.concatenate(t_l), np.concatenate(sensor_l), end_wall)
        if self.background is None:
            self._held.append(frame)
        else:
            self._process(frame, held=False)

    def _learn_background(self):
        self.background = self._learner.model()
        self._learner = None
        held, self._held = self._held, []
        for frame in held:
            self._process(frame, held=True)

    # ------------------------------------------------------------------ runner
    def _reset_track(self):
        self._history: list = []
        self._window: list = []          # Frame objects of the runner, cleaned by SOR
        self._pending: list = []         # runner frames not yet emitted
        self._last_centroid = None
        self._curve_start = None         # the last window's sprint-curve parameters

    def _runner(self, pts, sensor, t_ref):
        if not self.cfg.extract:
            return np.arange(len(pts))
        e = self.cfg.extraction
        cand = ~self.background.mask(pts, sensor) & e.in_lane(pts)
        idx = np.flatnonzero(cand)
        if idx.size < e.min_points:
            return np.zeros(0, np.int64)
        labels = extraction.cell_clusters(pts[idx], e.cluster_tolerance, e.min_cluster_points)
        chosen = idx[extraction.follow_runner(pts[idx], labels, self._history, t_ref, e)]
        if chosen.size < e.min_points:
            return np.zeros(0, np.int64)
        self._history = (self._history + [(t_ref, pts[chosen].mean(axis=0))])[-2:]
        return np.sort(chosen)

    def _process(self, frame, held):
        c0 = time.process_time()
        k, t_start, pts, t, sensor, end_wall = frame
        fd = self.cfg.chain.frame_duration
        t_ref = t_start + 0.5 * fd
        chosen = self._runner(pts, sensor, t_ref)
        cfg = self.cfg.chain
        need = cfg.sor_k + 1 if cfg.sor_definition == "pcl" else max(cfg.sor_k, 2)
        if chosen.size < max(need, 1):
            self.frames_without_runner += 1
        else:
            fr = Frame(k, t_start, t_start + fd, pts[chosen], t[chosen], chosen)
            keep = filters.statistical_outlier_mask(fr.points, cfg.sor_k, cfg.sor_std_ratio, cfg.sor_definition)
            self._window = (self._window + [(fr, keep)])[-self.cfg.window_frames:]
            self._pending.append((fr, keep, end_wall, held))
            self._flush_window()
        self.process_seconds += time.process_time() - c0

    # ------------------------------------------------------------------ chain
    def _flush_window(self, force=False):
        """The chain over the window (the file path's estimate and methods), for the frames pending."""
        if not self._pending:
            return
        n = len(self._window)
        if n < self.cfg.min_frames and not (force and n >= 2):
            if force:                       # a single runner frame at the end: SOR only
                self._pending = []
            return
        cfg, entry = self.cfg.chain, method_entry(self.cfg.method)
        frames = [f for f, _ in self._window]
        masks = [m for _, m in self._window]
        cleaned = [f.points[m] for f, m in self._window]
        t_ref = np.array([f.t_ref for f in frames])
        est = estimate_motion(cleaned, t_ref, cfg, moving_window=True, start=self._curve_start)
        if est.curve is None or est.curve.form == "sprint":     # the next window starts from these
            self._curve_start = est.curve and [est.curve.params[k] for k in ("v_max", "tau", "t_start")]
        self.chain_fallbacks += est.curve is None
        pos = {f.index: i for i, f in enumerate(frames)}
        idx = np.array([pos[fr.index] for fr, *_ in self._pending])
        if entry.needs_times:
            # Deskew over the window as the file path runs it: the frames whole, their own SOR.
            desk = process_frames(frames, t_ref, entry.name, cfg)
            out, r_t, y_t, z_t = [desk.frames[i] for i in idx], desk.params.r_t, desk.params.y_t, desk.params.z_t
        else:
            res = entry.apply(MethodInput([f.points for f in frames], masks, cleaned, None, t_ref, est, cfg), idx)
            out, r_t, y_t, z_t = res.frames, est.r_t, est.y_t, est.z_t
        cen, head = est.centroids, est.head
        for (fr, keep, end_wall, held), i, pts in zip(self._pending, idx, out):
            speed = float("nan")
            if i > 0 and np.isfinite(cen[i - 1]).all():
                speed = float(abs(cen[i, 0] - cen[i - 1, 0]) / (t_ref[i] - t_ref[i - 1]))
            sf = StreamFrame(int(fr.index), float(fr.t_ref), np.asarray(pts, dtype=np.float64), float(r_t[i]),
                             float(y_t[i]), float(z_t[i]), len(fr.points), int(keep.sum()), cen[i], head[i], speed,
                             held=held or len(self._pending) > 1, at_end=self._finishing)
            sf.latency_s = self.clock() - end_wall
            self.frames.append(sf)
            if self.on_frame is not None:
                self.on_frame(sf)
        self._pending = []

    # ------------------------------------------------------------------ results
    def parameters(self) -> dict:
        """Per-frame columns of the frames emitted (as ``FrameParameters.as_table``)."""
        f = self.frames
        cols = {"frame_index": np.array([x.index for x in f], np.int64), "t_ref": np.array([x.t_ref for x in f]),
                "r_t": np.array([x.r_t for x in f]), "y_t": np.array([x.y_t for x in f]),
                "z_t": np.array([x.z_t for x in f]), "n_raw": np.array([x.n_raw for x in f], np.int64),
                "n_sor": np.array([x.n_sor for x in f], np.int64), "n_out": np.array([x.n_out for x in f], np.int64)}
        cen = np.array([x.centroid for x in f]).reshape(-1, 3)
        head = np.array([x.head for x in f]).reshape(-1, 3)
        for a, name in enumerate("xyz"):
            cols[f"centroid_{name}"] = cen[:, a]
            cols[f"head_{name}"] = head[:, a]
        cols["speed"] = np.array([x.speed for x in f])
        return cols


def run_lvx(path, config: Optional[StreamConfig] = None, on_frame=None, interval_ns: Optional[int] = None,
            batch: int = 125):
    """The streaming job over a recorded LVX file, packets in file order (what ``live`` kept), fed
    ``batch`` packets at a time (the grouping does not change the frames)."""
    from ..livox_sdk.protocol import interval_for, parse_data_packet

    job = StreamJob(config, on_frame, clock=lambda: 0.0)
    block, device_type = [], None

    def step(dt):
        return interval_ns or interval_for(dt, device_type)

    from ..io.lvx import iter_lvx_packets

    for raw, _ns, devices in iter_lvx_packets(path):
        device_type = devices[0]["type_code"] if devices else None
        block.append(parse_data_packet(raw))
        if len(block) >= batch:
            job.add_packets(block, step, [0.0] * len(block))
            block = []
    if block:
        job.add_packets(block, step, [0.0] * len(block))
    job.finish()
    return job


def lvx_mounting(path):
    """The mounting an LVX v1.1 file stores (its extrinsics, when enabled), else None; a clear
    ValueError for anything that is not an LVX v1.1 recording."""
    from ..io.lvx import index_lvx

    try:
        index = index_lvx(path, allow_truncated=True)
    except ValueError as e:
        raise ValueError(f"{path}: the streaming job takes an LVX v1.1 recording (what 'sprintblur live' "
                         f"keeps): {e}") from None
    if index.generation != 1:
        raise ValueError(f"{path}: the streaming job takes an LVX v1.1 recording (what 'sprintblur live' keeps), "
                         f"not LVX{'2' if index.generation == 2 else ' v0'}")
    return Mounting.from_device(index.devices[0]) if index.devices else None


def write_lvx_frames(path, out, config: Optional[StreamConfig] = None, *, format=None, one_file=False,
                     overwrite=False, interval_ns: Optional[int] = None):
    """The streaming job over an LVX v1.1 recording, its frames and per-frame parameters written by
    ``io.writers.write_frames`` (what ``sprintblur correct --streaming`` and ``live --from-file``
    do). Returns (job, what write_frames returned)."""
    from ..io.writers import write_frames

    lvx_mounting(path)
    job = run_lvx(path, config, interval_ns=interval_ns)
    if not job.frames:
        raise ValueError(f"{path}: no runner frames found")
    written = write_frames(out, job.frames, format=format, one_file=one_file, parameters=job.parameters(),
                           overwrite=overwrite, protect=[path])
    return job, written
