"""Run one fuzz target under atheris (libFuzzer): ``python fuzz/fuzz.py FAMILY [libFuzzer options]``.

FAMILY is one of targets.FAMILIES; the libFuzzer options are passed on (corpus folders,
-runs=, -max_total_time=, -rss_limit_mb=, -artifact_prefix=, ...). ``-seeds=DIR`` (ours)
names the seed folder made by make_seeds.py (for rosbag2: where its metadata.yaml is).
With ``-replay FILE...`` the files are run once each without atheris (to check a finding), in
this process; with ``-replay-each FILE|DIR...`` each file runs in a child process of its own, so
that an input that kills the process (a stack overflow, an abort) is named instead of ending the
replay: the way to find which input of a campaign's corpus crashed it. Exit status 1 when any input
failed.
"""
from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


# Modules whose comparisons are mostly of numpy arrays (see _instrument_readers).
ARRAY_MODULES = ("sprintblur.live.stream",)


def _instrument_readers(atheris, family):
    """Coverage instrumentation of every function of sprintblur.io (and, for the network target,
    of the Livox SDK protocol and the live frame assembly), patched in place (the package is
    installed editable, past the import hook of ``atheris.instrument_imports``)."""
    import importlib
    import inspect
    import pkgutil

    import sprintblur.io as pkg

    from atheris.instrument_bytecode import patch_code

    seen = set()
    names = [f"sprintblur.io.{info.name}" for info in pkgutil.iter_modules(pkg.__path__)]
    if family == "net":
        names += ["sprintblur.livox_sdk.protocol", "sprintblur.livox_sdk.packet_stats", "sprintblur.live.stream"]
    for name in names:
        # Not readers; and the LAZ worker's pipe reads return as the kernel hands bytes over, so its
        # loop counts (coverage) would differ from run to run and the short pass would not repeat.
        if name.rsplit(".", 1)[1] in ("writers", "atomic", "laz_worker", "laz_worker_main"):
            continue
        mod = importlib.import_module(name)
        for obj in list(vars(mod).values()):
            funcs = [obj] if inspect.isfunction(obj) else (
                [v for v in vars(obj).values() if inspect.isfunction(v)] if inspect.isclass(obj) else [])
            for f in funcs:
                if f.__module__ == mod.__name__ and id(f) not in seen:
                    seen.add(id(f))
                    # Coverage only where the code compares numpy arrays: atheris keeps a reference
                    # to every non-bool result of a comparison it traces, so each array compared
                    # there stays alive (about 2 KB an input in the frame assembly; the campaign ran
                    # out of memory after 849,161 inputs). Its ints and bytes are compared in the
                    # protocol's parsers, traced in full.
                    f.__code__ = patch_code(f.__code__, trace_dataflow=name not in ARRAY_MODULES)


def _replay_each(family, seeds, paths):
    import signal
    import subprocess

    files = []
    for p in paths:
        files += sorted(os.path.join(p, f) for f in os.listdir(p)) if os.path.isdir(p) else [p]
    failed = 0
    for f in files:
        cmd = [sys.executable, os.path.abspath(__file__), family, "-replay", f]
        if seeds is not None:
            cmd.insert(3, f"-seeds={seeds}")
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode == 0:
            continue
        failed += 1
        how = (f"killed by {signal.Signals(-r.returncode).name}" if r.returncode < 0
               else f"exit status {r.returncode}: {r.stderr.strip().splitlines()[-1] if r.stderr.strip() else ''}")
        print(f"{f}: {how}")
    print(f"{len(files)} inputs replayed one a process, {failed} failed")
    return 1 if failed else 0


def main(argv):
    if len(argv) < 2:
        raise SystemExit(__doc__)
    family, rest = argv[1], argv[2:]
    seeds = next((a.split("=", 1)[1] for a in rest if a.startswith("-seeds=")), None)
    rest = [a for a in rest if not a.startswith("-seeds=")]
    meta = None
    if family == "rosbag2":
        if seeds is None:
            raise SystemExit("rosbag2: pass -seeds=DIR (make_seeds.py writes DIR/rosbag2-metadata.yaml)")
        with open(os.path.join(seeds, "rosbag2-metadata.yaml"), "rb") as f:
            meta = f.read()
    if rest and rest[0] == "-replay-each":
        return _replay_each(family, seeds, rest[1:])
    if rest and rest[0] == "-replay":
        from targets import Target
        t = Target(family, ros2_metadata=meta)
        try:
            for p in rest[1:]:
                with open(p, "rb") as f:
                    t(f.read())
                print(f"{p}: ok")
        finally:
            t.close()
        return
    import atheris

    _instrument_readers(atheris, family)
    from targets import Target

    target = Target(family, ros2_metadata=meta)
    if family.startswith("rosbag"):
        from sprintblur.io import rosbag as rb
        rb.typestore(True), rb.typestore(False)   # built once, outside the measured inputs
    atheris.Setup([argv[0]] + rest, target)
    try:
        atheris.Fuzz()
    finally:
        target.close()


if __name__ == "__main__":
    sys.exit(main(sys.argv))
