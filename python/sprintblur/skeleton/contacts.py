"""Toe-off from the skeleton's feet: the last moment, near the toe-off the points gave, at which
the fitted toe is still on the track. The points' own detector reads the foot's last still
points, which leave before the toe does (about 35 ms early on the simulated runs); the fitted
foot turns about the toe until it lifts."""
from __future__ import annotations

import numpy as np

from .joints import Skeleton
from .model import RADIUS_KINDS

WINDOW_S = 0.06        # searched either side of the points' toe-off
CLEARANCE_M = 0.03     # the toe's surface this near the track is on it
STEP_S = 0.001
MIN_CONTACT_S = 0.02


def refine_toe_offs(skeleton: Skeleton, contacts: list) -> list:
    """The contacts (recording time, as ``sprint.steps.find_contacts`` gives them) with each
    resolved toe-off taken from the skeleton's toe where the toe is seen on the track in the
    window; ``toe_off_source`` says which ("skeleton" or "points"), ``touchdown_source`` "points"."""
    f = skeleton.fit
    t_lo = f.knots.start
    t_hi = f.knots.start + f.knots.spacing * f.knots.intervals
    radius = f.shape.radius["foot"][1] + f.shape.radius_offset[RADIUS_KINDS.index("foot")]
    out = []
    for c in contacts:
        c = dict(c, touchdown_source="points", toe_off_source="points")
        if c.get("resolved") and c.get("foot") in ("left", "right"):
            ts = np.arange(max(c["toe_off"] - WINDOW_S, t_lo), min(c["toe_off"] + WINDOW_S, t_hi), STEP_S)
            if ts.size:
                toe = f.pose(ts).seg_end[f"foot_{c['foot'][0]}"]
                on = np.flatnonzero(toe[:, 2] - radius < CLEARANCE_M)
                if on.size and on[-1] < ts.size - 1 and ts[on[-1]] >= c["touchdown"] + MIN_CONTACT_S:
                    c["toe_off"] = float(ts[on[-1]])
                    c["toe_off_source"] = "skeleton"
        out.append(c)
    return out
