"""``sprintblur info``: versions, the compiled core and the default chain parameters."""
from __future__ import annotations

import json


def register(sub) -> None:
    p = sub.add_parser("info", help="show versions and the default chain parameters",
                       description="Prints the package version, the compiled core and the defaults.",
                       epilog="example:\n  sprintblur info")
    p.set_defaults(func=run)


def run(args) -> int:
    import numpy

    from .. import __version__, _core
    from ..config import ChainConfig

    print(f"sprintblur {__version__} (core: {_core.__file__})")
    print(f"numpy {numpy.__version__}")
    print("default chain parameters:")
    print(json.dumps(ChainConfig().to_dict(), indent=2))
    return 0
