"""The job of the commands that read a recording and run the chain: recording -> Study."""
from __future__ import annotations

from .inputs import InputOptions, check_input_file  # noqa: F401  (check_input_file: the commands' own)


def require_torch(command: str) -> None:
    """A clear refusal where PyTorch (the recognition extra) is not installed."""
    try:
        import torch  # noqa: F401  (what the command goes on to use)
    except ImportError:
        raise ValueError(f"sprintblur {command} needs PyTorch: pip install 'sprintblur[recognition]'") from None


def load_and_run(args, methods):
    """The Study of the runner of the recording a command names (its parsed arguments or an
    ``InputOptions``), with ``methods``. A recording the runner is to be found in, in a format read
    chunk by chunk, is read in pieces: memory does not grow with its length."""
    from ..io.read import STREAMED_FORMATS, detect_format
    from ..study import Source, run_study

    opts = args if isinstance(args, InputOptions) else InputOptions.from_args(args)
    fmt = opts.format or detect_format(opts.path)
    chunked = opts.extract and fmt in STREAMED_FORMATS   # read chunk by chunk
    pieces = _track_pieces(opts, fmt, chunked)
    kw = dict(methods=methods, config=opts.chain, extraction=opts.extraction(),
              check_plausible=opts.check_plausible)
    study = run_study(Source(pieces), selection="extraction" if opts.extract else "given", **kw)
    study.mounting = pieces.mounting
    return study


def _track_pieces(opts: InputOptions, fmt, chunked):
    """A callable giving the recording's real returns in track axes as (points, times) pieces
    (one piece where not ``chunked``); ``.mounting`` is the mounting used."""
    from ..mounting import recording_to_track

    def pieces():
        records = 0
        chunks = opts.iter_chunks(fmt) if chunked else iter([opts.read()])
        for chunk in chunks:
            records += len(chunk)
            if not chunked and records == 0:
                break
            pts, t, used = recording_to_track(chunk, pieces.mounting or opts.mount, sensor_axes=not opts.track_axes)
            pieces.mounting = pieces.mounting or used
            yield pts, t
        if records == 0:
            raise ValueError(f"{opts.path}: the file holds no points")

    pieces.mounting = None
    return pieces


def sprint_analysis(points, times, **options):
    """(SprintAnalysis or None, a one-line note) for the runner's points in track axes: the
    figures a coach reads, or why they could not be had from this recording."""
    from ..sprint import analyze_sprint

    try:
        a = analyze_sprint(points, times, **options)
    except ValueError as e:
        return None, f"sprint analysis: not possible on this recording ({e})"
    pr = a.profile
    splits = ", ".join(f"{s['distance']:g} m {s['time']:.2f} s" for s in pr["splits"] if s.get("observed"))
    return a, (f"sprint analysis: MSS {pr['mss']:.2f} m/s, tau {pr['tau']:.2f} s, onset {pr['t_start']:.2f} s"
               + (f"; splits {splits}" if splits else ""))
