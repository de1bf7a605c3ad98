"""Live and batch measurements on the default recording (loopback only).

  python benchmarks/bench_live.py offline            # streaming job over the LVX; read + extraction + chain
  python benchmarks/bench_live.py one-core           # frame latency with a core to itself (virtual clock)
  python benchmarks/bench_live.py live --rate 1 2 4  # replay (separate process) -> live session
  python benchmarks/bench_live.py batch --copies 8   # 1 worker against 2 on a LocalCluster
"""
import argparse
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time


def offline():
    from sprintblur.io.read import read
    from sprintblur.replay import run_lvx
    from sprintblur.mounting import recording_to_track
    from sprintblur.study import run_study
    from sprintblur.sim import default_recording

    path = default_recording().lvx_path
    c0, w0 = time.process_time(), time.perf_counter()
    job = run_lvx(path)
    c1, w1 = time.process_time(), time.perf_counter()
    rec = read(path)
    pts, t, _ = recording_to_track(rec)
    run_study(points=pts, times=t, methods=["proposed"], t0=float(t.min()))
    c2, w2 = time.process_time(), time.perf_counter()
    span = 106 * 0.05
    print(json.dumps({"recording_s": span, "stream_cpu_s": c1 - c0, "stream_wall_s": w1 - w0,
                      "stream_x_realtime_cpu": span / (c1 - c0), "frames": len(job.frames),
                      "batch_cpu_s": c2 - c1, "batch_wall_s": w2 - w1, "batch_x_realtime_cpu": span / (c2 - c1)}))


def one_core(rate=1.0, path=None, drain_s=0.01):
    """Frame latency had the streaming job a core to itself: packets arrive at their recorded
    times and are handed over every ``drain_s``; the job's clock advances by its own CPU time
    (process time, so other load on the machine inflates it only through shared caches)."""
    import numpy as np

    from sprintblur.io.lvx import iter_lvx_packets
    from sprintblur.live.stream import StreamJob
    from sprintblur.livox_sdk.protocol import interval_for, parse_data_packet
    from sprintblur.sim import default_recording

    path = path or default_recording().lvx_path
    state = {"v": 0.0, "c0": time.process_time()}

    def clock():
        return state["v"] + time.process_time() - state["c0"]

    job = StreamJob(clock=clock)
    items = [(parse_data_packet(raw), ns, devs) for raw, ns, devs in iter_lvx_packets(path)]
    t0 = items[0][1]
    dev = items[0][2][0]["type_code"] if items[0][2] else None
    step = lambda dt: interval_for(dt, dev)  # noqa: E731
    batch, due, free_at = [], None, 0.0
    cpu0 = time.process_time()
    for pk, ns, _ in items:
        arrival = (ns - t0) * 1e-9 / rate
        if due is None:
            due = arrival + drain_s
        if arrival >= due and batch:
            state["v"], state["c0"] = max(free_at, due), time.process_time()
            job.add_packets([b for b, _ in batch], step, [w for _, w in batch])
            free_at = clock()
            batch, due = [], arrival + drain_s
        batch.append((pk, arrival))
    state["v"], state["c0"] = max(free_at, due), time.process_time()
    job.add_packets([b for b, _ in batch], step, [w for _, w in batch])
    job.finish()
    cpu = time.process_time() - cpu0
    steady = [f for f in job.frames if not f.held and not f.at_end]
    lat = np.array([1e3 * f.latency_s for f in steady])
    # The backlog of the background model and the frames held for it: frames until the latency is
    # back under 100 ms, and the latency after that.
    back = int(np.argmax(lat < 100)) if (lat < 100).any() else lat.size
    span = (items[-1][1] - t0) * 1e-9 / rate
    print(json.dumps({"mode": "one core (virtual clock)", "rate": rate, "frames": len(job.frames),
                      "steady_frames": int(lat.size), "latency_ms_p50": float(np.percentile(lat, 50)),
                      "latency_ms_p99": float(np.percentile(lat, 99)), "latency_ms_max": float(lat.max()),
                      "catch_up_frames": back,
                      "latency_ms_p99_after_catch_up":
                          float(np.percentile(lat[back:], 99)) if back < lat.size else None,
                      "cpu_s": cpu, "wall_s_at_rate": span, "core_share": cpu / span,
                      "load_average_1min": os.getloadavg()[0]}))


