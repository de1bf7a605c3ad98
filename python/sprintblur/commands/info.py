"""``sprintblur info``: versions and defaults, or what a recording holds."""
from __future__ import annotations

import argparse
import json


def register(sub) -> None:
    p = sub.add_parser("info", help="show versions and defaults, or describe a recording",
                       description="Without a file: the package version, the compiled core and the default "
                                   "chain parameters. With a file: its format, points, duration and device.",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="examples:\n  sprintblur info\n  sprintblur info sprint.lvx")
    p.add_argument("input", nargs="?", help="a recording to describe")
    p.add_argument("--input-format", metavar="NAME", help="force a reader instead of detecting it")
    from .inputs import add_text_options

    add_text_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    if args.input:
        from .inputs import InputOptions

        rec = InputOptions.from_args(args).read()
        print(f"{args.input}: {rec.metadata.get('detected', '?')}, {len(rec)} points, {rec.duration:.3f} s")
        cols = [c for c in ("time_ns", "reflectivity", "tag", "line", "return_index") if getattr(rec, c) is not None]
        print(f"fields: points, times{''.join(', ' + c for c in cols)}")
        if rec.device:
            print("device: " + json.dumps(rec.device, default=str))
        return 0
    import numpy

    from .. import __version__, _core
    from ..config import ChainConfig

    print(f"sprintblur {__version__} (core: {_core.__file__})")
    print(f"numpy {numpy.__version__}")
    print("default chain parameters:")
    print(json.dumps(ChainConfig().to_dict(), indent=2))
    return 0
