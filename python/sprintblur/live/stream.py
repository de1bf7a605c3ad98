"""The streaming job: packets in arrival order -> 50 ms frames -> the per-frame step
(``sprintblur.frame_step``) -> each frame as soon as it is complete. Decisions depend only on the
packets' order, never on the clock or their grouping: the same packets give the same frames bit
for bit, from the socket (``live``) or the kept recording (``sprintblur.replay``).

Frame k of a segment holds the points with ``origin + k * 50 ms <= t < origin + (k + 1) * 50 ms``
(package timestamps in ns; ``origin``: the segment's first packet). A frame closes once a packet
``lateness`` past its end has arrived; a packet for a closed frame is counted late and left out. A
timestamp 1 s back or 5 s ahead starts a new segment (a sensor restart): open frames close, the
runner's track starts again. The background is learnt over the first ``background_s`` seconds
(``sprintblur.background``); until it exists the ground plane stands for it
(``StreamConfig.ground_clearance``), so a frame goes out as it closes from the first one (with
``ground_clearance=None`` the frames of that period are held until the model exists).
"""
from __future__ import annotations

import math
import time
from typing import Callable, Optional

import numpy as np

from ..background import BackgroundModel, GroundPlane, OccupancyLearner
from ..config import StreamConfig
from ..frame_step import CorrectedFrame, FrameStep, frame_table
from ..io import livox_points as lp
from ..livox_sdk.packet_stats import RESTART_BACK_NS, RESTART_GAP_NS

__all__ = ["StreamConfig", "StreamFrame", "StreamJob"]
StreamFrame = CorrectedFrame      # what the job emits (the name it had)


class StreamJob:
    """Feed packets with ``add_packets``, then ``finish``; ``on_frame(CorrectedFrame)`` is called
    for each frame as it completes (``keep_points=False``: only the frames' figures stay in
    ``frames`` after that, so a long session's memory does not grow with its frames). Counts: ``late`` (packets for frames already closed),
    ``segments`` (sensor restarts + 1), ``frames_closed``; ``step`` counts the rest."""

    def __init__(self, config: Optional[StreamConfig] = None, on_frame: Optional[Callable] = None,
                 clock=time.monotonic, keep_points: bool = True):
        self.cfg = c = config or StreamConfig()
        self.on_frame, self.clock = on_frame, clock
        self.keep_points = keep_points    # False: a frame's points go once on_frame has had them
        self.frame_ns = int(round(c.chain.frame_duration * 1e9))
        self.late_ns = int(round(c.lateness_s * 1e9))
        self.frames: list[StreamFrame] = []
        self.late = self.segments = self.frames_closed = 0
        self.process_seconds = 0.0
        self.step = FrameStep(c.method, c.chain, c.extraction, extract=c.extract, window_frames=c.window_frames,
                              min_frames=c.min_frames)
        self.background: Optional[BackgroundModel] = None     # the learnt model, once it exists
        if c.ground_clearance is not None:
            self.step.background = GroundPlane(c.ground_clearance)
        self._learner = OccupancyLearner(c.extraction.voxel_size, c.background_window, c.extraction.static_fraction,
                                         c.background_angle_deg)
        self._held: list = []            # closed frames waiting for the background model
        self._open: dict = {}            # frame index -> [points list, times list]
        self._origin = None              # ns of the segment's first packet
        self._base = 0                   # frame index of the segment's frame 0
        self._closed_upto = -1           # highest frame index closed
        self._watermark = None
        self._t0_ns = None               # ns of the first packet ever: times are seconds from it
        self._clock_offset = math.inf    # min(wall - sensor) over packets: sensor time -> wall time
        self._finishing = False
        self._step_segment = 1           # the segment the step's track belongs to

    def add_packets(self, packets, interval_ns: int, walls=None) -> None:
        """Packets in arrival order; the same packets give the same frames however they are grouped."""
        packets = list(packets)
        walls = [None] * len(packets) if walls is None else list(walls)
        for (i, j), pts, tns, ts, per_packet in lp.decode_packets(packets, interval_ns):
            self._add_block(pts, tns, ts, per_packet, walls[i:j])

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
                self._close_due()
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
            # A record of zeros is no return; one beyond 1,000 km is no real one either.
            valid = np.any(sp != 0.0, axis=1) & (np.abs(sp) < 1e6).all(axis=1)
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
                    # The frames due before the packet that completes the model close first, with
                    # the ground plane, as they do when packets come one at a time: the frames do
                    # not depend on how the packets were grouped.
                    self._close_due(int(self._closed_upto_at(int(wm[-1]))))
                    self._learn_background()
                else:
                    self._learner.reduce_before((self._watermark - self.late_ns - self._t0_ns) * 1e-9)
            self._close_due(self._closed_upto)
            p = q

    def finish(self) -> list:
        """Close every open frame and emit what is held; returns all frames."""
        self._finishing = True
        self._close_due()
        if self.background is None and not self._learner.empty:
            self._learn_background()
        self._emit(self.step.finish())
        return self.frames

    def _start_segment(self, package_ns):
        # A segment's frames start at its first packet, numbered on from the last closed.
        self._base = 0 if self._t0_ns is None else self._closed_upto + 1
        self._t0_ns = package_ns if self._t0_ns is None else self._t0_ns
        self._origin = self._watermark = package_ns
        self.segments += 1

    def _frame_end_ns(self, k):
        return self._origin + (k - self._base + 1) * self.frame_ns

    def _close_due(self, upto=None):
        for k in sorted(self._open):
            if upto is not None and k > upto:
                break
            self._close(k)

    def _close(self, k):
        pts_l, t_l, sensor_l = self._open.pop(k)
        self._closed_upto = max(self._closed_upto, k)
        self.frames_closed += 1
        end_wall = self._frame_end_ns(k) * 1e-9 + self._clock_offset
        t_start = (self._frame_end_ns(k) - self.frame_ns - self._t0_ns) * 1e-9
        frame = (k, t_start, np.concatenate(pts_l), np.concatenate(t_l), np.concatenate(sensor_l), end_wall,
                 self.segments)
        if self.step.background is None and self.cfg.extract:
            self._held.append(frame)
        else:
            self._process(frame, held=False)

    def _learn_background(self):
        self.background = self.step.background = self._learner.model()
        self._learner = None
        held, self._held = self._held, []
        for frame in held:
            self._process(frame, held=True)

    def _process(self, frame, held):
        c0 = time.process_time()
        k, t_start, pts, t, sensor, end_wall, segment = frame
        if segment != self._step_segment:           # a restart: the runner's track starts again
            self.step.reset()
            self._step_segment = segment
        self._emit(self.step.add(k, t_start, pts, t, sensor, end_wall, held, self._finishing))
        self.process_seconds += time.process_time() - c0

    def _emit(self, out):
        for f, end_wall in out:
            f.latency_s = self.clock() - end_wall
            self.frames.append(f)
            if self.on_frame is not None:
                self.on_frame(f)
            if not self.keep_points:
                f.release_points()

    def parameters(self) -> dict:
        """Per-frame columns of the frames emitted (as ``FrameParameters.as_table``)."""
        return frame_table(self.frames)
