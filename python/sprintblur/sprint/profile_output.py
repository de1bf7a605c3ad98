"""profile.json, CSV tables, plots and an HTML page of a sprint analysis, published as one
folder at once (``io.atomic.output_folder``)."""
from __future__ import annotations

import csv
import html
import json
import math
import os

import numpy as np

from .profile_figures import write_figures

def _clean(v):
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def _csv(path, header, rows):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in rows:
            w.writerow(["" if v is None else (f"{v:.6g}" if isinstance(v, float) else v) for v in r])


def _tables(folder, pr):
    summary = [("t_start", pr["t_start"]), ("mss", pr["mss"]), ("tau", pr["tau"]), ("mac", pr["mac"]),
               ("fit_rmse", pr["fit"]["rmse"]), ("time_to_90_mss", pr["time_to_90_mss"]),
               ("time_to_95_mss", pr["time_to_95_mss"]), ("step_frequency", pr["step_frequency"]),
               ("step_length", pr["step_length"]), ("distance_covered", pr["distance_covered"])]
    for k in ("mss", "tau", "t0"):
        lo, hi = pr["fit"]["ci95"][k]
        summary += [(f"{k}_ci95_low", lo), (f"{k}_ci95_high", hi)]
    if pr["fv"]:
        summary += [(f"fv_{k}", v) for k, v in pr["fv"].items() if isinstance(v, (int, float))]
    _csv(os.path.join(folder, "profile.csv"), ["key", "value"], summary)
    _csv(os.path.join(folder, "splits.csv"), ["distance", "time", "observed"],
         [(s["distance"], s["time"], s["observed"]) for s in pr["splits"]])
    v = pr["velocity"]
    _csv(os.path.join(folder, "velocity.csv"), ["t", "v", "v_model", "a_model"],
         zip(v["t"], v["v"], v["v_model"], v["a_model"]))
    cols = ["index", "foot", "touchdown", "toe_off", "x", "y", "step_length", "step_frequency", "contact_time",
            "flight_time", "n_points", "detected", "resolved", "touchdown_source", "toe_off_source"]
    _csv(os.path.join(folder, "steps.csv"), cols, [[s.get(c) for c in cols] for s in pr["steps"]])
    po = pr["posture"]
    _csv(os.path.join(folder, "posture.csv"), ["t", "lean_deg", "head_height"],
         zip(po["t"], po["lean_deg"], po["head_height"]))


def _html(folder, pr, figures, left_out):
    def f(v, d=3):
        return "-" if v is None else (f"{v:.{d}f}" if isinstance(v, float) else html.escape(str(v)))

    rows = [("onset t_start (s)", f(pr["t_start"])), ("MSS (m/s)", f(pr["mss"])), ("tau (s)", f(pr["tau"])),
            ("MAC (m/s^2)", f(pr["mac"])), ("fit RMSE (m)", f(pr["fit"]["rmse"])),
            ("time to 90 / 95 % MSS (s)", f"{f(pr['time_to_90_mss'])} / {f(pr['time_to_95_mss'])}"),
            ("step frequency (Hz)", f(pr["step_frequency"])), ("step length (m)", f(pr["step_length"]))]
    if pr["fv"]:
        fv = pr["fv"]
        rows += [("F0 (N, N/kg)", f"{f(fv['F0'], 1)}, {f(fv['F0_rel'], 2)}"), ("V0 (m/s)", f(fv["V0"], 2)),
                 ("Pmax (W, W/kg)", f"{f(fv['Pmax'], 0)}, {f(fv['Pmax_rel'], 2)}"),
                 ("F-v slope (N s/m/kg)", f(fv["FV_slope_rel"])), ("RF max", f(fv["RF_max"])), ("DRF", f(fv["DRF"]))]
        if "FV_imbalance" in fv:
            rows.append(("F-v profile vs optimal (%)", f(fv["FV_imbalance"], 1)))
    table = "".join(f"<tr><td>{html.escape(a)}</td><td>{b}</td></tr>" for a, b in rows)
    splits = "".join(f"<tr><td>{s['distance']:g}</td><td>{s['time']:.3f}</td>"
                     f"<td>{'yes' if s['observed'] else 'extrapolated'}</td></tr>" for s in pr["splits"])
    steps = "".join(f"<tr><td>{i}</td><td>{f(s['foot'])}</td><td>{f(s['touchdown'])}</td><td>{f(s['x'], 2)}</td>"
                    f"<td>{f(s['step_length'], 2)}</td><td>{f(s['step_frequency'], 2)}</td>"
                    f"<td>{f(s['contact_time'])}</td><td>{f(s['flight_time'])}</td>"
                    f"<td>{'seen' if s['detected'] else 'inferred'}</td></tr>" for i, s in enumerate(pr["steps"]))
    unresolved = "".join(f"<li>{html.escape(u)}</li>" for u in list(pr["unresolved"]) + left_out) or "<li>none</li>"
    imgs = "".join(f'<h2>{html.escape(g.title)}</h2><p><img src="{g.file}" alt="{html.escape(g.title)}" '
                   f'style="max-width:100%"></p>' for g in figures)
    page = f"""<!DOCTYPE html><html><head><meta charset="utf-8"><title>Sprint profile</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}}td,th{{padding:2px 10px;border-bottom:1px solid #ddd}}</style>
</head><body><h1>Sprint profile</h1><table>{table}</table>
<h2>Not resolved</h2><ul>{unresolved}</ul>{imgs}
<h2>Splits (from the onset of motion)</h2><table><tr><th>distance (m)</th><th>time (s)</th><th></th></tr>{splits}</table>
<h2>Steps</h2><table><tr><th>#</th><th>foot</th><th>touchdown (s)</th><th>x (m)</th><th>length (m)</th>
<th>frequency (Hz)</th><th>contact (s)</th><th>flight (s)</th><th></th></tr>{steps}</table>
<p>Times in seconds since the recording's first point. Data: profile.json, profile.csv, splits.csv,
velocity.csv, steps.csv, posture.csv.</p></body></html>"""
    with open(os.path.join(folder, "index.html"), "w") as fh:
        fh.write(page)


def write_profile_files(folder, analysis) -> None:
    """Write the profile's files (JSON, CSV, plots, HTML) into an existing folder being built, and
    the skeleton's where the analysis has one."""
    pr = _clean(analysis.profile)
    with open(os.path.join(folder, "profile.json"), "w") as fh:
        json.dump(pr, fh, indent=1)
    _tables(folder, pr)
    figures, left_out = write_figures(folder, analysis, pr)
    _html(folder, pr, figures, left_out)
    if getattr(analysis, "skeleton", None) is not None:
        from ..skeleton.output import write_analysis_skeleton

        write_analysis_skeleton(folder, analysis)


def write_profile(out_dir, analysis, *, overwrite: bool = False, protect=()) -> str:
    """Write the analysis into the folder ``out_dir`` (published as a whole); returns its path."""
    from ..io.atomic import output_folder

    with output_folder(out_dir, overwrite, protect, kind="sprint-profile") as tmp:
        write_profile_files(tmp, analysis)
    return os.fspath(out_dir)
