"""How much a reader may decode before it refuses: a budget checked before anything is allocated.

A small file can announce a huge content: a zip member inflating 1000-fold, a LAZ header
declaring 60 million points in 13 KB, a PCD ``binary_compressed`` raw size of 4 GB, a
zstd-compressed ROS 2 bag. Readers compare what a file announces with two numbers before
they allocate or inflate:

* ``max_bytes`` (default 256 MiB): the decompressed size of any one compressed part
  (an NPZ member, a PCD compressed block, LAZ point records, a zstd-compressed bag file,
  chunk or message).
* ``max_points`` (default 10 million): the points of one recording read whole from a format
  whose header announces the count (PCD, PLY, NPY/NPZ, LAS/LAZ, text, bags). ``iter_chunks``
  holds one chunk at a time and applies it to a chunk. LVX and LVX2 are exempt: their points
  are records the file itself holds, so a 60 s Tele-15 recording (14.4 million points) reads
  whole, and a small file cannot hold many.

A point costs about 75 bytes while it is read (the float64 result plus the decoded records),
and a reader holds at most one budget of decompressed bytes beside its result, so with the
defaults any file under 10 MB is read in under 1 GB (the tests measure the worst cases). Raise them by keyword,
``read(path, limits=Limits(max_points=50_000_000))``, ``limits={"max_bytes": 2 << 30}`` or
``read(path, max_bytes=...)``, or by environment variable, ``SPRINTBLUR_MAX_BYTES`` and
``SPRINTBLUR_MAX_POINTS`` (integers; a suffix K, M or G multiplies by 1024, 1024**2, 1024**3
for bytes and by 1000, 1000**2, 1000**3 for points). A keyword wins over the environment.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, fields, replace

DEFAULT_MAX_BYTES = 256 << 20
DEFAULT_MAX_POINTS = 10_000_000
ENV = {"max_bytes": "SPRINTBLUR_MAX_BYTES", "max_points": "SPRINTBLUR_MAX_POINTS"}
_SUFFIX = {"max_bytes": 1024, "max_points": 1000}


def _parse(name: str, value, source: str) -> int:
    if isinstance(value, bool):
        raise ValueError(f"{source}: {name} must be a positive integer, got {value!r}")
    if isinstance(value, str):
        s = value.strip().upper().replace("_", "")
        mult = 1
        for i, suffix in enumerate("KMG", start=1):
            if s.endswith(suffix) or s.endswith(suffix + "B") or s.endswith(suffix + "IB"):
                s = s[:s.index(suffix)]
                mult = _SUFFIX[name] ** i
                break
        try:
            value = int(s) * mult
        except ValueError:
            raise ValueError(f"{source}: {name} must be a positive integer (suffix K, M or G allowed), "
                             f"got {value!r}") from None
    try:
        as_int = int(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{source}: {name} must be a positive integer, got {value!r}") from None
    if as_int != value or as_int < 1:
        raise ValueError(f"{source}: {name} must be a positive integer, got {value!r}")
    return as_int


@dataclass(frozen=True)
class Limits:
    """The reading budget (see the module's description)."""

    max_bytes: int = DEFAULT_MAX_BYTES
    max_points: int = DEFAULT_MAX_POINTS

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, _parse(f.name, getattr(self, f.name), "Limits"))

    @classmethod
    def from_env(cls, environ=None) -> "Limits":
        """The defaults, replaced by ``SPRINTBLUR_MAX_BYTES`` / ``SPRINTBLUR_MAX_POINTS`` where set."""
        environ = os.environ if environ is None else environ
        kw = {}
        for name, var in ENV.items():
            if environ.get(var, "").strip():
                kw[name] = _parse(name, environ[var], f"environment variable {var}")
        return cls(**kw)

    def check_bytes(self, path, what: str, n_bytes) -> None:
        """Refuse ``n_bytes`` of decompressed data beyond ``max_bytes``."""
        if int(n_bytes) > self.max_bytes:
            raise ValueError(f"{path}: {what} would take {int(n_bytes):,} bytes, beyond the reading limit "
                             f"max_bytes={self.max_bytes:,}; {how_to_raise('max_bytes')}")

    def check_points(self, path, what: str, n_points) -> None:
        """Refuse ``n_points`` points beyond ``max_points``."""
        if int(n_points) > self.max_points:
            raise ValueError(f"{path}: {what} holds {int(n_points):,} points, beyond the reading limit "
                             f"max_points={self.max_points:,}; {how_to_raise('max_points')}, "
                             f"or read it piece by piece with sprintblur.io.iter_chunks")


def how_to_raise(name: str) -> str:
    return (f"raise it with read(..., limits={{'{name}': N}}) or the environment variable {ENV[name]}"
            + (" (or read(..., max_bytes=N))" if name == "max_bytes" else ""))


def resolve(limits=None, *, max_bytes=None) -> Limits:
    """The Limits to use: ``limits`` (a Limits, a dict of its fields, or None for the environment's),
    with ``max_bytes`` replacing its byte budget when given."""
    if limits is None:
        base = Limits.from_env()
    elif isinstance(limits, Limits):
        base = limits
    elif isinstance(limits, dict):
        unknown = sorted(set(limits) - {f.name for f in fields(Limits)})
        if unknown:
            raise ValueError(f"limits: unknown field {', '.join(map(str, unknown))} (known: max_bytes, max_points)")
        base = replace(Limits.from_env(), **{k: _parse(k, v, "limits") for k, v in limits.items()})
    else:
        raise ValueError(f"limits must be a sprintblur.io.limits.Limits, a dict or None, got {type(limits).__name__}")
    if max_bytes is not None:
        base = replace(base, max_bytes=_parse("max_bytes", max_bytes, "max_bytes"))
    return base
