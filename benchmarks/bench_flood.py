"""A live session under a flood, on loopback: the sensor's stream at 1x from 127.0.0.1 (the default
recording looped, its timestamps carried on so the stream runs without a restart), well-formed data
packets at 20x the sensor's packet rate from 127.0.0.2 (points no sensor would send) and random
datagrams from 127.0.0.3. ``sprintblur live --listen ... --allow 127.0.0.1`` takes it in a process
of its own; every sender is a process of its own too.

    python benchmarks/bench_flood.py [--seconds 60] [--factor 20]

Prints one JSON line: packets sent by each source, what the session counted (received, lost,
rejected, queue drops), whether the kept recording holds exactly the sensor's packets, and the live
process's resident memory (after 2 s, at its largest, at the end). ``tests/python/test_live_flood.py``
runs the same for 10 s.
"""
from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time

SENSOR, FLOODER, JUNK = "127.0.0.1", "127.0.0.2", "127.0.0.3"
TIMESTAMP = slice(10, 18)      # the data packet header's u64 timestamp (nanoseconds, type 0)


def sensor_packets(path, seconds):
    """The recording's packets, looped for ``seconds`` with the timestamps carried on: [(bytes, ns)]."""
    from sprintblur.io.lvx import iter_lvx_packets

    base = [(raw, ns) for raw, ns, _ in iter_lvx_packets(path)]
    span = base[-1][1] - base[0][1] + (base[1][1] - base[0][1])
    out, loop = [], 0
    while True:
        for raw, ns in base:
            t = ns + loop * span
            if t - base[0][1] >= seconds * 1e9:
                return out
            out.append((raw[:TIMESTAMP.start] + t.to_bytes(8, "little") + raw[TIMESTAMP.stop:], t))
        loop += 1


def _send_sensor(path, port, seconds):
    from sprintblur.livox_sdk.sensor import pace

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((SENSOR, 0))
    n = 0
    for raw, _due in pace(sensor_packets(path, seconds), 1.0):
        s.sendto(raw, (SENSOR, port))
        n += 1
    return n


def _send_flood(path, port, seconds, per_second):
    """Well-formed data packets (the sensor's headers, points 900 km out) at ``per_second``."""
    import numpy as np

    from sprintblur.io.lvx import iter_lvx_packets

    rng = np.random.default_rng(7)
    pool = []
    for i, (raw, _ns, _dev) in enumerate(iter_lvx_packets(path)):
        if i == 2000:
            break
        body = np.frombuffer(raw[18:], np.uint8).copy()
        body[: len(body) // 4 * 4].view("<i4")[:] = rng.integers(800_000_000, 900_000_000, len(body) // 4)
        pool.append(raw[:18] + body.tobytes())
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((FLOODER, 0))
    return _paced(s, port, seconds, per_second, lambda i: pool[i % len(pool)])


def _send_junk(port, seconds, per_second):
    rng = os.urandom
    lengths = [18, 100, 1362, 1380, 700, 1, 0, 9000]
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((JUNK, 0))
    return _paced(s, port, seconds, per_second, lambda i: rng(lengths[i % len(lengths)]))


def _paced(sock, port, seconds, per_second, make):
    """``per_second`` datagrams a second, in bursts every millisecond."""
    t0, n = time.monotonic(), 0
    while (now := time.monotonic()) - t0 < seconds:
        due = int((now - t0) * per_second)
        while n < due:
            try:
                sock.sendto(make(n), (SENSOR, port))
            except OSError:          # ENOBUFS: counted as sent nowhere, tried again next burst
                break
            n += 1
        time.sleep(0.001)
    return n


def _rss_kb(pid):
    with open(f"/proc/{pid}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))


def run(seconds=60.0, factor=20, path=None, out=None):
    """The flood of the module's docstring; returns the figures (the session's folder in ``out``)."""
    from sprintblur.io.lvx import iter_lvx_packets
    from sprintblur.sim import default_recording

    path = path or default_recording().lvx_path
    sent_sensor = sensor_packets(path, seconds)
    sensor_rate = len(sent_sensor) / seconds
    out = out or tempfile.mkdtemp(prefix="bench-flood-")
    session = os.path.join(out, "session")
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind((SENSOR, 0))
    port = probe.getsockname()[1]
    probe.close()
    live = subprocess.Popen([sys.executable, "-m", "sprintblur", "live", "--listen", f"{SENSOR}:{port}",
                             "--allow", SENSOR, "-o", session, "--duration", str(seconds + 30), "--idle-stop", "1.5",
                             "--format", "npz"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(4.0)                          # imports, the socket bound
        me = [sys.executable, os.path.abspath(__file__), "--send"]
        senders = {
            "sensor": subprocess.Popen(me + ["sensor", path, str(port), str(seconds)], stdout=subprocess.PIPE),
            "flood": subprocess.Popen(me + ["flood", path, str(port), str(seconds), str(factor * sensor_rate)],
                                      stdout=subprocess.PIPE),
            "junk": subprocess.Popen(me + ["junk", "-", str(port), str(seconds), str(2 * sensor_rate)],
                                     stdout=subprocess.PIPE),
        }
        rss, t0 = [], time.monotonic()
        while senders["sensor"].poll() is None:
            rss.append((time.monotonic() - t0, _rss_kb(live.pid)))
            time.sleep(0.25)
        sent = {k: int(p.communicate(timeout=60)[0]) for k, p in senders.items()}
        live.wait(timeout=120)
    finally:
        if live.poll() is None:
            live.kill()
    with open(os.path.join(session, "summary.json")) as f:
        summary = json.load(f)
    kept = [raw for raw, _ns, _dev in iter_lvx_packets(os.path.join(session, "recording.lvx"))]
    after_2s = next((kb for t, kb in rss if t >= 2.0), rss[-1][1])
    return {
        "seconds": seconds, "sensor_packets_per_s": round(sensor_rate), "sent": sent,
        "flood_packets_per_s": round(sent["flood"] / seconds), "received": summary["packets"],
        "lost_packets": summary["lost_packets"], "rejected_source_packets": summary["rejected_source_packets"],
        "bad_packets": summary["bad_packets"], "queue_dropped_packets": summary["queue_dropped_packets"],
        "kept_equals_sensor": kept == [raw for raw, _ in sent_sensor], "kept_packets": len(kept),
        "frames": summary["frames"], "latency_ms_p99": summary["latency_ms_p99"],
        "rss_mb_after_2s": after_2s / 1024, "rss_mb_max": max(kb for _, kb in rss) / 1024,
        "rss_mb_end": rss[-1][1] / 1024, "rss_growth_mb": (max(kb for _, kb in rss) - after_2s) / 1024,
        "session": session,
    }


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--send":
        role, path, port, seconds = argv[1], argv[2], int(argv[3]), float(argv[4])
        n = (_send_sensor(path, port, seconds) if role == "sensor" else
             _send_flood(path, port, seconds, float(argv[5])) if role == "flood" else
             _send_junk(port, seconds, float(argv[5])))
        print(n)
        return 0
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--factor", type=float, default=20.0, help="flood packets a second, times the sensor's")
    a = p.parse_args(argv)
    print(json.dumps(run(a.seconds, a.factor)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
