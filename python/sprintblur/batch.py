"""Many recordings at once on Dask distributed: one ``sprintblur correct`` result folder per
recording, ``summary.csv`` / ``summary.json`` over all of them.

Each recording is one task; a task runs the ``correct`` command itself in the worker (so a result
folder is exactly what ``correct`` writes, atomically), and a failure is caught there and
reported as the recording's error while the others go on. A recording whose folder is already
complete (its manifest is there) is skipped, so a rerun after a stop does only what is left.
Without a scheduler address a ``LocalCluster`` of ``workers`` processes (one thread each) runs
on this machine; with one (``tcp://host:8786``) the tasks go to that cluster, whose workers must
see the same input and output paths (a shared filesystem).
"""
from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import os
import time
from typing import Optional, Sequence

SUMMARY_FIELDS = ("input", "status", "error", "frames", "runner_points", "top_speed_m_s", "seconds", "folder")


def folder_names(inputs: Sequence[str]) -> list:
    """A result folder name per input: its stem, made unique with a short hash of its path."""
    stems = [os.path.splitext(os.path.basename(os.path.normpath(p)))[0] or "recording" for p in inputs]
    out = []
    for p, s in zip(inputs, stems):
        if stems.count(s) > 1:
            s = f"{s}-{hashlib.sha1(os.path.abspath(p).encode()).hexdigest()[:8]}"
        out.append(s)
    return out


def is_done(folder: str) -> bool:
    from .io.atomic import MANIFEST

    return os.path.isfile(os.path.join(folder, MANIFEST))


def _read_result(folder: str) -> dict:
    """Frames, runner points and top speed from the tables ``correct`` wrote."""
    import numpy as np

    path = os.path.join(folder, "frames.csv")
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {"frames": 0, "runner_points": 0, "top_speed_m_s": None}
    t = np.array([float(r["t_ref"]) for r in rows])
    x = np.array([float(r["centroid_x"]) for r in rows])
    speed = np.abs(np.diff(x)) / np.diff(t) if len(rows) > 1 else np.zeros(0)
    speed = speed[np.isfinite(speed)]
    return {"frames": len(rows), "runner_points": int(sum(int(float(r["n_raw"])) for r in rows)),
            "top_speed_m_s": float(speed.max()) if speed.size else None}


def process_one(path: str, folder: str, extra_args: Sequence[str] = ()) -> dict:
    """Run ``sprintblur correct PATH -o FOLDER ...`` here; never raises for a bad recording."""
    from .cli import main

    t0 = time.perf_counter()
    row = {"input": path, "folder": folder, "status": "failed", "error": "", "frames": None,
           "runner_points": None, "top_speed_m_s": None}
    err, out = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            rc = main(["correct", os.fspath(path), "-o", os.fspath(folder), *extra_args])
        if rc == 0:
            row.update(_read_result(folder), status="done")
        else:
            lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
            row["error"] = lines[-1] if lines else f"exit code {rc}"
    except Exception as e:          # a worker must report, never die, for one bad recording
        row["error"] = f"{type(e).__name__}: {' '.join(str(e).split())}"
    row["seconds"] = time.perf_counter() - t0
    return row


def write_summary(out_dir: str, rows: list, extra: Optional[dict] = None) -> tuple:
    from .io.atomic import atomic_open

    def clean(v):
        return None if isinstance(v, float) and not math.isfinite(v) else v

    csv_path, json_path = os.path.join(out_dir, "summary.csv"), os.path.join(out_dir, "summary.json")
    with atomic_open(csv_path, "w", overwrite=True, newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=SUMMARY_FIELDS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in SUMMARY_FIELDS})
    with atomic_open(json_path, "w", overwrite=True, encoding="utf-8") as f:
        json.dump({"recordings": [{k: clean(r.get(k)) for k in SUMMARY_FIELDS} for r in rows], **(extra or {})},
                  f, indent=1)
    return csv_path, json_path


def run_batch(inputs: Sequence[str], out_dir: str, *, scheduler: Optional[str] = None, workers: int = 2,
              extra_args: Sequence[str] = (), progress=None, client=None) -> list:
    """Process every input; returns the summary rows (in input order) and writes the summary."""
    from distributed import Client, LocalCluster, as_completed

    from .progress import Progress

    inputs = [os.fspath(p) for p in inputs]
    if not inputs:
        raise ValueError("no inputs given")
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    out_dir = os.path.abspath(out_dir)
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise NotADirectoryError(f"{out_dir} is not a folder")
    os.makedirs(out_dir, exist_ok=True)
    folders = [os.path.join(out_dir, n) for n in folder_names(inputs)]
    rows: list = [None] * len(inputs)
    todo = []
    for i, (p, f) in enumerate(zip(inputs, folders)):
        if is_done(f):
            rows[i] = {"input": p, "folder": f, "status": "skipped", "error": "", **_safe_result(f), "seconds": 0.0}
        else:
            todo.append(i)
    t0 = time.perf_counter()
    with contextlib.ExitStack() as stack:
        if client is None and todo:
            if scheduler:
                client = stack.enter_context(Client(scheduler, timeout="30s"))
            else:
                cluster = stack.enter_context(LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                                           dashboard_address=None, host="127.0.0.1"))
                client = stack.enter_context(Client(cluster))
        with Progress("batch", len(todo), stream=progress) as bar:
            if todo:
                futures = {client.submit(process_one, inputs[i], folders[i], list(extra_args), pure=False,
                                         key=f"sprintblur-{i}-{os.path.basename(folders[i])}"): i for i in todo}
                for fut in as_completed(futures):
                    i = futures[fut]
                    try:
                        rows[i] = fut.result()
                    except Exception as e:     # the worker itself was lost
                        rows[i] = {"input": inputs[i], "folder": folders[i], "status": "failed",
                                   "error": f"{type(e).__name__}: {e}"}
                    bar.step(os.path.basename(inputs[i]))
    write_summary(out_dir, rows, {"scheduler": scheduler or f"LocalCluster({workers} workers)",
                                  "seconds": time.perf_counter() - t0, "extra_args": list(extra_args)})
    return rows


def _safe_result(folder):
    try:
        return _read_result(folder)
    except (OSError, ValueError, KeyError):
        return {}
