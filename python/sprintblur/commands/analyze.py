"""``sprintblur analyze``: the sprint figures a coach reads (model, splits, force-velocity
profile, steps, posture) as profile.json, CSV, plots and an HTML page."""
from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser(
        "analyze", help="sprint analysis: onset, MSS, tau, splits, force-velocity profile, steps",
        description="Finds the runner, follows a stable body reference with per-point times, fits the "
                    "mono-exponential sprint model, and writes the onset, MSS, tau, MAC, split times, the "
                    "force-velocity profile (with --body-mass), steps, trunk lean and head height as "
                    "profile.json, CSV tables, plots and index.html. Figures the data cannot give are "
                    "listed as not resolved.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  sprintblur analyze sprint.lvx -o profile/ --body-mass 75 --stature 1.80\n"
               "  sprintblur analyze runner.csv --track-axes --no-extract -o profile/ --splits 10,20,30")
    from .inputs import add_reading_options

    add_reading_options(p)
    p.add_argument("-o", "--output", required=True, help="output folder")
    p.add_argument("--body-mass", type=float, metavar="KG", help="body mass: gives the force-velocity profile")
    p.add_argument("--stature", type=float, metavar="M", help="stature: air drag and the optimal profile")
    p.add_argument("--splits", default="5,10,20,30,40", metavar="D1,D2,...", help="split distances (m)")
    p.add_argument("--temperature", type=float, default=20.0, metavar="C", help="air temperature (deg C)")
    p.add_argument("--pressure", type=float, default=1013.25, metavar="HPA", help="air pressure (hPa)")
    p.add_argument("--wind", type=float, default=0.0, metavar="M/S", help="wind speed, positive from behind")
    p.add_argument("--no-skeleton", action="store_true",
                   help="leave out the skeleton (joints, joint angles, stick figures; it costs ~0.1 s a frame)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..sprint import analyze_sprint, write_profile
    from ..sprint.splits import parse_splits
    from .inputs import InputOptions

    splits = parse_splits(args.splits)
    opts = InputOptions.from_args(args)
    rec = opts.read()
    if len(rec) == 0:
        raise ValueError(f"{opts.path}: the file holds no points")
    a = analyze_sprint(rec, body_mass=args.body_mass, stature=args.stature, splits=splits,
                       temperature=args.temperature, pressure=args.pressure, wind=args.wind, mounting=opts.mount,
                       track_axes=opts.track_axes, extract=opts.extract, lane_box=opts.lane_box,
                       skeleton=not args.no_skeleton)
    skeleton = a.skeleton
    out = write_profile(args.output, a, overwrite=args.overwrite, protect=[args.input])
    pr = a.profile
    for n in pr["notes"]:
        print(n)
    print(f"onset {pr['t_start']:.3f} s, MSS {pr['mss']:.2f} m/s, tau {pr['tau']:.3f} s, MAC {pr['mac']:.2f} m/s^2")
    print("splits: " + ", ".join(f"{s['distance']:g} m {s['time']:.2f} s" + ("" if s["observed"] else " (extrapolated)")
                                 for s in pr["splits"]))
    if pr["fv"]:
        fv = pr["fv"]
        print(f"F0 {fv['F0_rel']:.2f} N/kg, V0 {fv['V0']:.2f} m/s, Pmax {fv['Pmax_rel']:.2f} W/kg, "
              f"RF max {fv['RF_max']:.3f}, DRF {fv['DRF']:.4f}")
    if pr["step_frequency"] is not None:
        print(f"{len(pr['steps'])} contacts; step frequency {pr['step_frequency']:.2f} Hz, "
              f"step length {pr['step_length']:.2f} m")
    for u in pr["unresolved"]:
        print(f"not resolved: {u}")
    if skeleton is not None:
        low = skeleton.low_confidence_joints()
        print(f"skeleton: stature {skeleton.stature:.2f} m ({'given' if skeleton.stature_given else 'estimated'}), "
              f"{len(skeleton.times)} frames" + (f"; low confidence: {', '.join(low)}" if low else ""))
    print(f"profile written to {out}/index.html")
    return 0
