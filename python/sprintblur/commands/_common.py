"""Options shared by the commands that read a recording and run the chain."""
from __future__ import annotations

import argparse
import math
import os

from ..config import ChainConfig

TIME_UNITS = ("s", "ms", "us", "ns")


def add_input_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", help="a recording: LVX/LVX2, Livox CSV, LAS/LAZ, PCD, PLY, ROS bag, NPY/NPZ, CSV/TXT")
    p.add_argument("--input-format", metavar="NAME", help="force a reader instead of detecting it")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--mount", metavar="X,Y,Z[,ROLL,PITCH,YAW]",
                   help="sensor pose in track axes (m, deg); default: the file's extrinsics, "
                        "else 10 m behind the start line, 0.8 m up")
    g.add_argument("--track-axes", action="store_true", help="the file is in track axes already")
    p.add_argument("--no-extract", action="store_true", help="the file holds only the runner: skip extraction")
    p.add_argument("--lane-box", metavar="X0,X1,Y0,Y1,Z0,Z1", help="keep only this box (track axes) when extracting")
    p.add_argument("--config", metavar="JSON", help="chain parameters (see 'sprintblur info' for the names)")
    p.add_argument("--strict-frames", action="store_true",
                   help="fail on frames with too few runner points instead of skipping them")
    p.add_argument("--allow-implausible", action="store_true",
                   help="keep a runner track beyond what a sprinter can do (speed, jumps, r_t, y_t, z_t) "
                        "with a warning, instead of refusing it")
    t = p.add_argument_group("text input (CSV/TXT)")
    t.add_argument("--columns", metavar="NAMES",
                   help="the columns in order, comma-separated ('x,y,z,intensity,' : an empty name is "
                        "ignored), or numbered ('x=0,y=1,z=2,time=3')")
    t.add_argument("--time-column", metavar="NAME|INDEX", help="the column that holds the point time")
    t.add_argument("--time-unit", choices=TIME_UNITS, help="unit of the time column (default s)")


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


def reader_options(args) -> dict:
    """The text-reader keywords the user gave (names as the reader takes them, numbers as int)."""
    opts = {}
    if getattr(args, "columns", None) is not None:
        opts["columns"] = _numbered_columns(args.columns)
    tc = getattr(args, "time_column", None)
    if tc is not None:
        opts["time_column"] = int(tc) if tc.strip().isdigit() else tc
    if getattr(args, "time_unit", None) is not None:
        opts["time_unit"] = args.time_unit
    return opts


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


def read_input(args):
    """The recording named on the command line, with the reader options the user gave."""
    from ..io.read import read

    path = check_input_file(args.input, folder_ok=True)
    return read(path, format=args.input_format, **reader_options(args))


def parse_lane_box(text):
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        raise ValueError(f"--lane-box must be six numbers, got {text!r}") from None
    if len(v) != 6:
        raise ValueError(f"--lane-box must be six numbers, got {len(v)}")
    if not all(math.isfinite(x) for x in v) or not (v[0] < v[1] and v[2] < v[3] and v[4] < v[5]):
        raise ValueError(f"--lane-box must be finite X0,X1,Y0,Y1,Z0,Z1 with X0 < X1, Y0 < Y1, Z0 < Z1, got {text!r}")
    return v


def chain_config(args) -> ChainConfig:
    if args.config:
        path = check_input_file(args.config, "JSON file")
        try:
            cfg = ChainConfig.from_file(path)
        except UnicodeDecodeError:
            raise ValueError(f"--config {path}: not a UTF-8 JSON file") from None
        except TypeError as e:
            raise ValueError(f"--config {path}: {e}") from None
    else:
        cfg = ChainConfig()
    return cfg.replace(drop_sparse_frames=not args.strict_frames)


def early_checks(args) -> None:
    """Everything that can be refused before the work starts: the input, options, the config."""
    check_input_file(args.input, folder_ok=True)
    if args.mount:
        from ..mounting import Mounting

        Mounting.parse(args.mount)
    if args.lane_box:
        parse_lane_box(args.lane_box)
    chain_config(args)


# Formats read chunk by chunk from the file (the others are read whole anyway).
PIECEWISE_FORMATS = ("lvx", "lvx2", "las", "livox_csv", "rosbag")


def load_and_run(args, methods):
    """The Study of the runner of the recording a command names, with ``methods``. A recording
    the runner is to be found in, in a format read chunk by chunk, is read in pieces: memory does
    not grow with its length."""
    from ..extraction import ExtractionConfig
    from ..io.read import detect_format
    from ..mounting import Mounting
    from ..study import run_study

    early_checks(args)
    path = check_input_file(args.input, folder_ok=True)
    mount = Mounting.parse(args.mount) if args.mount else None
    extraction = None
    if args.lane_box:
        v = parse_lane_box(args.lane_box)
        extraction = ExtractionConfig(lane_box=((v[0], v[1]), (v[2], v[3]), (v[4], v[5])))
    fmt = args.input_format or detect_format(path)
    chunked = not args.no_extract and fmt in PIECEWISE_FORMATS
    pieces = _track_pieces(args, path, fmt, mount, chunked)
    kw = dict(methods=methods, config=chain_config(args), extraction=extraction,
              check_plausible=not args.allow_implausible)
    if chunked:
        study = run_study(pieces=pieces, **kw)
    else:
        pts, t = next(iter(pieces()))
        study = run_study(points=pts, times=t, selection="given" if args.no_extract else "extraction",
                          t0=float(t.min()), **kw)
    study.mounting = pieces.mounting
    return study


def _track_pieces(args, path, fmt, mount, chunked):
    """A callable giving the recording's real returns in track axes as (points, times) pieces
    (one piece where not ``chunked``); ``.mounting`` is the mounting used."""
    from ..io.read import iter_chunks, read
    from ..mounting import recording_to_track

    def pieces():
        records = 0
        chunks = iter_chunks(path, format=fmt, **reader_options(args)) if chunked else \
            iter([read(path, format=fmt, **reader_options(args))])
        for chunk in chunks:
            records += len(chunk)
            if not chunked and records == 0:
                break
            pts, t, used = recording_to_track(chunk, pieces.mounting or mount, sensor_axes=not args.track_axes)
            pieces.mounting = pieces.mounting or used
            yield pts, t
        if records == 0:
            raise ValueError(f"{args.input}: the file holds no points")

    pieces.mounting = None
    return pieces


def sprint_analysis(points, times, **options):
    """(SprintAnalysis or None, a one-line note) for the runner's points in track axes: the
    figures a coach reads, or why they could not be had from this recording."""
    from ..sprint import analyze_sprint

    try:
        a = analyze_sprint(points, times, **options)
    except ValueError as e:
        return None, f"sprint analysis: not possible on this recording ({e})"
    pr = a.profile
    splits = ", ".join(f"{s['distance']:g} m {s['time']:.2f} s" for s in pr["splits"] if s.get("observed"))
    return a, (f"sprint analysis: MSS {pr['mss']:.2f} m/s, tau {pr['tau']:.2f} s, onset {pr['t_start']:.2f} s"
               + (f"; splits {splits}" if splits else ""))
