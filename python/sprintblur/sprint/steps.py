"""Foot contacts found in the points: a foot on the ground stays where it landed, so the low
points (foot and lower shank) of a contact pile up at one x over the contact's duration,
while a swinging foot sweeps past at up to twice the body's speed.

The low points (z below ``LOW_Z``) are split by side (left or right of the torso's lateral
position at each point's own time): the feet alternate, so two contacts of one foot are two
steps apart (over a metre even out of the blocks) and the two feet, close together after the
start, never merge. On each side, points with enough others at the same x (within
``STILL_DX``) a few milliseconds to a quarter second apart are "still"; their density along x
peaks at every contact. A contact's stance band is the x range of its points in the middle
of its still interval (``CORE_Q``). Touchdown: moving back in time from there, the last point
of that leg outside the band (the foot still on its way in, from behind, or the shank
reaching forward before the foot lands), halfway to the next point inside it; toe-off the
same forward in time; a foot that came in from the front (the first steps out of the blocks,
swept back onto its spot with its toes unseen) is down only once a point is seen at the
band's rear. The times are the points' own (a point every few microseconds), not frames.
Position: the median x of the band's points (a fixed part of the foot and shank, so step
lengths carry no bias) and their median y. Which foot made each contact is decided over the
whole sequence: the side its points lie on where that is clear, the feet's alternation where it
is not (a runner whose feet land near the midline, hips swaying over them, leaves a contact's
points on the other side of the torso's line, or on both).

A candidate none of whose still points comes within ``FOOT_Z`` of the track, unless they span
``LONG_SPAN_S`` within the recording, is no contact (a leg late in its swing slows before it
lands; where the recording ends before its foot is down, that is all there is of it).
Candidates whose still points span less than ``MIN_SPAN_S`` (a swing foot slowing, a few stray points) are kept only where the alternation
of the feet says a contact is missing. Contacts still missing (hidden feet, too few points)
are placed between their neighbours from the step period and the body's distance covered
(``detected`` False, no contact time).
Contact and flight times are given only where both ends are pinned by points within
``EDGE_S``; elsewhere they are marked unresolved.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

LOW_Z = 0.30          # m above the track
STILL_DX = 0.10       # m
STILL_DT = (0.008, 0.25)
MIN_STILL = 2         # still neighbours for a point to count
PEAK_HALF = 0.20      # m: a contact's still points lie within this of its peak
MIN_PEAK_SEP = 0.70   # m between two contacts of one foot (two steps; ~1.1 m out of the blocks)
MIN_POINTS = 4
GAP_S = 0.06          # a time gap that splits a peak's points into separate visits
CORE_Q = (0.40, 0.70)  # quantiles of the still points' times: mid-stance (the first part
                       # can hold the landing foot slowing down just before it lands)
BAND_Q = 0.05         # the stance band: these quantiles of the core points' x
BAND_NEAR = 0.35      # m: core points within this of the peak
BEHIND_M = 0.0        # m behind the band's rear: still the stance foot
AHEAD_M = 0.05        # m beyond the band's front: the leg reaching forward, not on the ground
REAR_M = 0.03         # m: a point this close to the band's rear shows a foot that came in from
                      # the front down on its spot
REACH_M = 1.0         # m: points of the leg within this of the contact are looked at
LOOK_S = 0.25         # s before / after the core searched for the ends
SAME_LEG_Y = 0.08     # m: a point outside the band is the same leg's within this lateral offset
EDGE_S = 0.03         # both ends pinned within this for contact and flight times
MIN_SPAN_S = 0.06     # still points spanning less than this: a weak candidate
FOOT_Z = 0.06         # m: a contact's lowest still point is below this (the foot on the track)
LONG_SPAN_S = 0.12    # still points spanning this long (not cut by the recording's ends): a
                      # contact even with the foot unseen
MIN_PERIOD_S = 0.15   # no two touchdowns closer (5 steps/s is about the fastest)
LATERAL_M = 0.02      # m of a contact's lateral offset from the torso: one unit of evidence of
                      # its side (the feet land 0.02-0.12 m either side)
SAME_FOOT_COST = 2.0  # a pair of neighbouring contacts whose feet break the alternation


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


def _peaks(x, bin_m=0.02, sep=MIN_PEAK_SEP):
    lo, hi = float(x.min()) - 0.5, float(x.max()) + 0.5
    edges = np.arange(lo, hi + bin_m, bin_m)
    h, _ = np.histogram(x, edges)
    w = int(round(PEAK_HALF / bin_m))
    dens = np.convolve(h, np.ones(2 * w + 1), mode="same")
    centres = 0.5 * (edges[:-1] + edges[1:])
    # Greedy: strongest first, none within ``sep`` of a stronger one.
    order = np.argsort(-dens, kind="stable")
    taken = []
    for i in order:
        if dens[i] < MIN_POINTS:
            break
        c = centres[i]
        if all(abs(c - d) >= sep for d in taken):
            taken.append(c)
    return np.sort(np.array(taken))


def _ends(ts, xs, same_leg, t_from, t_to, band, forward):
    """The end of a stance: over the points in [t_from, t_to] (time order, away from the
    core when ``forward`` is False it runs backwards), the last point inside ``band`` before
    the first of the same leg outside it; the end is halfway between the two. Returns (time,
    pinned) or (None, False) when no point leaves the band."""
    lo, hi = band
    w = np.flatnonzero((ts >= t_from) & (ts <= t_to))
    w = w[np.argsort(ts[w])]
    if not forward:
        w = w[::-1]
    inside = (xs[w] >= lo) & (xs[w] <= hi)
    out = ~inside & same_leg[w]
    if not out.any():
        return None, False
    j = int(np.flatnonzero(out)[0])
    ins = np.flatnonzero(inside[:j])
    t_in = float(ts[w[ins[-1]]]) if len(ins) else (t_to if not forward else t_from)
    t_out = float(ts[w[j]])
    if not forward and xs[w[j]] > hi and len(ins):
        # The foot came in from the front (the first steps, the body still slow: the foot
        # swept back onto its spot). Its heel leads: the foot is down only once a point of the
        # leg is seen at the band's rear; until then the points inside may be the heel's
        # half of a foot whose toes are still ahead, unseen.
        rear = ins[xs[w[ins]] <= lo + REAR_M]
        t_in = float(ts[w[rear[-1]]]) if len(rear) else t_to
    return 0.5 * (t_in + t_out), abs(t_out - t_in) < 2 * EDGE_S


def _contact(c, xs, ys, zs, ts, still, foot, t_first, t_last):
    idx = np.flatnonzero(still & (np.abs(xs - c) < PEAK_HALF))
    if len(idx) < MIN_POINTS:
        return None
    idx = idx[np.argsort(ts[idx])]
    cut = np.flatnonzero(np.diff(ts[idx]) > GAP_S)
    g = max(np.split(idx, cut + 1), key=len)
    if len(g) < MIN_POINTS:
        return None
    # A contact shows the foot on the track. A leg late in its swing, slowing before it lands,
    # leaves still points too (a few hundredths of a second of them where the recording ends
    # before its foot is down), but none near the ground. Still points over a whole contact's
    # length, both ends inside the recording, are a contact even where the foot is hidden.
    g_t0, g_t1 = float(ts[g[0]]), float(ts[g[-1]])
    whole = g_t1 - g_t0 >= LONG_SPAN_S and g_t0 - t_first >= EDGE_S and t_last - g_t1 >= EDGE_S
    if float(np.min(zs[g])) >= FOOT_Z and not whole:
        return None
    ca, cb = (float(v) for v in np.quantile(ts[g], CORE_Q))
    core = (np.abs(xs - c) < BAND_NEAR) & (ts >= ca) & (ts <= cb)
    if core.sum() < 2:
        core = np.zeros(len(xs), bool)
        core[g] = True
    lo, hi = (float(v) for v in np.quantile(xs[core], [BAND_Q, 1.0 - BAND_Q]))
    y = float(np.median(ys[core]))
    same_leg = (np.abs(xs - c) < REACH_M) & (np.abs(ys - y) < SAME_LEG_Y)
    band = (lo - BEHIND_M, hi + AHEAD_M)
    td, td_pinned = _ends(ts, xs, same_leg, ca - LOOK_S, ca, band, forward=False)
    to, to_pinned = _ends(ts, xs, same_leg, cb, cb + LOOK_S, band, forward=True)
    if td is None:        # on the ground from the recording's start, or no approach seen
        td, td_pinned = g_t0, False
    if to is None:
        to, to_pinned = g_t1, False
    if g_t0 - t_first < EDGE_S:     # on the ground when the recording starts (the blocks)
        td, td_pinned = g_t0, False
    if t_last - g_t1 < EDGE_S:
        to_pinned = False
    return {"touchdown": td, "toe_off": max(to, td), "x": float(np.median(xs[core])), "y": y, "foot": foot,
            "n_points": int(len(g)), "span": g_t1 - g_t0, "resolved": bool(td_pinned and to_pinned),
            "detected": True}


def find_contacts(points, times, lateral_t=None, lateral_y=None, distance=None) -> list:
    """Foot contacts, in time order: dicts with touchdown, toe_off, x, y, foot, n_points,
    resolved (both ends pinned by points), detected (False: placed between its neighbours).
    ``lateral_t``, ``lateral_y``: the torso's lateral position over time (the side of each
    point); ``distance(t)``: the body's distance covered (places missing contacts)."""
    p = np.asarray(points, float)
    t = np.asarray(times, float)
    if p.ndim != 2 or p.shape[1] != 3 or len(t) != len(p):
        raise ValueError(f"points must have shape (N, 3) with N times, got {p.shape} and {len(t)} times")
    low = p[:, 2] < LOW_Z
    pl, tl = p[low], t[low]
    if len(pl) < MIN_POINTS:
        return []
    if lateral_t is not None and len(lateral_t):
        yc = np.interp(tl, np.asarray(lateral_t, float), np.asarray(lateral_y, float))
    else:
        yc = np.full(len(tl), float(np.median(pl[:, 1])))
    t_first, t_last = float(t.min()), float(t.max())
    cands = []
    for sign, foot in ((1.0, "left"), (-1.0, "right")):
        m = np.sign(pl[:, 1] - yc) == sign
        xs, ys, zs, ts = pl[m, 0], pl[m, 1] - yc[m], pl[m, 2], tl[m]
        if len(xs) < MIN_POINTS:
            continue
        still = _still_mask(xs, ts)
        if still.sum() < MIN_POINTS:
            continue
        for c in _peaks(xs[still]):
            r = _contact(c, xs, ys, zs, ts, still, foot, t_first, t_last)
            if r is not None:
                cands.append(r)
    return _fill_gaps(_sequence(cands), distance)


