"""Touchdown and toe-off from the skeleton's feet.

A foot on the track stands still while the body runs on; a swinging foot moves at up to twice
the body's speed. The fitted foot's forward speed, relative to the body's, dips through each
stance, and the moments it crosses a share of the body's speed on either side of the dip are
the contact's ends. The splines cannot stop a foot dead, so the fitted foot slows before it
lands and speeds up before it lifts: each end is read where its own part of the foot has gone
furthest from the sprint's stance (touchdown: the middle of the foot, slowed to
``TOUCHDOWN_SHARE`` of the body's speed; toe-off: the toes, at ``TOE_OFF_SHARE``). The shares
were chosen on the default simulated run and checked on the others (statures, speeds, motion
capture; ``docs/skeleton.md``).

The points' detector (``sprint.steps``) finds the contacts and which foot made each; the feet
only move their ends. The skeleton's touchdown replaces the points' one only where the two
agree within ``AGREE_S``: out of the blocks, with the body still slow, the fitted foot slows
long before it lands and the points' touchdown, from the foot seen arriving, is the better one.
"""
from __future__ import annotations

import numpy as np

from .joints import Skeleton
from .model import F

TOUCHDOWN_SHARE = 0.4   # of the body's forward speed: the middle of the foot slower than this is down
TOE_OFF_SHARE = 0.5     # the toes faster than this have left
AGREE_S = 0.02          # the skeleton's touchdown within this of the points' one: taken
SEARCH_S = 0.15         # searched before the points' touchdown and after their toe-off
STEP_S = 0.001
MIN_CONTACT_S = 0.02


def contact_ends(fitted, foot: str, touchdown: float, toe_off: float):
    """(touchdown, toe-off) of one contact of ``foot`` ("left" / "right") from the fitted
    feet, searched around the points' (touchdown, toe-off) (recording seconds); None for an end
    the feet do not show (the stance runs past what was fitted, or the foot never slows)."""
    ts = np.arange(max(touchdown - SEARCH_S, fitted.knots.start), min(toe_off + SEARCH_S, fitted.knots.end), STEP_S)
    stance = np.flatnonzero((ts >= touchdown) & (ts <= toe_off))
    if ts.size < 3 or stance.size == 0:
        return None, None
    ps = fitted.pose(ts)
    tag = foot[0]
    ankle, toe = ps.seg_start[f"foot_{tag}"][:, 0], ps.seg_end[f"foot_{tag}"][:, 0]
    body = fitted.values(ts, derivative=True)[:, F["pelvis_x"]]
    mid_v = np.gradient(0.5 * (ankle + toe), ts)
    toe_v = np.gradient(toe, ts)
    k = int(stance[np.argmin(mid_v[stance])])
    td = to = None
    down = mid_v < TOUCHDOWN_SHARE * body
    if down[k]:
        before = np.flatnonzero(~down[:k])
        if before.size:                 # the foot was seen moving before it landed
            td = float(ts[before[-1] + 1])
    lifted = toe_v > TOE_OFF_SHARE * body
    after = np.flatnonzero(lifted[k:])
    if after.size and not lifted[k]:
        to = float(ts[k + after[0]])
    return td, to


def refine_contacts(skeleton: Skeleton, contacts: list) -> list:
    """The contacts (recording time, as ``sprint.steps.find_contacts`` gives them) with their
    ends taken from the skeleton's feet where the feet show them: each toe-off the feet give,
    each touchdown that agrees with the points' within ``AGREE_S``. ``touchdown_source`` and
    ``toe_off_source`` say which ("skeleton" or "points")."""
    f = skeleton.fit
    out = []
    for c in contacts:
        c = dict(c, touchdown_source="points", toe_off_source="points")
        if c.get("detected", True) and c.get("foot") in ("left", "right"):
            td, to = contact_ends(f, c["foot"], c["touchdown"], c["toe_off"])
            if td is not None and abs(td - c["touchdown"]) <= AGREE_S:
                c["touchdown"], c["touchdown_source"] = td, "skeleton"
            if to is not None and to >= c["touchdown"] + MIN_CONTACT_S:
                c["toe_off"], c["toe_off_source"] = to, "skeleton"
        out.append(c)
    return out
