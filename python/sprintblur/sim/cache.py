"""Where simulated recordings are kept: one folder per parameter set, written atomically."""
from __future__ import annotations

import os
from pathlib import Path


def cache_root() -> Path:
    """``$SPRINTBLUR_CACHE`` or ``$XDG_CACHE_HOME/sprintblur`` or ``~/.cache/sprintblur``."""
    env = os.environ.get("SPRINTBLUR_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "sprintblur"


def recording_dir(key: str, root: Path | None = None) -> Path:
    return (Path(root) if root is not None else cache_root()) / "sim" / key
