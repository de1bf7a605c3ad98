"""The runner's heading: the model's limbs swing in a vertical plane, the running plane, which
turns with the runner on a bend. The points are fitted in a straightened frame, each turned
about the body's track by minus the heading at its own time, and the joints turned back."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .splines import Knots

KNOT_S = 0.25        # the heading changes slowly (a 40 m bend at 10 m/s: 14 deg a second)


@dataclass
class Heading:
    knots: Knots
    coef: np.ndarray     # (count, 4): heading (rad), then the centre of turning x, y, z

    def angle(self, t) -> np.ndarray:
        return self.knots.evaluate(self.coef[:, :1], np.atleast_1d(t))[:, 0]

    def _turn(self, p, t, sign: float):
        """Points p (n, 3) or (n, J, 3) at times t (n,) turned about the track by sign x heading."""
        p = np.asarray(p, dtype=np.float64)
        v = self.knots.evaluate(self.coef, np.atleast_1d(t))
        lead = (slice(None),) + (None,) * (p.ndim - 2)     # one heading a time, for all its points
        a, c = sign * v[lead + (0,)], v[lead + (slice(1, None),)]
        d = p - c
        ca, sa = np.cos(a), np.sin(a)
        out = d.copy()
        out[..., 0] = ca * d[..., 0] - sa * d[..., 1]
        out[..., 1] = sa * d[..., 0] + ca * d[..., 1]
        return out + c

    def straighten(self, p, t):
        """Points (n, 3) at times t into the frame where the runner heads along +x."""
        return self._turn(p, t, -1.0)

    def unstraighten(self, p, t):
        """Back to track axes: p (n, 3) or (n, J, 3) at times t (n,)."""
        return self._turn(p, t, 1.0)


def heading_of(track, t_ref, t0: float, t1: float) -> Heading:
    """The heading from the body track's horizontal velocity (a smooth fit over the run): the
    direction the body moves in, where it moves at all."""
    ts = np.linspace(t0, t1, max(int((t1 - t0) / 0.01), 4))
    k_of = np.clip(np.searchsorted(t_ref, ts) - 1, 0, len(t_ref) - 1)
    pos = np.array([track.position(k, [s])[0] for k, s in zip(k_of, ts)])
    vel = np.gradient(pos, ts, axis=0)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    ang = np.unwrap(np.arctan2(vel[:, 1], vel[:, 0]))
    w = np.clip(speed / 2.0, 0.0, 1.0) ** 2 + 1e-6    # standing still says nothing of the heading
    kn = Knots.covering(t0, t1, KNOT_S)
    coef = np.zeros((kn.count, 4))
    coef[:, :1] = kn.fit(ts, ang[:, None], smooth=1e-2, weights=w)
    coef[:, 1:] = kn.fit(ts, pos, smooth=1e-6)
    return Heading(kn, coef)
