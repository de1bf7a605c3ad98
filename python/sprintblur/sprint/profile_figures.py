"""The sprint profile's figures. Each is drawn only where the data give it: a figure left out is
returned with the reason, for the page's "not resolved" list, so no panel is ever empty."""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

FOOT_COLOURS = {"left": "tab:blue", "right": "tab:red", None: "0.55"}
# Per-step bars: (key in the steps table, panel label, scale to the unit shown)
STEP_METRICS = (("step_length", "step length (m)", 1.0), ("contact_time", "contact time (ms)", 1e3),
                ("flight_time", "flight time (ms)", 1e3), ("step_frequency", "step frequency (Hz)", 1.0))


@dataclass
class Figure:
    file: str
    title: str


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, folder, name):
    fig.tight_layout()
    fig.savefig(os.path.join(folder, name), dpi=110)
    _pyplot().close(fig)


def _velocity(folder, analysis, pr):
    plt = _pyplot()
    t0, v = pr["time_origin"], pr["velocity"]
    fig, ax = plt.subplots(figsize=(8, 4.2))
    tt = np.linspace(analysis.reference.t.min(), analysis.reference.t.max(), 400)
    ax.plot(np.array(v["t"]), [np.nan if x is None else x for x in v["v"]], ".", ms=4, label="measured (body reference)")
    ax.plot(tt - t0, analysis.fit.velocity(tt), "-", label=f"model: MSS {pr['mss']:.2f} m/s, tau {pr['tau']:.3f} s")
    ax.axvline(pr["t_start"], color="0.6", ls=":", label=f"onset {pr['t_start']:.3f} s")
    # Splits: the time from the onset to each distance, marked where it falls inside the recording
    # (the others are the model's extrapolation, listed in the splits table).
    t_end = float(tt[-1] - t0)
    top = float(np.nanmax(analysis.fit.velocity(tt))) * 1.02
    marked = [s for s in pr["splits"] if s["observed"] and pr["t_start"] + s["time"] <= t_end]
    for s in marked:
        ts = pr["t_start"] + s["time"]
        ax.axvline(ts, color="tab:green", lw=0.8, alpha=0.6)
        ax.text(ts, top, f"{s['distance']:g} m\n{s['time']:.2f} s", ha="center", va="bottom", fontsize=7,
                color="tab:green")
    if marked:
        ax.plot([], [], color="tab:green", lw=0.8, label="splits (time from the onset)")
        ax.set_ylim(top=top * 1.14)
    ax.set_xlabel("time since the recording's first point (s)")
    ax.set_ylabel("velocity (m/s)")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    _save(fig, folder, "velocity.png")


def _force_velocity(folder, fv):
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    vv = np.linspace(0, fv["V0"], 50)
    ax.plot(vv, fv["F0"] * (1 - vv / fv["V0"]), label=f"F0 {fv['F0']:.0f} N, V0 {fv['V0']:.2f} m/s, "
                                                      f"Pmax {fv['Pmax']:.0f} W")
    if "F0_opt" in fv:
        ax.plot(vv, fv["F0_opt"] * (1 - vv / fv["V0_opt"]), "--",
                label=f"optimal for {fv['optimal_distance']:g} m ({fv['FV_imbalance']:.0f} %)")
    ax.set_xlim(0, max(fv["V0"], fv.get("V0_opt", 0)) * 1.02)
    ax.set_ylim(0, max(fv["F0"], fv.get("F0_opt", 0)) * 1.05)
    ax.legend()
    ax.set_xlabel("velocity (m/s)")
    ax.set_ylabel("horizontal force (N)")
    _save(fig, folder, "force_velocity.png")


def _foot_legend(ax, feet, any_placed):
    from matplotlib.patches import Patch

    handles = [Patch(color=FOOT_COLOURS[f], label=f"{f or 'foot unknown'}") for f in ("left", "right", None) if f in feet]
    if any_placed:
        handles.append(Patch(facecolor="white", edgecolor="0.3", hatch="///", label="contact not seen (placed)"))
    ax.legend(handles=handles, fontsize=7, loc="upper left", ncol=len(handles))


