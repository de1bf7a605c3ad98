"""The skeleton against the simulator's truth on runs of several kinds: MPJPE per half of the run
(ankles and wrists apart), hip and knee flexion and trunk lean RMSE, the skeleton methods' mean
point error to the true surface beside deskew's and the proposed method's, and the tracker's cost
a frame. The tracker reads nothing of the simulator but the points and their times; the truth's
joint angles are computed here from its joint centres, projected on the running plane.

    python benchmarks/eval_skeleton.py [--json out.json] [--runs default,mocap_09_03,...]
"""
from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from sprintblur.config import ChainConfig
from sprintblur.sim import SimConfig, simulate
from sprintblur.skeleton import JOINT_NAMES, track_skeleton
from sprintblur.study import run_study

MOCAP = os.environ.get("SPRINTBLUR_MOCAP", os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data",
                                                        "mocap"))
RUNS = {
    "default": {},
    "mocap_09_03": {"motion": os.path.join(MOCAP, "09_03.bvh")},
    "mocap_09_07": {"motion": os.path.join(MOCAP, "09_07.bvh")},
    "stature_1.60": {"height": 1.60},
    "stature_1.95": {"height": 1.95},
    "v_max_8": {"sprint__v_max": 8.0},
    "v_max_11": {"sprint__v_max": 11.0},
    "curve_40m": {"sprint__curve_radius": 40.0},
    "sensor_1.5m": {"sensor__z": 1.5},
}
J = {n: i for i, n in enumerate(JOINT_NAMES)}


def _sagittal(truth, a, b):
    d = truth[:, J[b]] - truth[:, J[a]]
    return np.degrees(np.arctan2(d[:, 0], -d[:, 2]))


def true_angles(truth) -> dict:
    """Trunk lean, hip and knee flexion of the truth's joints, as ``skeleton.joints`` defines them."""
    d = truth[:, J["neck"]] - truth[:, J["pelvis"]]
    out = {"trunk_lean": np.degrees(np.arctan2(d[:, 0], d[:, 2]))}
    for side in ("left", "right"):
        th, sh = _sagittal(truth, f"{side}_hip", f"{side}_knee"), _sagittal(truth, f"{side}_knee", f"{side}_ankle")
        out[f"hip_flexion_{side}"] = th + out["trunk_lean"]
        out[f"knee_flexion_{side}"] = th - sh
    return out


def contact_errors(rec, sk) -> dict:
    """Median and worst |error| (s) of touchdowns and toe-offs against the truth, of the points'
    detector alone and with the ends read from the skeleton's feet, over the contacts the points
    found (detected, touchdown within 0.06 s of a true one after the start)."""
    from sprintblur.runner_points import runner_points
    from sprintblur.skeleton.contacts import refine_contacts
    from sprintblur.sprint.body_reference import body_reference
    from sprintblur.sprint.steps import find_contacts

    p, t, _ = runner_points(rec, None, None, False, True, None)
    ref = body_reference(p, t)
    points = find_contacts(p, t, ref.frame_t, ref.frame_y)
    tc = rec.contacts[rec.contacts[:, 2] > 0.05]
    out = {}
    for label, cs in (("points", points), ("feet", refine_contacts(sk, points))):
        td, to = [], []
        for c in cs:
            j = int(np.argmin(np.abs(tc[:, 2] - c["touchdown"])))
            if not c["detected"] or abs(tc[j, 2] - c["touchdown"]) >= 0.06:
                continue
            td.append(abs(c["touchdown"] - tc[j, 2]))
            if c["resolved"] or c.get("toe_off_source") == "skeleton":
                to.append(abs(c["toe_off"] - tc[j, 3]))
        out[label] = {"touchdown": [float(np.median(td)), float(np.max(td))],
                      "toe_off": [float(np.median(to)), float(np.max(to))], "contacts": len(td)}
    return out


