"""Live and batch measurements on the default recording (loopback only).

  python benchmarks/bench_live.py offline            # streaming job over the LVX; read + extraction + chain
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
    from sprintblur.commands._common import ChainConfig  # noqa: F401
    from sprintblur.io.read import read
    from sprintblur.live.stream import run_lvx
    from sprintblur.runner_job import recording_to_track, run_chain
    from sprintblur.sim import default_recording

    path = default_recording().lvx_path
    c0, w0 = time.process_time(), time.perf_counter()
    job = run_lvx(path)
    c1, w1 = time.process_time(), time.perf_counter()
    rec = read(path)
    pts, t, _ = recording_to_track(rec)
    run_chain(pts, t, ["proposed"], t0=float(t.min()))
    c2, w2 = time.process_time(), time.perf_counter()
    span = 106 * 0.05
    print(json.dumps({"recording_s": span, "stream_cpu_s": c1 - c0, "stream_wall_s": w1 - w0,
                      "stream_x_realtime_cpu": span / (c1 - c0), "frames": len(job.frames),
                      "batch_cpu_s": c2 - c1, "batch_wall_s": w2 - w1, "batch_x_realtime_cpu": span / (c2 - c1)}))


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
        keys = ("packets", "lost_packets", "frames", "frames_held", "latency_ms_p50", "latency_ms_p99",
                "latency_ms_max", "cpu_share", "process_cpu_seconds", "seconds")
        print(json.dumps({"rate": rate, **{k: summ[k] for k in keys}}))
        shutil.rmtree(out, ignore_errors=True)


def batch(copies, workers_list):
    from sprintblur.batch import run_batch
    from sprintblur.sim import default_recording

    src = default_recording().lvx_path
    d = tempfile.mkdtemp(prefix="bench-batch-")
    inputs = []
    for i in range(copies):
        p = os.path.join(d, f"rec{i}.lvx")
        shutil.copy(src, p)
        inputs.append(p)
    for w in workers_list:
        out = os.path.join(d, f"out{w}")
        t0 = time.perf_counter()
        rows = run_batch(inputs, out, workers=w, extra_args=["--format", "npz"], progress=open(os.devnull, "w"))
        print(json.dumps({"workers": w, "recordings": copies, "wall_s": time.perf_counter() - t0,
                          "done": sum(r["status"] == "done" for r in rows)}))
    shutil.rmtree(d, ignore_errors=True)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=("offline", "live", "batch"))
    ap.add_argument("--rate", type=float, nargs="+", default=[1.0, 2.0, 4.0])
    ap.add_argument("--copies", type=int, default=8)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    a = ap.parse_args()
    if a.mode == "offline":
        offline()
    elif a.mode == "live":
        live(a.rate)
    else:
        batch(a.copies, a.workers)
