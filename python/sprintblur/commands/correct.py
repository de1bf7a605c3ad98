"""``sprintblur correct``: a recording in, corrected frames and their parameters out."""
from __future__ import annotations

import argparse

import numpy as np

from ..config import METHODS
from ._common import load_and_run
from .inputs import InputOptions, add_input_options

from ..io.writers import FORMATS

OUTPUT_FORMATS = tuple(FORMATS)


def register(sub) -> None:
    p = sub.add_parser(
        "correct", help="remove the motion blur from a recording and write the corrected frames",
        description="Reads a recording, finds the runner, cuts 50 ms frames, removes statistical outliers "
                    "and applies the correction; writes one file a frame (or one file) plus the per-frame "
                    "parameters as CSV and JSON. The input is never modified.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
               "  sprintblur correct sprint.lvx -o corrected/\n"
               "  sprintblur correct sprint.lvx -o corrected.npz --one-file --method previous\n"
               "  sprintblur correct runner.csv --track-axes --no-extract -o out/ --format ply\n"
               "  sprintblur correct session1/recording.lvx --streaming -o again/   # what live gave")
    add_input_options(p)
    p.add_argument("-o", "--output", required=True, help="output folder (or file with --one-file)")
    p.add_argument("--method", choices=METHODS, default="proposed", help="what to apply (default proposed)")
    p.add_argument("--format", choices=OUTPUT_FORMATS, default=None,
                   help="output format (default: from the output's extension, else pcd)")
    p.add_argument("--one-file", action="store_true", help="write all frames into one file with a frame field")
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    p.add_argument("--streaming", action="store_true",
                   help="run the live streaming job over an LVX v1.1 recording (r_t, y_t, z_t from the frames "
                        "so far, as 'sprintblur live' does them): the same frames live gave")
    p.set_defaults(func=run)


def check_output(args) -> None:
    """Refuse an output that may not be written before any work is done."""
    import os

    from ..io.atomic import check_output_folder, check_target
    from ..io.writers import _format_of

    if args.one_file and args.format is None:
        try:
            _format_of(args.output, None)
        except ValueError:
            raise ValueError(f"{args.output}: cannot tell the output format from the extension; "
                             f"pass --format ({', '.join(OUTPUT_FORMATS)})") from None
        base = os.path.splitext(args.output)[0] + ".frames"
        for path in (args.output, base + ".csv", base + ".json"):
            check_target(path, args.overwrite, [args.input])
    else:
        check_output_folder(args.output, args.overwrite, [args.input])


def streaming_config(args, path):
    """The streaming job's configuration from correct's options: method, mount (--mount,
    --track-axes, else the file's extrinsics, else the default), chain config, lane box, extraction."""
    from ..extraction import ExtractionConfig
    from ..config import StreamConfig
    from ..replay import lvx_mounting
    from ..mounting import Mounting

    opts = InputOptions.from_args(args, path)
    if opts.mount is not None:
        mount = opts.mount
    elif opts.track_axes:
        mount = Mounting(0.0, 0.0, 0.0)
    else:
        mount = lvx_mounting(path) or Mounting()
    return StreamConfig(method=args.method, chain=opts.chain, extraction=opts.extraction() or ExtractionConfig(),
                        mount=mount, extract=opts.extract)


def run_streaming(args) -> int:
    from ..replay import write_lvx_frames
    from .inputs import check_input_file

    path = check_input_file(args.input)
    if args.input_format not in (None, "lvx"):
        raise ValueError(f"--streaming takes an LVX v1.1 recording, not --input-format {args.input_format}")
    cfg = streaming_config(args, path)
    check_output(args)
    fmt = args.format or (None if args.one_file else "pcd")
    job, written = write_lvx_frames(path, args.output, cfg, format=fmt, one_file=args.one_file,
                                    overwrite=args.overwrite)
    p = job.parameters()
    print(f"{args.method} (streaming): {len(job.frames)} frames, {int(p['n_raw'].sum())} runner points -> "
          f"{int(p['n_out'].sum())}; r_t {p['r_t'].min():.3f}-{p['r_t'].max():.3f} m, "
          f"y_t {np.median(p['y_t']):.3f} m, z_t {np.median(p['z_t']):.3f} m (medians); "
          f"{1e3 * job.process_seconds / max(job.frames_closed, 1):.2f} ms/frame")
    print(f"wrote {len(written['frames'])} file(s) to {args.output}")
    return 0


def run(args) -> int:
    from ..io.writers import write_frames

    if getattr(args, "streaming", False):
        return run_streaming(args)
    opts = InputOptions.from_args(args)
    check_output(args)
    job = load_and_run(opts, [args.method])
    result = job.results[args.method]
    fmt = args.format or (None if args.one_file else "pcd")
    written = write_frames(args.output, result.frames, format=fmt, one_file=args.one_file,
                           parameters=result.params.as_table(), overwrite=args.overwrite, protect=[args.input])
    for note in job.notes:
        print(note)
    p = result.params
    print(f"{args.method}: {result.n_frames} frames, {int(p.n_raw.sum())} runner points -> {int(p.n_out.sum())}; "
          f"r_t {p.r_t.min():.3f}-{p.r_t.max():.3f} m, y_t {np.median(p.y_t):.3f} m, z_t {np.median(p.z_t):.3f} m "
          f"(medians); {1e3 * sum(result.timings.values()) / result.n_frames:.2f} ms/frame")
    print(f"wrote {len(written['frames'])} file(s) to {args.output}")
    return 0
