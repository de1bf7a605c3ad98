"""The options of every command that reads a recording, parsed once into one ``InputOptions``.

``correct``, ``report``, ``analyze`` and ``batch`` declare them with the functions here and read
them through ``InputOptions.from_args``: how a file is read (format, text columns, time column and
unit), where the sensor stood (mount or track axes), whether and where the runner is searched
(extraction, lane box), and, for the commands that run the chain, its parameters, frame strictness
and the plausibility check. ``live`` takes the mount, lane box and chain options from here too.
"""
from __future__ import annotations

import argparse
import math
import os
from dataclasses import dataclass, field
from typing import Optional

from ..config import ChainConfig

TIME_UNITS = ("s", "ms", "us", "ns")


def add_reading_options(p: argparse.ArgumentParser, *, positional: bool = True) -> None:
    """How the recording is read and where the runner is: every command that reads one."""
    if positional:
        p.add_argument("input", help="a recording: LVX/LVX2, Livox CSV, LAS/LAZ, PCD, PLY, ROS bag, NPY/NPZ, CSV/TXT")
    p.add_argument("--input-format", metavar="NAME", help="force a reader instead of detecting it")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--mount", metavar="X,Y,Z[,ROLL,PITCH,YAW]",
                   help="sensor pose in track axes (m, deg); default: the file's extrinsics, "
                        "else 10 m behind the start line, 0.8 m up")
    g.add_argument("--track-axes", action="store_true", help="the file is in track axes already")
    p.add_argument("--no-extract", action="store_true", help="the file holds only the runner: skip extraction")
    p.add_argument("--lane-box", metavar="X0,X1,Y0,Y1,Z0,Z1", help="keep only this box (track axes) when extracting")
    add_text_options(p)


def add_text_options(p: argparse.ArgumentParser) -> None:
    """How a text file's columns are read."""
    t = p.add_argument_group("text input (CSV/TXT)")
    t.add_argument("--columns", metavar="NAMES",
                   help="the columns in order, comma-separated ('x,y,z,intensity,' : an empty name is "
                        "ignored), or numbered ('x=0,y=1,z=2,time=3')")
    t.add_argument("--time-column", metavar="NAME|INDEX", help="the column that holds the point time")
    t.add_argument("--time-unit", choices=TIME_UNITS, help="unit of the time column (default s)")


def add_chain_options(p: argparse.ArgumentParser) -> None:
    """The chain's parameters: the commands that run it."""
    p.add_argument("--config", metavar="JSON", help="chain parameters (see 'sprintblur info' for the names)")
    p.add_argument("--strict-frames", action="store_true",
                   help="fail on frames with too few runner points instead of skipping them")
    p.add_argument("--allow-implausible", action="store_true",
                   help="keep a runner track beyond what a sprinter can do (speed, jumps, r_t, y_t, z_t) "
                        "with a warning, instead of refusing it")


def add_input_options(p: argparse.ArgumentParser) -> None:
    add_reading_options(p)
    add_chain_options(p)


def check_input_file(path, what: str = "recording file", folder_ok: bool = False) -> str:
    """A clear refusal for an input that is missing, unreadable or (unless ``folder_ok``: a
    ROS 2 bag is a folder) a folder."""
    path = os.fspath(path)
    if not os.path.lexists(path):
        raise ValueError(f"{path}: no such file")
    if os.path.isdir(path):
        if not folder_ok:
            raise ValueError(f"{path} is a folder, not a {what}")
    elif not os.path.isfile(path):
        raise ValueError(f"{path} is not a regular file")
    if not os.access(path, os.R_OK):
        raise ValueError(f"{path}: not readable (permission denied)")
    return path


def _numbered_columns(text: str):
    """'x=0,y=1,z=2,time=3' -> {'x': 0, ...}; a plain name list stays a string for the reader."""
    items = [c.strip() for c in text.split(",") if c.strip()]
    if not items or not any("=" in c for c in items):
        return text
    spec = {}
    for item in items:
        name, sep, idx = item.partition("=")
        name, idx = name.strip(), idx.strip()
        if not sep or not name or not idx.isdigit():
            raise ValueError(f"--columns: numbered columns are NAME=INDEX with INDEX >= 0, got {item!r}")
        if name in spec:
            raise ValueError(f"--columns: {name!r} given twice")
        spec[name] = int(idx)
    return spec