def _sequence(cands: list) -> list:
    """Strong candidates in time order, one foot at a time; where two contacts of one foot
    follow each other, the other foot's best weak candidate between them."""
    strong = sorted((c for c in cands if c["span"] >= MIN_SPAN_S), key=lambda c: c["touchdown"])
    weak = [c for c in cands if c["span"] < MIN_SPAN_S]
    kept, side = [], []           # side: (sum of lateral offset x points, points) of each kept one
    for c in strong:
        # No two touchdowns within the shortest step period: of the two, the one with more points
        # (one contact seen either side of the torso's line: its points on both count for its side).
        here = (c["y"] * c["n_points"], c["n_points"])
        if kept and c["touchdown"] - kept[-1]["touchdown"] < MIN_PERIOD_S:
            if c["n_points"] > kept[-1]["n_points"]:
                kept[-1] = c
            side[-1] = (side[-1][0] + here[0], side[-1][1] + here[1])
            continue
        kept.append(c)
        side.append(here)
    kept = _label_feet(kept, np.array([w / max(n, 1) for w, n in side]))
    out = []
    for c in kept:
        if out and out[-1]["foot"] == c["foot"]:
            a = out[-1]
            between = [w for w in weak if w["foot"] != c["foot"] and
                       a["touchdown"] + MIN_PERIOD_S <= w["touchdown"] <= c["touchdown"] - MIN_PERIOD_S and
                       a["x"] < w["x"] < c["x"]]
            if between:
                out.append(max(between, key=lambda w: w["n_points"]))
        out.append(c)
    # A contact cut short by the recording's end (or start): a weak candidate of the other foot
    # about one step period beyond the last (first) strong one.
    if len(out) >= 3:
        period = float(np.median(np.diff([c["touchdown"] for c in out])))
        for end, sign in ((out[-1], 1.0), (out[0], -1.0)):
            near = [w for w in weak if w["foot"] != end["foot"] and
                    0.6 * period <= sign * (w["touchdown"] - end["touchdown"]) <= 1.5 * period and
                    sign * (w["x"] - end["x"]) > 0]
            if near:
                w = max(near, key=lambda w: w["n_points"])
                out = out + [w] if sign > 0 else [w] + out
    return out


