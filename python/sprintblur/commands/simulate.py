"""``sprintblur simulate``: write a simulated Tele-15 recording of a sprinter (LVX + truth)."""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path


EPILOG = """examples:
  sprintblur simulate --out run1                 # the default run: 106 frames, seed 0
  sprintblur simulate --out fast --frames 40 --v-max 11 --seed 3
  sprintblur simulate --out curve --curve-radius 60 --drift 0.01
  sprintblur simulate --default                  # build (or find) the cached default run
  sprintblur simulate --default --figures figs --evaluate

The folder gets recording.lvx (LVX v1.1, Tele-15, data type 2, 50 ms frames) and
recording.truth.npz (labels, ground truth, metadata). Points in the LVX file are in the
sensor's frame; the mounting pose is in the sidecar's metadata and in the LVX device
info (extrinsic_enable = 0: the points are not transformed)."""


def register(sub) -> None:
    p = sub.add_parser("simulate", help="simulate a Tele-15 recording of a sprinter with ground truth",
                       description="Simulate a Livox Tele-15 behind a sprinter: every beam is cast at its own "
                                   "time against the moving body, so the motion blur comes from the physics.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--out", type=Path, help="folder to write recording.lvx and recording.truth.npz into")
    where.add_argument("--default", action="store_true", help="generate or reuse the cached default recording")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an earlier simulated recording in --out (and figures in --figures); a folder "
                        "holding other files is never replaced")
    p.add_argument("--frames", type=int, default=None, help="number of 50 ms frames (default 106)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default 0)")
    p.add_argument("--t-start", type=float, default=None, help="sprint time of the first frame (s, default 0)")
    p.add_argument("--height", type=float, default=None, help="runner's stature (m, default 1.75)")
    p.add_argument("--v-max", type=float, default=None, help="top speed (m/s, default 10)")
    p.add_argument("--tau", type=float, default=None, help="acceleration time constant (s, default 1.2)")
    p.add_argument("--drift", type=float, default=None, help="sideways drift (m per m run, default 0)")
    p.add_argument("--curve-radius", type=float, default=None, help="path radius (m; 0 straight, >0 left)")
    p.add_argument("--sensor-distance", type=float, default=None, help="sensor distance behind the start line (m, default 10)")
    p.add_argument("--sensor-height", type=float, default=None, help="sensor height (m, default 0.8)")
    p.add_argument("--motion", type=Path, default=None, metavar="FILE.bvh",
                   help="motion capture for the body's segments (BVH), retargeted to its proportions")
    p.add_argument("--motion-cadence", choices=("sprint", "file"), default=None,
                   help="play the motion's stride at the sprint's step frequency (default) or at its own")
    p.add_argument("--trace", type=Path, default=None, metavar="FILE.csv",
                   help="a measured sprint (time and distance, or time and velocity) for the forward motion")
    p.add_argument("--scene", default=None, metavar="PEOPLE",
                   help="other people on the track: 'crowded' (all), or sprinter, coach, walker joined by '+'")
    p.add_argument("--no-background", action="store_true", help="leave out the lane-side objects and stands")
    p.add_argument("--original-models", action="store_true",
                   help="the original scan (even rosette), rigid body and basic returns instead of the models "
                        "calibrated to the Tele-15 (reproduces recordings made with them)")
    p.add_argument("--figures", type=Path, default=None,
                   help="also write PNG figures (points per frame, displacement, head y/z, frame views; "
                        "needs matplotlib) into this folder")
    p.add_argument("--evaluate", action="store_true",
                   help="also run the chain with every method on an ideal extraction (the runner and its "
                        "stray returns, from the labels) and print the metrics per half of the run")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=run)


