"""The whole stream as a user runs it: ``sprintblur correct``'s job (``load_and_run``, one method):
the LVX file read in pieces, the no-return records dropped, track axes, the runner found in the
full scene, the chain.

Prints, for the default recording (5.3 s) and for a 60 s Tele-15 file made by laying the
default recording's packages end to end (the runner starts again every 5.3 s; the plausibility
check is off for it): CPU seconds of the job and of reading alone, the stream's length over the
job's CPU time (x real time, one core's worth when run under ``taskset -c 0``), and the peak
resident memory of a fresh process doing the job (VmHWM).

    python benchmarks/bench_stream.py [--json out.json] [--seconds 60]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def tiled_lvx(src: str, dest: str, seconds: float) -> float:
    """``src``'s packages repeated until ``seconds`` are covered; returns the length (s)."""
    from sprintblur.io.lvx import index_lvx, write_lvx
    from sprintblur.io.lvx.records import TELE15_PACKAGE_DTYPE

    index = index_lvx(src)
    raw = np.fromfile(src, dtype=np.uint8)
    offsets = np.asarray(index.package_offset, dtype=np.int64)
    size = TELE15_PACKAGE_DTYPE.itemsize
    packages = np.stack([raw[o:o + size] for o in offsets]).view(TELE15_PACKAGE_DTYPE).reshape(-1)
    ts = packages["timestamp"].astype(np.int64)
    period = int(ts[-1] - ts[0]) + int(np.median(np.diff(ts)))
    reps = int(np.ceil(seconds * 1e9 / period))
    pts = packages["points"]
    mm = np.stack([pts["x"], pts["y"], pts["z"]], axis=-1).reshape(-1, 3).astype(np.int64)
    refl, tag = pts["reflectivity"].reshape(-1), pts["tag"].reshape(-1)
    stamps = np.concatenate([ts + r * period for r in range(reps)])
    write_lvx(dest, np.tile(mm, (reps, 1)), np.tile(refl, reps), np.tile(tag, reps), stamps, overwrite=True)
    return reps * period / 1e9


def job(path: str, check_plausible: bool = True) -> dict:
    """CPU seconds of the job on ``path`` as ``sprintblur correct`` runs it (``load_and_run``: the
    file read in pieces, track axes, extraction, the chain), and of reading the file alone."""
    from sprintblur.cli import build_parser
    from sprintblur.commands._common import load_and_run
    from sprintblur.io.read import iter_chunks
    from sprintblur.mounting import recording_to_track

    cpu = {}
    c = time.process_time()
    for chunk in iter_chunks(path):
        pass
    cpu["read"] = time.process_time() - c
    c = time.process_time()
    for chunk in iter_chunks(path):
        recording_to_track(chunk)
    cpu["read_and_track_axes"] = time.process_time() - c
    argv = ["correct", path, "-o", os.devnull] + ([] if check_plausible else ["--allow-implausible"])
    args = build_parser().parse_args(argv)
    c = time.process_time()
    study = load_and_run(args, ["proposed"])
    cpu["job"] = time.process_time() - c
    r = study.results["proposed"]
    cpu["chain"] = sum(r.timings.values())   # wall time of the chain's stages, inside the job
    cpu["frames"] = r.n_frames
    return cpu


def peak_memory(path: str, check_plausible: bool) -> float:
    """VmHWM (MB) of a fresh process running the job (ru_maxrss would carry the parent's peak)."""
    code = ("import sys; sys.path.insert(0, %r); import bench_stream as b; b.job(%r, %r); "
            "print([l for l in open('/proc/self/status') if l.startswith('VmHWM')][0].split()[1])"
            % (os.path.dirname(os.path.abspath(__file__)), path, check_plausible))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return int(out.stdout.strip().splitlines()[-1]) / 1024


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the figures to this file")
    ap.add_argument("--seconds", type=float, default=60.0, help="length of the long file (default 60 s)")
    ap.add_argument("--repeats", type=int, default=3, help="runs of the job; the median is reported")
    args = ap.parse_args()
    from sprintblur.sim import default_recording

    default = default_recording().lvx_path
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        long_path = os.path.join(tmp, "long.lvx")
        long_s = tiled_lvx(default, long_path, args.seconds)
        for name, path, span, plausible in (("default", default, 5.3, True), ("long", long_path, long_s, False)):
            runs = [job(path, plausible) for _ in range(args.repeats)]
            med = {k: float(np.median([r[k] for r in runs])) for k in runs[0]}
            med.update(seconds=span, x_real_time=span / med["job"], peak_mb=peak_memory(path, plausible))
            out[name] = med
            print(f"{name:8s} {span:6.1f} s: job {med['job']:.3f} CPU s ({med['x_real_time']:.2f}x real time; "
                  f"reading alone {med['read']:.3f}, with track axes {med['read_and_track_axes']:.3f}; "
                  f"chain {med['chain']:.3f}); peak {med['peak_mb']:.0f} MB", flush=True)
    out["load_average"] = os.getloadavg()
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