def _label_feet(contacts: list, lat) -> list:
    """Which foot made each contact (``lat``: the mean lateral offset of its points from the
    torso's line, left positive): the side of the torso its points lie on, where that is
    clear, and the alternation of the feet where it is not (a runner whose feet land near the
    midline puts a foot's points either side of the torso's line). The labels minimise, over
    the sequence (dynamic programming), a cost of LATERAL_M-scaled lateral evidence against a
    label plus SAME_FOOT_COST for each pair of neighbours that breaks the alternation the time
    between them implies (one step period: the other foot; two: the same foot, one unseen)."""
    n = len(contacts)
    if n < 2:
        return contacts
    td = np.array([c["touchdown"] for c in contacts])
    gaps = np.diff(td)
    # Cost of calling contact i left (0) or right (1).
    emit = np.stack([np.maximum(-lat, 0.0), np.maximum(lat, 0.0)], axis=1) / LATERAL_M
    same_expected = np.zeros(n - 1, bool)
    for i, g in enumerate(gaps):
        # The step period as half the stride around: a runner's left-to-right and right-to-left
        # steps can differ by half (a limp, a capture's uneven gait); their sum does not.
        near = gaps[max(0, i - 3):i + 4]
        halves = 0.5 * (near[:-1] + near[1:]) if len(near) > 1 else near
        period = float(np.median(halves[halves < 1.6 * np.median(halves)]))
        same_expected[i] = (max(int(round(g / period)) - 1, 0)) % 2 == 1
    cost = emit[0].copy()
    back = np.zeros((n, 2), np.int64)
    for i in range(1, n):
        new = np.empty(2)
        for lab in (0, 1):
            trans = [cost[prev] + SAME_FOOT_COST * ((prev == lab) != same_expected[i - 1]) for prev in (0, 1)]
            back[i, lab] = int(np.argmin(trans))
            new[lab] = min(trans) + emit[i, lab]
        cost = new
    labels = [int(np.argmin(cost))]
    for i in range(n - 1, 0, -1):
        labels.append(int(back[i, labels[-1]]))
    labels.reverse()
    return [dict(c, foot=("left", "right")[lab]) for c, lab in zip(contacts, labels)]


