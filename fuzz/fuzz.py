"""Run one fuzz target under atheris (libFuzzer): ``python fuzz/fuzz.py FAMILY [libFuzzer options]``.

FAMILY is one of targets.FAMILIES; the libFuzzer options are passed on (corpus folders,
-runs=, -max_total_time=, -rss_limit_mb=, -artifact_prefix=, ...). ``-seeds=DIR`` (ours)
names the seed folder made by make_seeds.py (for rosbag2: where its metadata.yaml is).
With ``-replay FILE...`` the files are run once each without atheris (to check a finding).
"""
from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def _instrument_readers(atheris):
    """Coverage instrumentation of every function of sprintblur.io, patched in place (the package is
    installed editable, past the import hook of ``atheris.instrument_imports``)."""
    import importlib
    import inspect
    import pkgutil

    import sprintblur.io as pkg

    seen = set()
    for info in pkgutil.iter_modules(pkg.__path__):
        mod = importlib.import_module(f"sprintblur.io.{info.name}")
        if info.name in ("writers", "atomic"):
            continue
        for obj in list(vars(mod).values()):
            funcs = [obj] if inspect.isfunction(obj) else (
                [v for v in vars(obj).values() if inspect.isfunction(v)] if inspect.isclass(obj) else [])
            for f in funcs:
                if f.__module__ == mod.__name__ and id(f) not in seen:
                    seen.add(id(f))
                    atheris.instrument_func(f)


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

    _instrument_readers(atheris)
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
    main(sys.argv)
