"""``sprintblur batch``: many recordings on Dask distributed, one ``correct`` folder each."""
from __future__ import annotations

import argparse

from ..config import METHODS
from ..io.writers import FORMATS


def register(sub) -> None:
    p = sub.add_parser(
        "batch", help="correct many recordings in parallel (Dask), one result folder each",
        description="Runs 'sprintblur correct' on every input as one Dask task: on a LocalCluster of --workers "
                    "processes, or on the cluster at --scheduler (started with 'dask scheduler' and "
                    "'dask worker tcp://HOST:8786'; workers must see the same paths). Writes DIR/<name>/ as "
                    "correct does, and DIR/summary.csv and DIR/summary.json (input, status, error, frames, "
                    "runner points, top speed). A failing input is listed with its error while the rest "
                    "completes; recordings already done are skipped on a rerun. Exit 1 if any failed.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
               "  sprintblur batch season/*.lvx -o results/ --workers 4\n"
               "  sprintblur batch season/*.lvx -o /shared/results --scheduler tcp://head:8786")
    p.add_argument("inputs", nargs="+", help="recordings (any format correct reads)")
    p.add_argument("-o", "--output", required=True, help="output folder (one subfolder a recording)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler (default: a LocalCluster)")
    p.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes (default 2)")
    p.add_argument("--method", choices=METHODS, default="proposed", help="what to apply (default proposed)")
    p.add_argument("--format", choices=tuple(FORMATS), default=None,
                   help="frame files (default pcd)")
    from .inputs import add_chain_options, add_reading_options

    # The input options of correct, given to every recording's correct.
    add_reading_options(p, positional=False)
    add_chain_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise ValueError("sprintblur batch needs Dask distributed: pip install 'sprintblur[batch]'") from None
    from ..batch import run_batch
    from .inputs import InputOptions

    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    opts = InputOptions.from_args(args, need_path=False)     # the options refused once, not per input
    extra = ["--method", args.method, *opts.argv]
    if args.format:
        extra += ["--format", args.format]
    rows = run_batch(args.inputs, args.output, scheduler=args.scheduler, workers=args.workers, extra_args=extra)
    failed = [r for r in rows if r["status"] == "failed"]
    for r in failed:
        print(f"failed: {r['input']}: {r['error']}")
    done = sum(r["status"] == "done" for r in rows)
    skipped = sum(r["status"] == "skipped" for r in rows)
    print(f"{done} done, {skipped} skipped, {len(failed)} failed; summary in {args.output}/summary.csv")
    return 1 if failed else 0