def _fill_gaps(contacts: list, distance=None) -> list:
    """Where the time between two contacts is about twice the neighbouring step periods (or
    one foot follows itself), a contact was not seen (occluded foot, too few points): put one
    in, marked ``detected`` False, with no contact time, at the step period of its neighbours
    and where the body's distance covered puts it between them."""
    if len(contacts) < 2:
        return contacts
    td = np.array([c["touchdown"] for c in contacts])
    periods = np.diff(td)
    out = [contacts[0]]
    for i in range(1, len(contacts)):
        a, b = contacts[i - 1], contacts[i]
        gap = periods[i - 1]
        near = np.concatenate([periods[max(0, i - 3):i - 1], periods[i:i + 2]])
        near = near[near < 1.6 * np.median(near)] if len(near) else near
        n_missing = int(round(gap / np.median(near))) - 1 if len(near) else 0
        same_foot = a["foot"] is not None and a["foot"] == b["foot"]
        if same_foot and n_missing % 2 == 0:      # one foot twice: an odd number is missing
            n_missing += 1 if n_missing == 0 or gap / np.median(near) > n_missing + 1 else -1
        elif not same_foot and n_missing % 2 == 1 and a["foot"] is not None:
            n_missing = n_missing - 1 if gap / np.median(near) < n_missing + 1 else n_missing + 1
        n_missing = max(n_missing, 0)
        for j in range(1, n_missing + 1):
            u = j / (n_missing + 1)
            tdi = float(a["touchdown"] + u * gap)
            if distance is not None:
                da, db, di = (float(distance(v)) for v in (a["touchdown"], b["touchdown"], tdi))
                u_x = (di - da) / (db - da) if db > da else u
            else:
                u_x = u
            foot = None
            if a["foot"] is not None:
                foot = a["foot"] if j % 2 == 0 else ("left" if a["foot"] == "right" else "right")
            out.append({"touchdown": tdi, "toe_off": tdi, "x": float(a["x"] + u_x * (b["x"] - a["x"])),
                        "y": float("nan"), "foot": foot, "n_points": 0, "span": 0.0, "resolved": False,
                        "detected": False})
        out.append(b)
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
