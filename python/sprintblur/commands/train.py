"""`sprintblur train`: train the PointNet++ SSG recognition model on ModelNet: the paper's five
classes on full surfaces, or the forty-class lidar40 instrument on single views."""
from __future__ import annotations

import argparse

EPILOG = """examples:
  sprintblur train --data ../shared/data/modelnet40_5class --out /tmp/sprintblur-train
  SPRINTBLUR_MODELNET=/data/ModelNet40 sprintblur train --epochs 40 --out runs/short
  sprintblur train --out /tmp/sprintblur-train --stop-after-minutes 50   # run in parts; rerun to resume
  sprintblur train --out /tmp/sprintblur-train --precision bf16 --export-to weights.pt
  # the lidar40 instrument (forty classes from the folder, single views, validation split):
  sprintblur train --data ../shared/data/modelnet40 --views single --num-points 256 --centers 128,32 --val-fraction 0.1 --schedule cosine --balance 0.5 --epochs 16 --max-steps-per-epoch 140 --batch-size 32 --precision bf16 --out /tmp/lidar40

Rerunning with the same --out resumes after the last finished epoch (last.pt).
Weights of the best test accuracy (with --val-fraction: of the best validation accuracy, the test
split untouched) are in <out>/best.pt, per-epoch metrics in <out>/log.jsonl.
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
    p.add_argument("--classes", default="all", metavar="NAMES",
                   help="'all' (every class folder of --data, sorted: the five-class folder gives the paper's "
                        "five), 'paper5' (those five by name) or a comma-separated list (default: %(default)s)")
    p.add_argument("--views", choices=("full", "single"), default="full",
                   help="full surfaces (the paper) or LiDAR-like single views (the lidar40 instrument)")
    p.add_argument("--centers", default="512,128", metavar="C1,C2",
                   help="FPS centres of the two set-abstraction levels (default: %(default)s)")
    p.add_argument("--val-fraction", type=float, default=0.0,
                   help="> 0: carve a stratified validation split from the training shapes and select on it "
                        "(0: score and select on the test split, as the paper's port does)")
    p.add_argument("--val-seed", type=int, default=0, help="seed of the validation split (default: %(default)s)")
    p.add_argument("--schedule", choices=("step", "cosine"), default="step",
                   help="learning-rate schedule (default: %(default)s)")
    p.add_argument("--max-steps-per-epoch", type=int, default=0,
                   help="steps per epoch, 0 = one pass over the training shapes (default: %(default)s)")
    p.add_argument("--arch", choices=("pointnet2_ssg", "pointnet"), default="pointnet2_ssg",
                   help="the network: PointNet++ SSG (default) or PointNet")
    p.add_argument("--init-from", default=None, metavar="STATE_DICT",
                   help="with --arch pointnet: start from the shared 40-class PointNet "
                        "(../shared/data/pretrained/pointnet40/pointnet40_state_dict.pt)")
    p.add_argument("--source-points", type=int, default=1024,
                   help="points read per shape, single views drawn from them (default: %(default)s)")
    p.add_argument("--balance", type=float, default=0.0,
                   help="class sampling weight count**-BALANCE, 0..1 (default: %(default)s: every shape once)")


def _classes(text: str):
    from ..recognition.data import CLASSES

    if text == "paper5":
        return CLASSES
    if text == "all":
        return None
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names or len(set(names)) != len(names):
        raise ValueError(f"--classes: expected 'paper5', 'all' or distinct comma-separated names, got {text!r}")
    return names


def _centers(text: str) -> tuple:
    try:
        c = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--centers: expected two integers 'C1,C2', got {text!r}") from None
    if len(c) != 2:
        raise ValueError(f"--centers: expected two integers 'C1,C2', got {text!r}")
    return c


def run(args) -> int:
    from ._common import require_torch

    require_torch("train")
    from ..recognition.train import TrainConfig, train

    cfg = TrainConfig(classes=_classes(args.classes), views=args.views, centers=_centers(args.centers),
                      val_fraction=args.val_fraction, val_seed=args.val_seed, schedule=args.schedule,
                      balance=args.balance, max_steps_per_epoch=args.max_steps_per_epoch,
                      data=args.data, out=args.out, epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
                      weight_decay=args.weight_decay, lr_step=args.lr_step, lr_gamma=args.lr_gamma,
                      num_points=args.num_points, seed=args.seed, threads=args.threads,
                      stop_after_minutes=args.stop_after_minutes, precision=args.precision, arch=args.arch,
                      init_from=args.init_from, source_points=args.source_points)

    result = train(cfg, log=lambda s: print(s, flush=True))
    best = result["best"]
    print(f"done: {result['epochs_done']} epochs, best selection accuracy {best['overall']:.4f} at epoch {best['epoch']}")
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
