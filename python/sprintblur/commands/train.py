"""`sprintblur train`: train the PointNet++ SSG recognition model on ModelNet (five classes)."""
from __future__ import annotations

import argparse

EPILOG = """examples:
  sprintblur train --data ../shared/data/modelnet40_5class --out /tmp/sprintblur-train
  SPRINTBLUR_MODELNET=/data/ModelNet40 sprintblur train --epochs 40 --out runs/short
  sprintblur train --out /tmp/sprintblur-train --stop-after-minutes 50   # run in parts; rerun to resume
  sprintblur train --out /tmp/sprintblur-train --precision bf16 --export-to weights.pt

Rerunning with the same --out resumes after the last finished epoch (last.pt).
Weights of the best test accuracy are in <out>/best.pt, per-epoch metrics in <out>/log.jsonl.
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", default=None, help="ModelNet root (<class>/<split>/*.npy|.off|.txt); "
                   "default: $SPRINTBLUR_MODELNET")
    p.add_argument("--out", default="runs/pointnet2_ssg", help="folder for checkpoints and the log (default: %(default)s)")
    p.add_argument("--epochs", type=int, default=155, help="number of epochs (default: %(default)s, as the paper)")
    p.add_argument("--batch-size", type=int, default=24, help="default: %(default)s")
    p.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate (default: %(default)s)")
    p.add_argument("--weight-decay", type=float, default=1e-4, help="default: %(default)s")
    p.add_argument("--lr-step", type=int, default=20, help="epochs between rate decays (default: %(default)s)")
    p.add_argument("--lr-gamma", type=float, default=0.7, help="rate decay factor (default: %(default)s)")
    p.add_argument("--num-points", type=int, default=1024, help="points per shape (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="default: %(default)s")
    p.add_argument("--threads", type=int, default=0, help="torch threads, 0 = torch's default")
    p.add_argument("--precision", choices=("fp32", "bf16"), default="fp32",
                   help="bf16: matrix products in bfloat16 under autocast, several times faster on CPUs "
                        "with AMX; evaluation stays float32 (default: %(default)s)")
    p.add_argument("--export-to", default=None, metavar="PATH",
                   help="after training, write the inference weights to PATH (see --export-from)")
    p.add_argument("--export-from", choices=("best", "last"), default="best",
                   help="which epoch --export-to writes: the best test accuracy (best.pt, the earliest on a "
                        "tie) or the last one (last.pt) (default: %(default)s)")
    p.add_argument("--stop-after-minutes", type=float, default=0.0,
                   help="stop cleanly after the epoch that passes this many minutes (0 = never)")


def run(args) -> int:
    from ..recognition.train import TrainConfig, train

    cfg = TrainConfig(data=args.data, out=args.out, epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
                      weight_decay=args.weight_decay, lr_step=args.lr_step, lr_gamma=args.lr_gamma,
                      num_points=args.num_points, seed=args.seed, threads=args.threads,
                      stop_after_minutes=args.stop_after_minutes, precision=args.precision)
    result = train(cfg, log=lambda s: print(s, flush=True))
    best = result["best"]
    print(f"done: {result['epochs_done']} epochs, best test accuracy {best['overall']:.4f} at epoch {best['epoch']}")
    if args.export_to:
        from pathlib import Path

        from ..recognition.train import export_weights

        export_weights(Path(args.out) / f"{args.export_from}.pt", args.export_to)
        print(f"wrote {args.export_to}")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("train", help="train the PointNet++ recognition model on ModelNet",
                              description=__doc__, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    p.set_defaults(func=run)