def parse_lane_box(text):
    """'X0,X1,Y0,Y1,Z0,Z1' -> ((x0, x1), (y0, y1), (z0, z1))."""
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        raise ValueError(f"--lane-box must be six numbers, got {text!r}") from None
    if len(v) != 6:
        raise ValueError(f"--lane-box must be six numbers, got {len(v)}")
    if not all(math.isfinite(x) for x in v) or not (v[0] < v[1] and v[2] < v[3] and v[4] < v[5]):
        raise ValueError(f"--lane-box must be finite X0,X1,Y0,Y1,Z0,Z1 with X0 < X1, Y0 < Y1, Z0 < Z1, got {text!r}")
    return (v[0], v[1]), (v[2], v[3]), (v[4], v[5])


def parse_chain_config(path: Optional[str]) -> ChainConfig:
    if not path:
        return ChainConfig()
    path = check_input_file(path, "JSON file")
    try:
        return ChainConfig.from_file(path)
    except UnicodeDecodeError:
        raise ValueError(f"--config {path}: not a UTF-8 JSON file") from None
    except TypeError as e:
        raise ValueError(f"--config {path}: {e}") from None


# The options as given on the command line: (attribute, flag, takes a value).
_FLAGS = (("input_format", "--input-format", True), ("mount", "--mount", True), ("track_axes", "--track-axes", False),
          ("no_extract", "--no-extract", False), ("lane_box", "--lane-box", True), ("columns", "--columns", True),
          ("time_column", "--time-column", True), ("time_unit", "--time-unit", True), ("config", "--config", True),
          ("strict_frames", "--strict-frames", False), ("allow_implausible", "--allow-implausible", False))


@dataclass(frozen=True)
class InputOptions:
    """A recording and how to read it, find the runner in it and run the chain on it."""
    path: Optional[str]
    format: Optional[str] = None
    reader: dict = field(default_factory=dict)      # the text reader's keywords
    mount: object = None                            # a Mounting, or None: the file's or the default
    track_axes: bool = False
    extract: bool = True
    lane_box: Optional[tuple] = None
    chain: ChainConfig = field(default_factory=ChainConfig)
    check_plausible: bool = True
    argv: tuple = ()                                # the options as given, for a command run per input

    @classmethod
    def from_args(cls, args, path=None, *, need_path: bool = True) -> "InputOptions":
        """Everything checked here, before any work: the input, the mount, the lane box, the config."""
        from ..mounting import Mounting

        path = getattr(args, "input", None) if path is None else path
        if need_path:
            path = check_input_file(path, folder_ok=True)
        reader = {}
        if getattr(args, "columns", None) is not None:
            reader["columns"] = _numbered_columns(args.columns)
        tc = getattr(args, "time_column", None)
        if tc is not None:
            reader["time_column"] = int(tc) if tc.strip().isdigit() else tc
        if getattr(args, "time_unit", None) is not None:
            reader["time_unit"] = args.time_unit
        mount = Mounting.parse(args.mount) if getattr(args, "mount", None) else None
        box = parse_lane_box(args.lane_box) if getattr(args, "lane_box", None) else None
        chain = parse_chain_config(getattr(args, "config", None))
        chain = chain.replace(drop_sparse_frames=not getattr(args, "strict_frames", False))
        argv = []
        for attr, flag, valued in _FLAGS:
            v = getattr(args, attr, None)
            if valued and v is not None:
                argv.append(f"{flag}={v}")      # one word: a value such as "-10,0,0.8" is no flag
            elif not valued and v:
                argv.append(flag)
        return cls(path=path, format=getattr(args, "input_format", None), reader=reader, mount=mount,
                   track_axes=bool(getattr(args, "track_axes", False)),
                   extract=not getattr(args, "no_extract", False), lane_box=box, chain=chain,
                   check_plausible=not getattr(args, "allow_implausible", False), argv=tuple(argv))

    def extraction(self):
        """The extraction's configuration: the lane box where one was given, else the defaults (None)."""
        if self.lane_box is None:
            return None
        from ..extraction import ExtractionConfig

        return ExtractionConfig(lane_box=self.lane_box)

    def read(self, path=None):
        """The whole recording (``path``: another file read the same way)."""
        from ..io.read import read

        return read(self.path if path is None else path, format=self.format, **self.reader)

    def iter_chunks(self, fmt=None):
        from ..io.read import iter_chunks

        return iter_chunks(self.path, format=fmt or self.format, **self.reader)