def live(rates):
    from sprintblur.sim import default_recording

    path = default_recording().lvx_path
    for rate in rates:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()
        out = tempfile.mkdtemp(prefix="bench-live-")
        shutil.rmtree(out)
        lv = subprocess.Popen([sys.executable, "-m", "sprintblur", "live", "--listen", f"127.0.0.1:{port}", "-o", out,
                               "--duration", "60", "--idle-stop", "1.0"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
        time.sleep(3.0)
        subprocess.run([sys.executable, "-m", "sprintblur", "replay", path, "--to", f"127.0.0.1:{port}",
                        "--rate", str(rate)], check=True, stdout=subprocess.DEVNULL, timeout=120)
        lv.wait(timeout=120)
        summ = json.load(open(os.path.join(out, "summary.json")))
        keys = ("packets", "lost_packets", "frames", "frames_held", "frames_at_end", "latency_ms_p50", "latency_ms_p99",
                "latency_ms_max", "cpu_share", "process_cpu_seconds", "seconds")
        print(json.dumps({"rate": rate, **{k: summ[k] for k in keys}}))
        shutil.rmtree(out, ignore_errors=True)


def batch(copies, workers_list):
    """``copies`` copies of the default recording's LVX, on a LocalCluster of each size (one thread a
    worker, both in this process); every result folder checked against ``correct`` on that file."""
    import numpy as np

    from sprintblur.batch import run_batch
    from sprintblur.cli import main
    from sprintblur.sim import default_recording

    src = default_recording().lvx_path
    d = tempfile.mkdtemp(prefix="bench-batch-")
    inputs = []
    for i in range(copies):
        p = os.path.join(d, f"rec{i}.lvx")
        shutil.copy(src, p)
        inputs.append(p)
    ref = os.path.join(d, "reference")
    with open(os.devnull, "w") as null:
        import contextlib

        with contextlib.redirect_stdout(null):
            main(["correct", inputs[0], "-o", ref, "--format", "npz"])
    names = sorted(f for f in os.listdir(ref) if f.startswith("frame_"))
    walls = {}
    for w in workers_list:
        out = os.path.join(d, f"out{w}")
        la = os.getloadavg()[0]
        t0 = time.perf_counter()
        rows = run_batch(inputs, out, workers=w, extra_args=["--format", "npz"], progress=open(os.devnull, "w"))
        walls[w] = time.perf_counter() - t0
        same = 0
        for r in rows:
            got = sorted(f for f in os.listdir(r["folder"]) if f.startswith("frame_"))
            if got == names and all(np.array_equal(np.load(os.path.join(r["folder"], n))["points"],
                                                   np.load(os.path.join(ref, n))["points"]) for n in names):
                same += 1
        print(json.dumps({"workers": w, "recordings": copies, "wall_s": walls[w], "load_average_1min": la,
                          "done": sum(r["status"] == "done" for r in rows), "same_as_correct": same,
                          "task_s": [round(r.get("seconds") or 0, 2) for r in rows]}))
    if len(walls) > 1:
        a, b = min(walls), max(walls)
        print(json.dumps({"speedup": walls[a] / walls[b], "workers": [a, b]}))
    shutil.rmtree(d, ignore_errors=True)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=("offline", "one-core", "live", "batch"))
    ap.add_argument("--rate", type=float, nargs="+", default=[1.0, 2.0, 4.0])
    ap.add_argument("--copies", type=int, default=8)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    a = ap.parse_args()
    if a.mode == "offline":
        offline()
    elif a.mode == "one-core":
        for r in a.rate:
            one_core(r)
    elif a.mode == "live":
        live(a.rate)
    else:
        batch(a.copies, a.workers)
