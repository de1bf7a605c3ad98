"""The live session: Livox SDK v1 data packets on a UDP socket -> the raw stream kept as LVX v1.1
as it arrives -> the streaming job -> frames written as they complete, a status line,
``summary.json`` at the end. The receiving thread does only the cheap part (parse the header,
count, record, queue), and the socket's buffer is enlarged, so a processing backlog loses no packet.
"""
from __future__ import annotations

import collections
import contextlib
import json
import math
import os
import socket
import sys
import threading
import time
from typing import Optional

import numpy as np

from ..config import LiveOptions
from ..io.lvx import LvxStreamWriter
from ..io.writers import FORMATS
from ..livox_sdk import protocol as P
from ..livox_sdk.packet_stats import PacketStats, SourceFilter
from .stream import StreamConfig, StreamJob

RECORDING_NAME, FRAMES_DIR = "recording.lvx", "frames"   # what a session folder holds


class LiveSession:
    def __init__(self, options: LiveOptions, config: Optional[StreamConfig] = None):
        self.opt = options
        self.cfg = config or StreamConfig()
        out = os.fspath(options.out_dir)
        if os.path.exists(out) and (not os.path.isdir(out) or os.listdir(out)):
            raise FileExistsError(f"{out} exists and is not an empty folder")
        if options.frame_format not in FORMATS:
            raise ValueError(f"unknown frame format {options.frame_format!r}")
        if not (math.isfinite(options.duration) and options.duration > 0):
            raise ValueError(f"duration must be a finite number of seconds > 0, got {options.duration!r}")
        self.out = out
        self.stats = PacketStats(options.interval_ns, options.device.device_type)
        self.sources = SourceFilter(tuple(options.allow) + ((options.sensor,) if options.sensor else ()))
        self.queue_dropped = 0
        self.queue: collections.deque = collections.deque()
        self.stop = threading.Event()
        self.last_packet = self.sensor_info = None
        self.write_errors = 0
        self.socket_buffer = None        # bytes the kernel holds for the socket (as it reports them)

    def _receive(self, sock, writer):
        sock.settimeout(0.1)
        buf = bytearray(65536)          # one buffer: a datagram from another host costs no allocation
        view = memoryview(buf)
        while not self.stop.is_set():
            try:
                n, (host, _port) = sock.recvfrom_into(buf)[:2]
            except socket.timeout:
                continue
            except OSError:
                break
            if not self.sources.accepts(host):
                continue
            data = bytes(view[:n])
            wall = time.monotonic()
            try:
                pk = P.parse_data_packet(data)
            except ValueError:
                self.stats.bad += 1
                continue
            if not self.stats.add(pk):
                continue
            writer.add(data, pk.timestamp_ns)
            self.last_packet = wall
            if len(self.queue) >= self.opt.max_queue:   # the job this far behind: counted, not kept
                self.queue_dropped += 1
                continue
            self.queue.append((pk, wall))

    def _write_frame(self, frame):
        from ..io.writers import write_recording

        name = os.path.join(self.out, FRAMES_DIR, f"frame_{frame.index:05d}{FORMATS[self.opt.frame_format]}")
        try:
            write_recording(name, {"points": frame.points}, format=self.opt.frame_format)
        except (OSError, ValueError):
            self.write_errors += 1

    def run(self) -> dict:
        opt = self.opt
        os.makedirs(os.path.join(self.out, FRAMES_DIR), exist_ok=True)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socket_buffer = _enlarge_receive_buffer(sock)
        sock.bind(tuple(opt.listen))
        client = None
        writer = LvxStreamWriter(os.path.join(self.out, RECORDING_NAME), opt.device,
                                 int(round(self.cfg.chain.frame_duration * 1e3)))
        job = StreamJob(self.cfg, on_frame=self._write_frame, keep_points=False)   # the files hold them
        rx = threading.Thread(target=self._receive, args=(sock, writer), name="live-receive", daemon=True)
        t_start, cpu0 = time.monotonic(), time.process_time()
        try:
            if opt.sensor is not None:
                from ..livox_sdk.sensor import SensorClient

                client, self.sensor_info = SensorClient.start(
                    opt.sensor, sock.getsockname()[1], sensor_port=opt.sensor_port, discovery_port=opt.discovery_port,
                    discovery_timeout=opt.discovery_timeout, host_ip=opt.listen[0])
            rx.start()
            if client is not None:
                client.sampling(True)
            next_status, last_drain = t_start + opt.status_every, -math.inf
            while (now := time.monotonic()) < t_start + opt.duration and not (
                    opt.idle_stop is not None and self.last_packet is not None and now - self.last_packet > opt.idle_stop):
                # Packets go to the job in bulk (a frame closes only once a packet 10 ms past its end
                # is in, so draining more often gains nothing and costs numpy calls per packet).
                if self.queue and now - last_drain >= opt.drain_every:
                    self._drain(job)
                    last_drain = now
                else:
                    time.sleep(0.002)
                if now >= next_status:
                    self._status(job, now - t_start)
                    next_status += opt.status_every
        finally:
            if client is not None:
                with contextlib.suppress(ConnectionError, OSError):
                    client.sampling(False)
            self.stop.set()
            rx.join(timeout=2.0)
            sock.close()
            self._drain(job)
            job.finish()
            recording = writer.close()
            if client is not None:
                client.close()
        elapsed, cpu = time.monotonic() - t_start, time.process_time() - cpu0
        self._status(job, elapsed, final=True)
        return self._summary(job, recording, elapsed, cpu, client)

    def _drain(self, job):
        items = [self.queue.popleft() for _ in range(len(self.queue))]
        if items:
            job.add_packets([pk for pk, _ in items], self.stats.interval, [w for _, w in items])

    def _status(self, job, elapsed, final=False):
        stream, s = self.opt.status if self.opt.status is not None else sys.stderr, self.stats
        last = job.frames[-1] if job.frames else None
        lat = f"{1e3 * last.latency_s:.0f} ms" if last is not None else "-"
        speed = f"{last.speed:.1f} m/s" if last is not None and np.isfinite(last.speed) else "-"
        line = (f"{elapsed:6.1f}s  {s.packets / max(elapsed, 1e-9):6.0f} pk/s  {s.points / max(elapsed, 1e-9):8.0f} pt/s  "
                f"lost {s.lost}  frames {len(job.frames)}  latency {lat}  runner {'yes' if last else 'no'}  "
                f"speed {speed}")
        tty = hasattr(stream, "isatty") and stream.isatty()
        stream.write(("\r" + line if tty else line + "\n") + ("\n" if final and tty else ""))
        stream.flush()

    def _summary(self, job, recording, elapsed, cpu, client) -> dict:
        from ..io.atomic import atomic_open
        from ..io.writers import write_table

        frames, s = job.frames, self.stats
        if frames:
            write_table(os.path.join(self.out, FRAMES_DIR, "frames"), job.parameters(),
                        extra={"method": self.cfg.method, "format": self.opt.frame_format})
        # Frames held for the background or the first window wait by design; frames closed when the
        # stream ended waited for it to end (no later packet showed it complete): both apart.
        steady = [1e3 * f.latency_s for f in frames if not f.held and not f.at_end]
        every = [1e3 * f.latency_s for f in frames]
        speeds = [f.speed for f in frames if np.isfinite(f.speed)]
        summary = {
            "packets": s.packets, "points": s.points, "lost_packets": s.lost, "bad_packets": s.bad,
            "duplicate_packets": s.duplicates, "reordered_packets": s.reordered, "late_packets": job.late,
            "restarts": s.restarts, "imu_packets": s.imu, "rejected_source_packets": self.sources.rejected,
            "queue_dropped_packets": self.queue_dropped, "frames": len(frames), "frames_closed": job.frames_closed,
            "frames_without_runner": job.step.without_runner, "frames_held": sum(f.held for f in frames),
            "frames_at_end": sum(f.at_end for f in frames), "frame_write_errors": self.write_errors,
            "latency_ms_p50": _pct(steady, 50), "latency_ms_p99": _pct(steady, 99),
            "latency_ms_max": max(steady, default=None), "latency_ms_p99_all_frames": _pct(every, 99),
            "top_speed_m_s": float(max(speeds)) if speeds else None, "method": self.cfg.method,
            "seconds": elapsed, "cpu_seconds": cpu, "cpu_share": cpu / max(elapsed, 1e-9),
            "process_cpu_seconds": job.process_seconds, "chain_fallbacks": job.step.fallbacks,
            "socket_buffer_bytes": self.socket_buffer, "recording": os.path.basename(recording), "frames_dir": FRAMES_DIR,
            "sensor": None if self.opt.sensor is None else {
                "ip": self.opt.sensor, "discovered": self.sensor_info, "heartbeats": client.heartbeats if client else 0,
                "heartbeat_acks": client.heartbeat_acks if client else 0},
        }
        with atomic_open(os.path.join(self.out, "summary.json"), "w", encoding="utf-8") as f:
            json.dump(summary, f, indent=1)
        return summary


# Linux's option number (Python's socket module does not name it).
SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33 if sys.platform.startswith("linux") else None)


def _enlarge_receive_buffer(sock, wanted=64 << 20) -> int:
    """The socket's receive buffer as large as allowed: what the kernel holds while the job or the
    machine stalls the receiving thread, and where a flood from other hosts waits to be rejected
    (64 MB: about half a second of 50,000 datagrams a second). Beyond ``net.core.rmem_max`` only
    with CAP_NET_ADMIN (SO_RCVBUFFORCE); else the most rmem_max gives."""
    for option in (SO_RCVBUFFORCE, socket.SO_RCVBUF):
        if option is None:
            continue
        try:
            sock.setsockopt(socket.SOL_SOCKET, option, wanted // 2)   # the kernel doubles it
            break
        except OSError:
            continue
    return sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)


def _pct(values, q):
    return float(np.percentile(values, q)) if values else None
