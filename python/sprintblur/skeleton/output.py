"""The skeleton's files in an analysis folder: skeleton.csv (every joint of every frame, with
its confidence), angles.csv, the angle curves and stick figures at touchdown, mid-stance and
toe-off of the contacts the sprint analysis found."""
from __future__ import annotations

import csv
import os

import numpy as np

from .joints import ANGLE_NAMES, Skeleton

_BONES = (("head", "neck"), ("neck", "pelvis"), ("neck", "left_shoulder"), ("neck", "right_shoulder"),
          ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"), ("right_shoulder", "right_elbow"),
          ("right_elbow", "right_wrist"), ("pelvis", "left_hip"), ("pelvis", "right_hip"), ("left_hip", "left_knee"),
          ("left_knee", "left_ankle"), ("right_hip", "right_knee"), ("right_knee", "right_ankle"))


def _write_csv(path, header, rows):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def _moments(contacts):
    """(label, time, foot) of touchdown, mid-stance and toe-off of up to three resolved contacts
    spread over the run."""
    done = [c for c in contacts if c.get("resolved") and c.get("detected", True)]
    if not done:
        return []
    pick = [done[i] for i in sorted({0, len(done) // 2, len(done) - 1})]
    out = []
    for c in pick:
        td, to = float(c["touchdown"]), float(c["toe_off"])
        foot = str(c.get("foot", ""))
        out += [(f"touchdown {td:.2f} s", td, foot), (f"mid-stance {0.5 * (td + to):.2f} s", 0.5 * (td + to), foot),
                (f"toe-off {to:.2f} s", to, foot)]
    return out


def write_skeleton_files(folder, skeleton: Skeleton, contacts=()) -> list:
    """Write the skeleton's tables and figures into ``folder``; returns the files written."""
    names = skeleton.joint_names
    rows = [(f"{t:.4f}", n, f"{p[0]:.4f}", f"{p[1]:.4f}", f"{p[2]:.4f}", f"{c:.3f}")
            for t, ps, cs in zip(skeleton.times, skeleton.positions, skeleton.confidence)
            for n, p, c in zip(names, ps, cs)]
    _write_csv(os.path.join(folder, "skeleton.csv"), ("t", "joint", "x", "y", "z", "confidence"), rows)
    _write_csv(os.path.join(folder, "angles.csv"), ("t",) + ANGLE_NAMES,
               [[f"{t:.4f}"] + [f"{skeleton.angles[a][k]:.2f}" for a in ANGLE_NAMES]
                for k, t in enumerate(skeleton.times)])
    written = ["skeleton.csv", "angles.csv"]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = skeleton.times
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for ax, (title, keys) in zip(axes, (("hip flexion (deg)", ("hip_flexion_left", "hip_flexion_right")),
                                        ("knee flexion (deg)", ("knee_flexion_left", "knee_flexion_right")),
                                        ("trunk lean (deg)", ("trunk_lean",)))):
        for k in keys:
            ax.plot(t, skeleton.angles[k], color="tab:blue" if k.endswith("left") else
                    ("tab:red" if k.endswith("right") else "k"), label=k.replace("_", " "))
        for c in contacts:
            if c.get("resolved"):
                ax.axvspan(c["touchdown"], c["toe_off"], color="0.85", lw=0)
        ax.set_ylabel(title)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s); grey: foot contacts")
    fig.tight_layout()
    fig.savefig(os.path.join(folder, "skeleton_angles.png"), dpi=90)
    plt.close(fig)
    written.append("skeleton_angles.png")
    moments = _moments(contacts)
    if moments:
        idx = {n: i for i, n in enumerate(names)}
        cols = 3
        rows_n = (len(moments) + cols - 1) // cols
        fig, axes = plt.subplots(rows_n, cols, figsize=(3.2 * cols, 3.6 * rows_n), squeeze=False)
        for ax, (label, when, foot) in zip(axes.ravel(), moments):
            j = skeleton.at(np.clip(when, t.min(), t.max()))
            x0 = j[idx["pelvis"], 0]
            for a, b in _BONES:
                colour = "tab:blue" if "left" in a + b else ("tab:red" if "right" in a + b else "k")
                ax.plot([j[idx[a], 0] - x0, j[idx[b], 0] - x0], [j[idx[a], 2], j[idx[b], 2]], color=colour, lw=2)
            ax.axhline(0.0, color="0.5", lw=1)
            ax.set_title(f"{label} ({foot})", fontsize=9)
            ax.set_xlim(-0.9, 0.9)
            ax.set_ylim(-0.05, 1.9)
            ax.set_aspect("equal")
        for ax in axes.ravel()[len(moments):]:
            ax.axis("off")
        fig.suptitle("side view (running to the right; blue left, red right)", fontsize=10)
        fig.tight_layout()
        fig.savefig(os.path.join(folder, "skeleton_sticks.png"), dpi=90)
        plt.close(fig)
        written.append("skeleton_sticks.png")
    return written


def write_analysis_skeleton(folder, analysis) -> list:
    """The skeleton of a sprint analysis (``analyze_sprint(..., skeleton=True)``) written beside its
    profile, with the analysis's contacts (its steps' times are from the recording's first point)."""
    if analysis.skeleton is None:
        return []
    origin = analysis.profile["time_origin"]
    steps = [dict(r, touchdown=r["touchdown"] + origin, toe_off=r["toe_off"] + origin) for r in analysis.profile["steps"]]
    written = write_skeleton_files(folder, analysis.skeleton, steps)
    page = os.path.join(folder, "index.html")
    if os.path.exists(page):   # the profile's page gains the skeleton's section
        sk = analysis.skeleton
        low = [n.replace("_", " ") for n in sk.low_confidence_joints()]
        section = ("<h2>Skeleton</h2><p>Stature {:.2f} m ({}); joints and confidence: <a href='skeleton.csv'>"
                   "skeleton.csv</a>, joint angles: <a href='angles.csv'>angles.csv</a>{}.</p>").format(
            sk.stature, "given" if sk.stature_given else "estimated from the points",
            "; low confidence: " + ", ".join(low) if low else "")
        section += "".join(f"<p><img src='{f}'></p>" for f in written if f.endswith(".png"))
        text = open(page).read()
        cut = text.rfind("</body>")
        with open(page, "w") as fh:
            fh.write(text[:cut] + section + text[cut:] if cut >= 0 else text + section)
    return written
