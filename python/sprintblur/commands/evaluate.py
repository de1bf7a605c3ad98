"""`sprintblur evaluate`: recognition as in the paper (Tables I-III), ModelNet accuracy, or every
measure of the recognition instruments (--measures)."""
from __future__ import annotations

import argparse
import sys

EPILOG = """examples:
  sprintblur evaluate                                  # Tables I-III on the default recording
  sprintblur evaluate --selection extraction           # ... on the runner found in the full scene
  sprintblur evaluate --methods none,proposed --repeats 3 --out results/
  sprintblur evaluate --frames my_frames.npz --up z    # any frames: keys '<method>/<frame number>'
  sprintblur evaluate --modelnet ../shared/data/modelnet40_5class   # accuracy of the weights
  sprintblur evaluate --instrument lidar40             # Tables I-III by the forty-class instrument
  sprintblur evaluate --instrument lidar40 --modelnet ../shared/data/modelnet40
  sprintblur evaluate --measures results/recognition --data ../shared/data/modelnet40
      # 40-class accuracy (full surfaces, single views), person vs rest, yaw stability, the blur
      # curve (blur_curve.png), synthetic shapes, Tables I-III by both instruments (measures.json)

Instruments: 'paper5' (default; the paper's five classes, 1,024 points) and 'lidar40' (forty
ModelNet40 classes trained on LiDAR-like single views, 256 points).

Frames are sampled (or padded) to the instrument's input size, centred and scaled into the unit sphere and
classified; a method's accuracy is the share of frames classified 'person', mean and standard
deviation over --repeats sampling seeds. Tables are printed and, with --out, published
together as the folder <out> (recognition_table{1,2,3}.csv, recognition_tables.md).
Weights files are read with torch.load(weights_only=True): one holding anything else than
tensors and plain data is refused, and nothing in it runs.
"""


def _load_npz_frames(path: str) -> dict:
    import numpy as np

    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise ValueError(f"cannot read {path!r} as .npz: {e}") from None
    frames: dict = {}
    for key in data.files:
        method, sep, idx = key.rpartition("/")
        if not sep or not idx.isdigit():
            raise ValueError(f"{path}: key {key!r} is not '<method>/<frame number>'")
        frames.setdefault(method, {})[int(idx)] = data[key]
    return {m: [d[i] for i in sorted(d)] for m, d in frames.items()}


def add_arguments(p: argparse.ArgumentParser) -> None:
    from ..config import METHODS

    p.add_argument("--instrument", choices=("paper5", "lidar40"), default="paper5",
                   help="which shipped weights classify (default: %(default)s, the paper's protocol)")
    p.add_argument("--weights", default=None, help="weights file (default: the instrument's shipped weights)")
    p.add_argument("--methods", default=",".join(METHODS),
                   help="comma-separated pipeline methods for the default recording (default: %(default)s)")
    p.add_argument("--selection", choices=("labels", "region", "extraction"), default="labels",
                   help="what of the default recording the chain is given: the simulator's runner labels, "
                        "the runner and its stray returns, or the runner found in the full scene "
                        "(default: %(default)s; the tables name it)")
    p.add_argument("--measures", default=None, metavar="DIR",
                   help="instead: every measure of both instruments into DIR (needs the forty-class data: "
                        "--data or $SPRINTBLUR_MODELNET; several minutes)")
    p.add_argument("--data", default=None, help="forty-class ModelNet root for --measures")
    p.add_argument("--frames", default=None, help=".npz of frames with keys '<method>/<frame number>' "
                   "instead of the default recording")
    p.add_argument("--up", default="z", help="vertical axis of --frames: x, y, z, -x, -y or -z (default: z)")
    p.add_argument("--repeats", type=int, default=5, help="sampling repeats (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="first sampling seed (default: %(default)s)")
    p.add_argument("--no-metrics", action="store_true", help="leave out the geometric metrics columns")
    p.add_argument("--out", default=None, help="folder for the CSV and Markdown tables (default: none written)")
    p.add_argument("--overwrite", action="store_true", help="replace the tables of an earlier run in --out")
    p.add_argument("--modelnet", nargs="?", const="", default=None, metavar="ROOT",
                   help="instead: accuracy on a ModelNet test split (ROOT, or $SPRINTBLUR_MODELNET)")


def _check(args) -> None:
    """Options refused before the model is loaded or anything is run."""
    from ..io.atomic import check_output_folder
    from .inputs import check_input_file

    if args.repeats < 1:
        raise ValueError(f"--repeats must be >= 1, got {args.repeats}")
    if args.up not in ("x", "y", "z", "-x", "-y", "-z"):
        raise ValueError(f"--up must be one of x, y, z, -x, -y, -z, got {args.up!r}")
    if args.weights is not None:
        check_input_file(args.weights, "weights file")
    if args.frames:
        check_input_file(args.frames, ".npz file")
    if args.out:
        check_output_folder(args.out, args.overwrite, [p for p in (args.weights, args.frames) if p])
    if args.measures:
        check_output_folder(args.measures, args.overwrite, [])


def run(args) -> int:
    from ._common import require_torch

    _check(args)
    frames = _load_npz_frames(args.frames) if args.frames else None   # a bad file refused before the model
    require_torch("evaluate")
    from ..recognition import evaluate as ev
    from ..recognition import tables

    if args.measures:
        from ..io.atomic import output_folder
        from ..recognition.measures import run_all
        from ..recognition.data import data_root

        root = data_root(args.data)   # refused before anything runs
        with output_folder(args.measures, args.overwrite, [], kind="recognition measures") as tmp:
            run_all(tmp, root, seed=args.seed, log=lambda s: print(s, flush=True))
        print(f"wrote {args.measures}")
        return 0
    model, classes = ev.load_model(args.weights if args.weights is not None else
                                   (ev.WEIGHTS_LIDAR40 if args.instrument == "lidar40" else ev.WEIGHTS))
    if args.modelnet is not None:
        rep = ev.evaluate_modelnet(model, classes, data=args.modelnet or None)
        print(f"ModelNet test: {rep['n']} shapes, overall {100 * rep['overall']:.2f} %, "
              f"class mean {100 * rep['class_mean']:.2f} %")
        for c, a in rep["per_class"].items():
            print(f"  {c:10s} {100 * a:6.2f} %")
        return 0
    if frames is not None:
        result = ev.evaluate_methods(frames, model, classes, repeats=args.repeats, seed=args.seed, up=args.up)
    else:
        from ..config import ChainConfig
        from ..methods import parse_methods

        methods = parse_methods(args.methods)
        # The full scene's extraction may miss the runner in a frame: such frames are dropped.
        config = ChainConfig(drop_sparse_frames=args.selection == "extraction")
        from ..study import evaluate_recording

        result = evaluate_recording(None, methods, model, classes, repeats=args.repeats, seed=args.seed,
                                       with_metrics=not args.no_metrics, selection=args.selection, config=config)
    sys.stdout.write(tables.to_text(result))
    if args.out:
        import os

        from ..io.atomic import output_folder

        with output_folder(args.out, args.overwrite, [p for p in (args.weights, args.frames) if p],
                           kind="recognition tables") as tmp:
            names = [p.name for p in tables.write_tables(result, tmp)]
        for name in names:
            print(f"wrote {os.path.join(args.out, name)}")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("evaluate", help="recognition accuracy as in the paper (Tables I-III)",
                              description=__doc__, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    p.set_defaults(func=run)
