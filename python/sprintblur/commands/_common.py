"""Options shared by the commands that read a recording and run the chain."""
from __future__ import annotations

import argparse

from ..config import ChainConfig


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


def chain_config(args) -> ChainConfig:
    cfg = ChainConfig.from_file(args.config) if args.config else ChainConfig()
    return cfg.replace(drop_sparse_frames=not args.strict_frames)


def load_and_run(args, methods):
    from ..extraction import ExtractionConfig
    from ..io.read import read
    from ..mounting import Mounting
    from ..runner_job import recording_to_track, run_chain

    rec = read(args.input, format=args.input_format)
    if len(rec) == 0:
        raise ValueError(f"{args.input}: the file holds no points")
    mount = Mounting.parse(args.mount) if args.mount else None
    pts, t, mount = recording_to_track(rec, mount, sensor_axes=not args.track_axes)
    extraction = None
    if args.lane_box:
        try:
            v = [float(x) for x in args.lane_box.split(",")]
        except ValueError:
            raise ValueError(f"--lane-box must be six numbers, got {args.lane_box!r}") from None
        if len(v) != 6:
            raise ValueError(f"--lane-box must be six numbers, got {len(v)}")
        extraction = ExtractionConfig(lane_box=((v[0], v[1]), (v[2], v[3]), (v[4], v[5])))
    job = run_chain(pts, t, methods, chain_config(args), extract=not args.no_extract, extraction=extraction,
                    t0=float(t.min()))
    job.mounting = mount
    return rec, job