def evaluate(name: str, overrides: dict) -> dict:
    rec = simulate(SimConfig().with_overrides(**overrides), cache=True)
    st = run_study(rec, selection="extraction", methods=["proposed", "deskew", "deskew+proposed", "skeleton", "skeleton+proposed"],
                   config=ChainConfig(drop_sparse_frames=True), check_plausible=False)
    geo = {m: {h: g["summary"][h]["mean_error"] for h in ("all", "first_half", "second_half")}
           for m, g in st.geometry.items()}
    t0 = time.process_time()
    sk = track_skeleton(rec)
    cpu = time.process_time() - t0
    truth = rec.joints_at(np.clip(sk.times, 0, rec.config.duration))
    err = np.linalg.norm(sk.positions - truth, axis=2)
    h = len(sk.times) // 2
    halves = (slice(0, h), slice(h, None))
    ang = true_angles(truth)
    return {
        "run": name, "overrides": overrides, "frames": len(sk.times),
        "mpjpe": [float(err[s].mean()) for s in halves],
        "per_joint": {n: [float(err[s, j].mean()) for s in halves] for n, j in J.items()},
        "ankles": [float(err[s, [J["left_ankle"], J["right_ankle"]]].mean()) for s in halves],
        "wrists": [float(err[s, [J["left_wrist"], J["right_wrist"]]].mean()) for s in halves],
        "angle_rmse": {k: [float(np.sqrt(np.mean((sk.angles[k][s] - v[s]) ** 2))) for s in halves]
                       for k, v in ang.items()},
        "geometry": geo, "skeleton_over_proposed": geo["skeleton"]["all"] / geo["proposed"]["all"],
        "skeleton_proposed_over_proposed": geo["skeleton+proposed"]["all"] / geo["proposed"]["all"],
        "stature": [sk.stature, rec.config.height], "cpu_ms_per_frame": 1000.0 * cpu / len(sk.times),
        "contacts": contact_errors(rec, sk),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", help="write every figure here")
    ap.add_argument("--runs", default=",".join(RUNS), help="comma-separated run names")
    args = ap.parse_args()
    rows = []
    for name in args.runs.split(","):
        r = evaluate(name, RUNS[name])
        rows.append(r)
        g = r["geometry"]
        print(f"{name:14s} MPJPE {r['mpjpe'][0]:.3f} / {r['mpjpe'][1]:.3f} m (ankles {r['ankles'][0]:.3f} / "
              f"{r['ankles'][1]:.3f}, wrists {r['wrists'][0]:.3f} / {r['wrists'][1]:.3f}); point error skeleton "
              f"{g['skeleton']['all']:.4f} / {g['skeleton']['second_half']:.4f}, deskew {g['deskew']['all']:.4f} / "
              f"{g['deskew']['second_half']:.4f}, x{r['skeleton_over_proposed']:.2f} of proposed; skeleton+proposed "
              f"{g['skeleton+proposed']['all']:.4f} / {g['skeleton+proposed']['second_half']:.4f} "
              f"(x{r['skeleton_proposed_over_proposed']:.2f}); knee RMSE "
              f"{r['angle_rmse']['knee_flexion_left'][0]:.1f} / {r['angle_rmse']['knee_flexion_left'][1]:.1f} deg, "
              f"hip {r['angle_rmse']['hip_flexion_left'][0]:.1f} / {r['angle_rmse']['hip_flexion_left'][1]:.1f}, "
              f"trunk {r['angle_rmse']['trunk_lean'][0]:.1f} / {r['angle_rmse']['trunk_lean'][1]:.1f}; "
              f"{r['cpu_ms_per_frame']:.0f} ms a frame", flush=True)
        c = r["contacts"]
        print(f"{'':14s} contacts (median / worst s): touchdown points {c['points']['touchdown'][0]:.3f} / "
              f"{c['points']['touchdown'][1]:.3f}, with the feet {c['feet']['touchdown'][0]:.3f} / "
              f"{c['feet']['touchdown'][1]:.3f}; toe-off points {c['points']['toe_off'][0]:.3f} / "
              f"{c['points']['toe_off'][1]:.3f}, with the feet {c['feet']['toe_off'][0]:.3f} / "
              f"{c['feet']['toe_off'][1]:.3f}", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