def _step_bars(folder, steps, left_out):
    """One panel a metric with any value: a bar a step, the foot told by colour."""
    have = []
    for key, label, scale in STEP_METRICS:
        if any(s.get(key) is not None for s in steps):
            have.append((key, label, scale))
        else:
            left_out.append(f"figure: {label.split(' (')[0]} per step (no step where it is resolved)")
    if not have:
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(len(have), 1, figsize=(8, 1.9 * len(have) + 0.6), sharex=True, squeeze=False)
    number = np.array([s.get("index", i) for i, s in enumerate(steps)])   # as in steps.csv
    feet = {s["foot"] for s in steps}
    for ax, (key, label, scale) in zip(axes[:, 0], have):
        for k, s in zip(number, steps):
            if s.get(key) is None:
                continue
            seen = bool(s.get("detected", True))
            ax.bar(k, s[key] * scale, width=0.7, color=FOOT_COLOURS.get(s["foot"], "0.55") if seen else "white",
                   edgecolor=FOOT_COLOURS.get(s["foot"], "0.55"), hatch=None if seen else "///")
        ax.set_ylabel(label, fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    _foot_legend(axes[0, 0], feet, any(not s.get("detected", True) for s in steps))
    axes[0, 0].set_ylim(top=axes[0, 0].get_ylim()[1] * 1.25)   # room for the legend
    axes[-1, 0].set_xlabel("step, as in the steps table (its contact; length and frequency: to the next contact)")
    axes[-1, 0].set_xticks(number)
    _save(fig, folder, "step_metrics.png")
    return Figure("step_metrics.png", "Per step: length, contact and flight time, frequency (left and right)")


def _contacts(folder, steps):
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for foot in ("left", "right", None):
        s = [r for r in steps if r["foot"] == foot]
        if s:
            c = FOOT_COLOURS[foot]
            ax.plot([r["touchdown"] for r in s], [r["x"] for r in s], "o", color=c, mfc=c,
                    label=f"{foot or 'foot unknown'} foot")
    ax.set_xlabel("touchdown (s)")
    ax.set_ylabel("contact position x (m)")
    ax.grid(alpha=0.3)
    ax.legend()
    _save(fig, folder, "steps.png")


def _posture(folder, po):
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    def values(key):
        return np.array([np.nan if v is None else v for v in po[key]], float)

    ax.plot(po["t"], values("lean_deg"), label="trunk lean (deg)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("trunk lean (deg forward)")
    ax2 = ax.twinx()
    ax2.plot(po["t"], values("head_height"), color="tab:green", label="head height (m)")
    ax2.set_ylabel("head height (m)")
    _save(fig, folder, "posture.png")


def write_figures(folder, analysis, pr):
    """Draw the figures the profile ``pr`` (JSON-clean) gives into ``folder``; returns the figures
    drawn, in page order, and a line for each left out."""
    figures, left_out = [Figure("velocity.png", "Velocity, with the splits")], []
    _velocity(folder, analysis, pr)
    steps = pr["steps"]
    contacts = None
    if steps:
        bars = _step_bars(folder, steps, left_out)
        if bars:
            figures.append(bars)
        _contacts(folder, steps)
        contacts = Figure("steps.png", "Foot contacts: where and when")
    else:
        left_out.append("figures: per-step bars and foot contacts (no foot contact seen)")
    if pr["fv"]:
        _force_velocity(folder, pr["fv"])
        figures.append(Figure("force_velocity.png", "Force-velocity profile"))
    else:
        left_out.append("figure: force-velocity profile (needs the body mass)")
    if contacts:
        figures.append(contacts)
    po = pr["posture"]
    if po["t"] and any(v is not None for v in po["lean_deg"]):
        _posture(folder, po)
        figures.append(Figure("posture.png", "Trunk lean and head height"))
    else:
        left_out.append("figure: posture (no frame with a trunk and head seen)")
    return figures, left_out