def _overrides(args) -> dict:
    kw = {}
    pairs = [("frames", "n_frames"), ("seed", "seed"), ("t_start", "t_start"), ("height", "height"),
             ("v_max", "sprint__v_max"), ("tau", "sprint__tau"), ("drift", "sprint__drift"),
             ("curve_radius", "sprint__curve_radius"), ("sensor_height", "sensor__z")]
    for attr, key in pairs:
        v = getattr(args, attr)
        if v is not None:
            if isinstance(v, float) and not math.isfinite(v):
                raise ValueError(f"--{attr.replace('_', '-')} must be a finite number, got {v}")
            kw[key] = v
    if args.sensor_distance is not None:
        if not args.sensor_distance > 0 or not math.isfinite(args.sensor_distance):
            raise ValueError("--sensor-distance must be positive")
        kw["sensor__x"] = -float(args.sensor_distance)
    for name in ("motion", "trace"):
        path = getattr(args, name)
        if path is not None:
            if not path.is_file():
                raise ValueError(f"--{name}: {path} is not a file")
            kw[name] = str(path.resolve())
    if args.motion_cadence is not None:
        if args.motion is None:
            raise ValueError("--motion-cadence needs --motion")
        kw["motion_cadence"] = args.motion_cadence
    if args.scene is not None:
        from ..sim.crowd import parse_people

        kw["scene__people"] = parse_people(args.scene)
    if args.no_background:
        kw["scene__background"] = False
    if args.original_models:
        kw.update(scan_model="rosette", body_model="rigid", returns_model="basic")
    return kw


def run(args) -> int:
    from ..io.atomic import check_output_folder, output_folder
    from ..sim import SimConfig, default_recording, simulate
    from ..sim.cache import recording_dir

    kw = _overrides(args)
    if args.figures is not None:
        check_output_folder(args.figures, args.overwrite)
    if args.default:
        if kw:
            raise ValueError("--default takes no simulation options (it is the fixed default run)")
        rec = default_recording()
        folder = recording_dir(SimConfig().key())
    else:
        folder = args.out
        check_output_folder(folder, args.overwrite)
        if args.figures is not None and Path(args.figures).resolve() == Path(folder).resolve():
            raise ValueError("--figures must be another folder than --out")
        rec = simulate(**kw)
        # The recording and its sidecar appear together or not at all.
        with output_folder(folder, args.overwrite, kind="simulated recording") as tmp:
            rec.save(tmp)
    counts = rec.runner_counts()
    h = rec.n_frames // 2
    summary = {
        "folder": str(folder), "frames": rec.n_frames, "points": int(len(rec.points)),
        "runner_points_per_frame_first_half": float(counts[:h].mean()) if h else float(counts.mean()),
        "runner_points_per_frame_second_half": float(counts[h:].mean()),
        "generation_seconds": rec.generation_seconds, "config_key": rec.config.key(),
    }
    if args.figures is not None:
        from ..sim.figures import make_figures

        with output_folder(args.figures, args.overwrite, kind="simulation figures") as tmp:
            names = [Path(p).relative_to(tmp) for p in make_figures(rec, tmp)]
        summary["figures"] = [str(Path(args.figures) / n) for n in names]
    if args.evaluate:
        from ..study import run_study

        study = run_study(rec, selection="region", check_plausible=False)
        summary["evaluation_input"] = study.selection.caption
        summary["evaluation"] = {m: {half: g["summary"][half] for half in ("first_half", "second_half")}
                                 for m, g in study.geometry.items()}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"wrote {folder}/recording.lvx and recording.truth.npz: {summary['frames']} frames, "
              f"{summary['points']} returns; runner points per frame {summary['runner_points_per_frame_first_half']:.0f} "
              f"(first half) / {summary['runner_points_per_frame_second_half']:.0f} (second half)")
        for path in summary.get("figures", []):
            print(f"figure: {path}")
        if "evaluation" in summary:
            cols = ("n_points", "mean_error", "p95_error", "chamfer_visible", "depth", "depth_true")
            print(f"geometry against the ground truth ({summary['evaluation_input']})")
            print(f"{'method':10s} {'half':12s} " + " ".join(f"{c:>15s}" for c in cols))
            for method, halves in summary["evaluation"].items():
                for half, vals in halves.items():
                    print(f"{method:10s} {half:12s} " + " ".join(f"{vals[c]:15.3f}" for c in cols))
    return 0
