"""Foot contacts found in the points: a foot on the ground stays where it landed, so the low
points (feet and lower shanks) of a contact pile up at one x over the contact's duration,
while a swinging foot sweeps past at up to twice the body's speed.

Low points (z below ``LOW_Z``) with enough others at the same x (within ``STILL_DX``) a few
milliseconds to a quarter second apart are "still"; their density along x peaks at every
contact. Each peak's still points, split at time gaps, give the contact: touchdown and
toe-off (first and last point time), position (the lowest points' median x, y), and the foot
(left when y is left of the torso's lateral position at that time). Contact and flight times
are given only where the contact has enough points in its first and last ``EDGE_S`` to pin
its ends; elsewhere they are marked unresolved.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

LOW_Z = 0.30          # m above the track
STILL_DX = 0.10       # m
STILL_DT = (0.008, 0.25)
MIN_STILL = 2         # still neighbours for a point to count
PEAK_HALF = 0.20      # m: a contact's points lie within this of its peak
MIN_PEAK_SEP = 0.40   # m between contacts (the first steps out of the blocks are ~0.5 m)
MIN_POINTS = 4
SOLE_Z = 0.08         # m: points this low are on a foot that touches the track
GAP_S = 0.06          # a time gap that splits a peak's points into separate visits
EDGE_S = 0.03         # resolution needed at both ends for contact and flight times
MAX_CONTACT_S = 0.35
MIN_PERIOD_S = 0.15   # no two touchdowns closer (5 steps/s is about the fastest)


def _still_mask(x, t):
    n = len(x)
    if n == 0:
        return np.zeros(0, bool)
    xy = np.column_stack([x / STILL_DX, t / STILL_DT[1]])
    tree = cKDTree(xy)
    pairs = tree.query_pairs(1.0, output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros(n, bool)
    dt = np.abs(t[pairs[:, 0]] - t[pairs[:, 1]])
    dx = np.abs(x[pairs[:, 0]] - x[pairs[:, 1]])
    ok = (dt >= STILL_DT[0]) & (dx <= STILL_DX)
    cnt = np.bincount(pairs[ok, 0], minlength=n) + np.bincount(pairs[ok, 1], minlength=n)
    return cnt >= MIN_STILL


def _peaks(x, bin_m=0.02):
    lo, hi = float(x.min()) - 0.5, float(x.max()) + 0.5
    edges = np.arange(lo, hi + bin_m, bin_m)
    h, _ = np.histogram(x, edges)
    w = int(round(PEAK_HALF / bin_m))
    dens = np.convolve(h, np.ones(2 * w + 1), mode="same")
    centres = 0.5 * (edges[:-1] + edges[1:])
    # Greedy: strongest first, none within MIN_PEAK_SEP of a stronger one.
    order = np.argsort(-dens, kind="stable")
    taken = []
    for i in order:
        if dens[i] < MIN_POINTS:
            break
        c = centres[i]
        if all(abs(c - d) >= MIN_PEAK_SEP for d in taken):
            taken.append(c)
    return np.sort(np.array(taken))


def find_contacts(points, times, lateral_t=None, lateral_y=None) -> list:
    """Foot contacts, in time order: dicts with touchdown, toe_off, x, y, foot, n_points,
    resolved (both ends pinned by points)."""
    p = np.asarray(points, float)
    t = np.asarray(times, float)
    low = p[:, 2] < LOW_Z
    pl, tl = p[low], t[low]
    if len(pl) < MIN_POINTS:
        return []
    still = _still_mask(pl[:, 0], tl)
    ps, ts = pl[still], tl[still]
    if len(ps) < MIN_POINTS:
        return []
    out = []
    for c in _peaks(ps[:, 0]):
        m = np.abs(ps[:, 0] - c) < PEAK_HALF
        idx = np.flatnonzero(m)
        idx = idx[np.argsort(ts[idx])]
        if len(idx) < MIN_POINTS:
            continue
        cut = np.flatnonzero(np.diff(ts[idx]) > GAP_S)
        groups = np.split(idx, cut + 1)
        g = max(groups, key=len)
        if len(g) < MIN_POINTS:
            continue
        # The ends: the first and last sole-level point (a foot above the track before
        # touchdown or after toe-off can hover near the same x).
        sole_t = ts[g][ps[g, 2] < SOLE_Z]
        if len(sole_t) < 2:
            continue
        td, to = float(sole_t.min()), float(sole_t.max())
        if to - td > MAX_CONTACT_S:
            continue
        # Position: the points nearest the ground (the sole), else all of the contact's.
        z = ps[g, 2]
        sole = g[z <= np.percentile(z, 40)] if len(g) >= 6 else g
        x, y = float(np.median(ps[sole, 0])), float(np.median(ps[g, 1]))
        foot = None
        if lateral_t is not None and len(lateral_t):
            yc = float(np.interp(0.5 * (td + to), lateral_t, lateral_y))
            foot = "left" if y > yc else "right"
        # The contact's ends are pinned when points fall within EDGE_S of each end.
        tt = np.sort(ts[g])
        resolved = bool(len(tt) >= 6 and (tt[1] - tt[0]) < EDGE_S and (tt[-1] - tt[-2]) < EDGE_S)
        out.append({"touchdown": td, "toe_off": to, "x": x, "y": y, "foot": foot, "n_points": int(len(g)),
                    "resolved": resolved})
    out.sort(key=lambda c: c["touchdown"])
    return _fill_gaps(_one_foot_at_a_time(out))


def _one_foot_at_a_time(contacts: list) -> list:
    """Of two contacts closer in time than a step can be, keep the one with more points."""
    kept = []
    for c in contacts:
        if kept and c["touchdown"] - kept[-1]["touchdown"] < MIN_PERIOD_S:
            if c["n_points"] > kept[-1]["n_points"]:
                kept[-1] = c
            continue
        kept.append(c)
    return kept


def _fill_gaps(contacts: list) -> list:
    """Where the time between two contacts is about twice the neighbouring step periods, a
    contact was not seen (occluded foot, too few points): put one in the middle, marked
    ``detected`` False, with no contact time."""
    for c in contacts:
        c.setdefault("detected", True)
    if len(contacts) < 4:
        return contacts
    out = [contacts[0]]
    td = np.array([c["touchdown"] for c in contacts])
    periods = np.diff(td)
    for i in range(1, len(contacts)):
        near = np.concatenate([periods[max(0, i - 3):i - 1], periods[i:i + 2]])
        gap = periods[i - 1]
        if len(near) and gap > 1.6 * np.median(near):
            n_missing = int(round(gap / np.median(near))) - 1
            a, b = contacts[i - 1], contacts[i]
            for j in range(1, n_missing + 1):
                u = j / (n_missing + 1)
                foot = None
                if a["foot"] is not None:
                    foot = a["foot"] if j % 2 == 0 else ("left" if a["foot"] == "right" else "right")
                tdi = a["touchdown"] + u * gap
                out.append({"touchdown": tdi, "toe_off": tdi, "x": a["x"] + u * (b["x"] - a["x"]),
                            "y": float("nan"), "foot": foot, "n_points": 0, "resolved": False, "detected": False})
        out.append(contacts[i])
    return out


def step_table(contacts: list) -> list:
    """Per step (one contact to the next): length (m), frequency (Hz), contact and flight
    time (s, None where the contact's ends are not resolved)."""
    rows = []
    for i, c in enumerate(contacts):
        row = dict(c)
        row["index"] = i
        nxt = contacts[i + 1] if i + 1 < len(contacts) else None
        row["contact_time"] = c["toe_off"] - c["touchdown"] if c["resolved"] else None
        if nxt is not None:
            period = nxt["touchdown"] - c["touchdown"]
            row["step_length"] = nxt["x"] - c["x"]
            row["step_frequency"] = 1.0 / period if period > 0 else None
            row["flight_time"] = (nxt["touchdown"] - c["toe_off"]) if (c["resolved"] and nxt["resolved"]) else None
        else:
            row["step_length"] = row["step_frequency"] = row["flight_time"] = None
        rows.append(row)
    return rows


def summarise_steps(rows: list, t_split: float) -> dict:
    """Mean step length and frequency over the run and per half (steps starting before or
    after ``t_split``); frequency as the inverse of the mean step period."""
    def summary(sel):
        sel = [r for r in sel if r["step_length"] is not None and r["step_frequency"] is not None]
        if not sel:
            return {"n_steps": 0, "step_length": None, "step_frequency": None}
        period = np.mean([1.0 / r["step_frequency"] for r in sel])
        return {"n_steps": len(sel), "step_length": float(np.mean([r["step_length"] for r in sel])),
                "step_frequency": float(1.0 / period)}

    return {"all": summary(rows), "first_half": summary([r for r in rows if r["touchdown"] < t_split]),
            "second_half": summary([r for r in rows if r["touchdown"] >= t_split])}
