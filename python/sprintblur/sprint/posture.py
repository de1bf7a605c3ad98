"""Trunk lean and head height over time.

Per frame, every point is first carried to the frame's middle along x by the body's fitted
motion (x_i - (X(t_i) - X(t_mid)), an object-level motion compensation by per-point time),
so the lean is not tilted by the blur. Lean: the angle from vertical of a straight line
x = a + b z through the trunk points (55-85 % of the runner's height); head height: the 99th
percentile of z.
"""
from __future__ import annotations

import numpy as np

from .body_reference import FRAME_S, frame_index
from .model_fit import SprintFit

TRUNK_BAND = (0.55, 0.85)


def posture(points, times, fit: SprintFit, frame_s: float = FRAME_S) -> dict:
    p = np.asarray(points, float)
    t = np.asarray(times, float)
    k, t_first = frame_index(t, frame_s)
    n = int(k.max()) + 1
    order = np.argsort(k, kind="stable")
    bounds = np.searchsorted(k[order], np.arange(n + 1))
    ft, lean, head = [], [], []
    for f in range(n):
        idx = order[bounds[f]:bounds[f + 1]]
        if len(idx) < 20:
            continue
        tm = t_first + (f + 0.5) * frame_s
        x = p[idx, 0] - (fit.position(t[idx]) - fit.position(tm))
        z = p[idx, 2]
        top = float(np.percentile(z, 99))
        if top < 0.8:
            continue
        m = (z > TRUNK_BAND[0] * top) & (z < TRUNK_BAND[1] * top)
        yc = np.median(p[idx[m], 1]) if m.any() else 0.0
        m &= np.abs(p[idx, 1] - yc) < 0.2
        if m.sum() < 10:
            continue
        # The back seen from behind: its rearmost points per height slice give the line.
        zs, xs = z[m], x[m]
        edges = np.linspace(zs.min(), zs.max(), 7)
        zc, xc = [], []
        for a, b in zip(edges[:-1], edges[1:]):
            s = (zs >= a) & (zs <= b)
            if s.sum() >= 3:
                zc.append(float(np.median(zs[s])))
                xc.append(float(np.percentile(xs[s], 20)))
        if len(zc) < 3:
            continue
        slope = np.polyfit(zc, xc, 1)[0]
        ft.append(tm)
        lean.append(float(np.degrees(np.arctan(slope))))
        head.append(top)
    return {"t": np.array(ft), "lean_deg": np.array(lean), "head_height": np.array(head)}
