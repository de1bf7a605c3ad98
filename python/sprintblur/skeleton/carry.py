"""Deskew by the skeleton: every point carried from its own time to its frame's reference time by
the motion of the segment it lies on (its position in that segment's frame kept), so a foot
that moved a metre within the frame is put back where the foot is at the reference time."""
from __future__ import annotations

import numpy as np

from .fit import Fit, assign
from .model import F, SEGMENTS


def _turn_about_y(v, angle):
    """Vectors v (n, 3) turned by angle (n,) about +y."""
    c, s = np.cos(angle), np.sin(angle)
    out = v.copy()
    out[:, 0] = c * v[:, 0] + s * v[:, 2]
    out[:, 2] = -s * v[:, 0] + c * v[:, 2]
    return out


def carry(result: Fit, points, times, to_times, segment=None):
    """Points (n, 3) measured at ``times`` moved to ``to_times`` (n,) with their segments (by
    default the nearest segment at each point's own time; a point near none moves with the
    pelvis)."""
    q = np.asarray(points, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    u = np.asarray(to_times, dtype=np.float64)
    if len(q) == 0:
        return q.copy()
    if result.heading is not None:      # carried in the straightened frame, then turned back
        q = result.heading.straighten(q, t)
    va, vb = result.values(t), result.values(u)
    pa, pb = result.pose(t), result.pose(u)
    seg = assign(result.shape, pa, q, outlier=np.inf) if segment is None else np.asarray(segment)
    out = q + (pb.joint["pelvis"] - pa.joint["pelvis"])
    for k, name in enumerate(SEGMENTS):
        m = seg == k
        if not m.any():
            continue
        if name in ("trunk", "head"):
            origin_a, origin_b = pa.joint["pelvis"][m], pb.joint["pelvis"][m]
            turn = vb[m, F["trunk"]] - va[m, F["trunk"]]
        else:
            origin_a, origin_b = pa.seg_start[name][m], pb.seg_start[name][m]
            turn = -(vb[m, F[name]] - va[m, F[name]])
        out[m] = origin_b + _turn_about_y(q[m] - origin_a, turn)
    return out if result.heading is None else result.heading.unstraighten(out, u)

