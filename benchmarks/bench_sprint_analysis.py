"""Sprint analysis against the simulator's truth over the target range (v_max 8.5-11 m/s,
tau 1.0-1.4 s): model, onset, velocity, splits and steps. Runner points from the simulator's
labels (``--extract`` finds them instead)."""
from __future__ import annotations

import argparse
import time

import numpy as np

import sprintblur
from sprintblur.sprint import analyze_sprint
from sprintblur.sprint.model_fit import time_at_distance
from sprintblur.sprint.steps import summarise_steps

RUNS = [(8.5, 1.4, 140, 1), (11.0, 1.0, 106, 2), (9.5, 1.2, 120, 3), (10.5, 1.3, 112, 4)]


def truth_steps(rec, t_split):
    c = rec.contacts
    rows = []
    for i in range(len(c)):
        nxt = c[i + 1] if i + 1 < len(c) else None
        rows.append({"touchdown": c[i, 2], "step_length": None if nxt is None else nxt[4] - c[i, 4],
                     "step_frequency": None if nxt is None else 1.0 / (nxt[2] - c[i, 2])})
    return summarise_steps(rows, t_split)


def evaluate(rec, extract=False):
    sp = rec.config.sprint
    if extract:
        a = analyze_sprint(rec)
    else:
        r = rec.labels == 0
        a = analyze_sprint(rec.points_track()[r], rec.times[r])
    pr = a.profile
    vt = np.asarray(pr["velocity"]["t"])
    v_true = np.interp(vt, rec.reference_t, rec.reference_velocity)
    v_meas = np.array([np.nan if v is None else v for v in pr["velocity"]["v"]])
    ok = np.isfinite(v_meas) & (vt > 0.2)
    d = np.array([s["distance"] for s in pr["splits"]])
    obs = np.array([s["observed"] for s in pr["splits"]])
    split_err = np.array([s["time"] for s in pr["splits"]]) - time_at_distance(d, sp.v_max, sp.tau)
    steps = [s for s in pr["steps"] if s["detected"]]
    tc = rec.contacts[rec.contacts[:, 2] > 0.05]     # contacts after the block start
    td_err, found, used = [], 0, set()
    foot_ok = 0
    for c in tc:
        e = [s["touchdown"] - c[2] for s in pr["steps"]]
        j = int(np.argmin(np.abs(e))) if e else -1
        if j >= 0 and abs(e[j]) < 0.06:
            found += 1
            used.add(j)
            if pr["steps"][j]["detected"]:
                td_err.append(e[j])
                foot_ok += pr["steps"][j]["foot"] == ("left" if c[1] == 0 else "right")
    # Contacts reported where the truth has none (doubles, a swing foot taken for a contact).
    extra = sum(1 for j, s in enumerate(pr["steps"]) if j not in used and s["touchdown"] > 0.05)
    truth_h = truth_steps(rec, pr["half_split_time"])
    h = pr["steps_by_half"]
    return {
        "mss": pr["mss"] - sp.v_max, "tau": pr["tau"] - sp.tau, "onset": pr["t_start"] - rec.onset,
        "v_rmse_measured": float(np.sqrt(np.mean((v_meas[ok] - v_true[ok]) ** 2))),
        "v_rmse_model": float(np.sqrt(np.mean((np.asarray(pr["velocity"]["v_model"])[ok] - v_true[ok]) ** 2))),
        "split_err_max_observed": float(np.max(np.abs(split_err[obs]))) if obs.any() else float("nan"),
        "splits_observed": f"{int(obs.sum())}/{len(obs)}",
        "contacts": f"{found}/{len(tc)} (seen {len(steps)}, inferred {len(pr['steps']) - len(steps)}, "
                    f"extra {extra}, foot right {foot_ok}/{len(td_err)})",
        "td_err_median_abs": float(np.median(np.abs(td_err))), "td_err_max_abs": float(np.max(np.abs(td_err))),
        "td_within_30ms": f"{int(np.sum(np.abs(td_err) <= 0.03))}/{len(td_err)}",
        "freq_err_halves": [round(h[k]["step_frequency"] - truth_h[k]["step_frequency"], 3)
                            for k in ("first_half", "second_half")],
        "length_err_halves": [round(h[k]["step_length"] - truth_h[k]["step_length"], 3)
                              for k in ("first_half", "second_half")],
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--extract", action="store_true")
    ap.add_argument("--runs", type=int, default=len(RUNS))
    args = ap.parse_args()
    for v, tau, n, seed in RUNS[: args.runs]:
        t0 = time.perf_counter()
        rec = sprintblur.simulate(n_frames=n, sprint__v_max=v, sprint__tau=tau, seed=seed, cache=True)
        t1 = time.perf_counter()
        res = evaluate(rec, args.extract)
        print(f"v_max {v} tau {tau} frames {n} seed {seed} (sim {t1 - t0:.0f} s, analysis "
              f"{time.perf_counter() - t1:.1f} s)")
        for k, val in res.items():
            print(f"  {k}: {round(val, 4) if isinstance(val, float) else val}")


if __name__ == "__main__":
    main()
