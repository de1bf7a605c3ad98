"""``sprintblur demo``: the main job on the built-in default recording.

The simulated Tele-15 recording of a sprint start (106 frames, 5.3 s; generated once, then
cached) -> the runner found in the full scene -> the chain with every method -> geometric
error against the ground truth -> recognition by the shipped PointNet++ (Tables I-III) ->
the report with the paper's figures.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from .. import paper as paper_figures
from ..config import ChainConfig


def register(sub) -> None:
    p = sub.add_parser(
        "demo", help="the main job: the chain, metrics, recognition and report on the built-in recording",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  sprintblur demo\n  sprintblur demo --out /tmp/demo --no-recognition")
    p.add_argument("--out", default="sprintblur-demo", help="report folder (default ./sprintblur-demo)")
    p.add_argument("--overwrite", action="store_true",
                   help="accepted for symmetry: an earlier report in --out is replaced anyway; a folder "
                        "holding other files is never replaced")
    p.add_argument("--no-recognition", action="store_true", help="skip the PointNet++ evaluation")
    p.add_argument("--repeats", type=int, default=5, help="recognition repeats with different sampling seeds")
    p.set_defaults(func=run)


def _is_our_output(path: Path) -> bool:
    from ..io.atomic import folder_state

    return folder_state(path)[0] == "ours"


def run(args) -> int:
    from ..io.atomic import check_output_folder
    from ..report import write_report
    from ..sim import default_recording
    from ..study import run_study

    out = Path(args.out)
    # The main job replaces its own earlier report; anything else in the folder stops it here.
    overwrite = args.overwrite or _is_our_output(out)
    check_output_folder(out, overwrite)
    if args.repeats < 1:
        raise ValueError(f"--repeats must be >= 1, got {args.repeats}")
    t0 = time.perf_counter()
    rec = default_recording()
    print(f"input: built-in recording, simulated Livox Tele-15 10 m behind the start, "
          f"{len(rec.points)} returns in {rec.n_frames} frames ({time.perf_counter() - t0:.1f} s to load or generate)")
    study = run_study(rec, selection="extraction", config=ChainConfig(drop_sparse_frames=True), t0=0.0,
                      n_frames=rec.n_frames)
    sel = study.selection
    precision, recall = sel.scores
    print(f"runner extraction: {int(sel.mask.sum())} points, precision {precision:.3f}, recall {recall:.3f} "
          f"(against the simulator's labels)")
    results = study.results
    ref = results["proposed"]
    cp = ref.curve.params
    print(f"frames: {ref.n_frames}; displacement curve (sprint model): v_max {cp['v_max']:.2f} m/s, "
          f"tau {cp['tau']:.2f} s; r_t {ref.params.r_t.min():.3f}-{ref.params.r_t.max():.3f} m, "
          f"median y_t {np.median(ref.params.y_t):.3f} m, z_t {np.median(ref.params.z_t):.3f} m")

    print(f"\ngeometry against the ground truth (metres; depth = extent along x, true = without blur; "
          f"{sel.caption})")
    print(f"{'method':10s}{'half':>7s}{'points':>8s}{'mean err':>10s}{'p95 err':>9s}{'chamfer':>9s}"
          f"{'depth':>7s}{'true':>7s}{'ms/frame':>10s}")
    for m, r in results.items():
        g = study.geometry[m]["summary"]
        ms = 1e3 * r.method_seconds_per_frame()
        for half, key in (("first", "first_half"), ("second", "second_half")):
            s = g[key]
            print(f"{m:10s}{half:>7s}{s.get('n_points', float('nan')):8.0f}{s['mean_error']:10.3f}"
                  f"{s['p95_error']:9.3f}{s['chamfer_visible']:9.3f}{s['depth']:7.2f}{s['depth_true']:7.2f}{ms:10.2f}")

    from ._common import sprint_analysis

    # The simulated runner's mass and stature, as a coach would give them: the force-velocity profile
    # (and the skeleton's scale).
    sprint, sprint_note = sprint_analysis(study.points, study.times, body_mass=rec.config.body_mass,
                                          stature=rec.config.height, skeleton=True)
    truth = rec.config.sprint
    print(f"\n{sprint_note} (simulated: MSS {truth.v_max:.2f} m/s, tau {truth.tau:.2f} s)")

    tables = {}
    if not args.no_recognition:
        tables = _recognition(study, args.repeats)
    notes = [f"Built-in recording: {rec!r}",
             f"Runner extraction: precision {precision:.3f}, recall {recall:.3f} against the simulator's labels.",
             f"Tables: {sel.caption}.", sprint_note]
    report = write_report(out, results, tables=tables, notes=notes, overwrite=overwrite,
                          truth_frames=None, sprint=sprint)
    print(f"\nreport: {report}/index.html")
    return 0


def _recognition(study, repeats):
    """Tables I-III with the shipped weights, the paper's figures beside ours."""
    try:
        from ..study import recognize
        rec = recognize(study, repeats=repeats)
    except ImportError as e:  # torch is an optional extra
        print(f"\nrecognition skipped: {e} (pip install '.[recognition]')")
        return {}
    rows = {part: [] for part in ("all", "first", "second")}
    print(f"\nrecognition as person by PointNet++ ({repeats} repeats, mean +- std) beside the paper; "
          f"p = mean softmax probability of 'person'; {rec.caption}")
    print(f"{'method':10s}{'all [%]':>14s}{'paper':>7s}{'p':>6s}{'first [%]':>14s}{'pts':>7s}{'paper':>13s}"
          f"{'second [%]':>14s}{'pts':>7s}{'paper':>13s}")
    for row in rec.summary():
        m = row["method"]
        prob = rec.methods[m].person_prob
        half = prob.shape[1] // 2
        p_part = {"all": float(prob.mean()), "first": float(prob[:, :half].mean()),
                  "second": float(prob[:, half:].mean())}
        line = f"{m:10s}"
        for part in ("all", "first", "second"):
            mean, std = row[f"acc_{part}_mean"], row[f"acc_{part}_std"]  # already in %
            paper = paper_figures.accuracy(m, part)
            paper_s = "" if paper is None else f"{paper:.1f}"
            if part == "all":
                line += f"{mean:8.1f}+-{std:4.1f}{paper_s:>7s}{p_part['all']:6.3f}"
            else:
                pp = paper_figures.points(m, part)
                paper_s = "" if paper is None else f"{paper:.1f}% {pp:.0f}"
                line += f"{mean:8.1f}+-{std:4.1f}{row[f'points_{part}_mean']:7.0f}{paper_s:>13s}"
            rows[part].append({"method": m, "accuracy [%]": round(mean, 1), "std [%]": round(std, 1),
                               "mean p(person)": round(p_part[part], 3),
                               "mean points": round(row[f"points_{part}_mean"], 1),
                               "paper accuracy [%]": paper_figures.accuracy(m, part),
                               **({"paper points": paper_figures.points(m, part)} if part != "all" else {})})
        print(line)
    return {f"Table I: recognition accuracy, all frames ({rec.caption})": rows["all"],
            "Table II: first half of the run": rows["first"],
            "Table III: second half of the run": rows["second"]}
