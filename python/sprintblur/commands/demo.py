"""``sprintblur demo``: the chain on the built-in data, every method side by side."""
from __future__ import annotations

import argparse

import numpy as np

from ..config import ChainConfig, METHODS
from ..pipeline import process_sequence


def register(sub) -> None:
    p = sub.add_parser(
        "demo", help="run the chain on built-in data and print what it did",
        description="Runs frames -> SOR -> correction with every method on the built-in runner "
                    "stream and prints the per-frame parameters and timings.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  sprintblur demo\n  sprintblur demo --seed 3 --curve polynomial")
    p.add_argument("--seed", type=int, default=0, help="seed of the generated stream (default 0)")
    p.add_argument("--curve", choices=["sprint", "polynomial"], default="sprint",
                   help="form of the displacement curve that gives r_t (default sprint)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..synthetic import runner_stream

    points, times = runner_stream(seed=args.seed)
    config = ChainConfig(curve=args.curve)
    print(f"input: generated runner stream, {points.shape[0]} points over {times[-1] - times[0]:.2f} s")
    results = {m: process_sequence(points, times, method=m, config=config) for m in METHODS}
    ref = results["proposed"]
    p = ref.params
    half = p.t_ref.size // 2
    print(f"frames: {ref.n_frames} of {config.frame_duration * 1e3:.0f} ms; "
          f"fitted curve ({ref.curve.form}): "
          + ", ".join(f"{k}={v:.3g}" for k, v in ref.curve.params.items() if not isinstance(v, list)))
    print(f"{'':10s}{'first half':>14s}{'second half':>14s}")
    for name, values in (("points", p.n_raw), ("after SOR", p.n_sor), ("r_t [m]", p.r_t),
                         ("y_t [m]", p.y_t), ("z_t [m]", p.z_t)):
        print(f"{name:10s}{np.mean(values[:half]):14.3f}{np.mean(values[half:]):14.3f}")
    print(f"{'method':10s}{'points/frame':>14s}{'depth x [m]':>14s}{'ms/frame':>14s}")
    for m, r in results.items():
        depth = np.mean([np.ptp(f[:, 0]) for f in r.frames])
        ms = 1e3 * sum(r.timings.values()) / r.n_frames
        print(f"{m:10s}{np.mean(r.params.n_out):14.1f}{depth:14.3f}{ms:14.3f}")
    return 0
