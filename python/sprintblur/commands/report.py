"""``sprintblur report``: the paper's figures and tables for a recording, as PNG + HTML."""
from __future__ import annotations

import argparse

from ..config import METHODS


def register(sub) -> None:
    p = sub.add_parser(
        "report", help="write the paper's figures for a recording (PNG images and an HTML page)",
        description="Runs the chain with every method, then writes an interactive 3-D view of every "
                    "frame and method (opens offline from the folder), Fig. 2 (displacement per frame and "
                    "fitted curve), Fig. 3 (head y and z), side/rear/front views of chosen frames (Figs. 7-9), "
                    "the parameters and the sprint profile.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  sprintblur report sprint.lvx -o report/\n"
               "  sprintblur report sprint.lvx -o report/ --frames 10,50,90 --overwrite")
    from .inputs import add_input_options

    add_input_options(p)
    p.add_argument("-o", "--output", required=True, help="report folder")
    p.add_argument("--frames", help="comma-separated frame numbers to draw (default: three across the run)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an earlier report in that folder (a folder holding other files is never replaced)")
    p.set_defaults(func=run)


def parse_frames(text):
    if not text:
        return None
    try:
        frames = [int(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"--frames must be comma-separated integers, got {text!r}") from None
    if any(k < 0 for k in frames):
        raise ValueError(f"--frames must be frame numbers >= 0, got {text!r}")
    return frames


def run(args) -> int:
    from ..report import write_report
    from ..io.atomic import check_output_folder
    from ._common import load_and_run, sprint_analysis
    from .inputs import InputOptions

    frames = parse_frames(args.frames)
    opts = InputOptions.from_args(args)
    check_output_folder(args.output, args.overwrite, [args.input])
    job = load_and_run(opts, list(METHODS))
    sprint, note = sprint_analysis(job.points, job.times)
    out = write_report(args.output, job.results, show_frames=frames, notes=job.notes + [note],
                       overwrite=args.overwrite, protect=[args.input], sprint=sprint)
    print(f"report written to {out}/index.html")
    return 0
