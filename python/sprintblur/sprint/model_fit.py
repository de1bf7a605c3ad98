"""The mono-exponential sprint model fitted to a position track.

    x(t) = x0                                               for t <= t0
    x(t) = x0 + MSS ((t - t0) + tau exp(-(t - t0) / tau) - tau)   for t > t0

so v(t) = MSS (1 - exp(-(t - t0) / tau)) and a(t) = (MSS / tau) exp(-(t - t0) / tau);
MAC = MSS / tau. The fit is a robust (soft-L1) least-squares fit of all (t, x) samples;
confidence intervals come from the Jacobian at the solution.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from .. import sprint_model

# Two-sided 95 % normal quantile.
_Z95 = 1.959963984540054


# The model in this module's parameters (x0, t0 = onset, MSS, tau), by ``sprint_model``.
def position(t, x0, t0, mss, tau):
    return x0 + sprint_model.distance(t, mss, tau, t0)


def velocity(t, t0, mss, tau):
    return sprint_model.velocity(t, mss, tau, t0)


def acceleration(t, t0, mss, tau):
    return sprint_model.acceleration(t, mss, tau, t0)


def time_at_distance(d, mss, tau):
    """Time after onset at which the model has covered distance ``d``."""
    return sprint_model.time_at_distance(d, mss, tau)


@dataclass
class SprintFit:
    x0: float
    t0: float             # onset of motion (recording seconds)
    mss: float            # maximal sprinting speed (m/s)
    tau: float            # time constant (s)
    rmse: float           # residual, metres (robust fit; all samples)
    ci95: dict            # parameter -> (low, high)
    n_samples: int
    t_first: float        # time span of the samples
    t_last: float

    @property
    def mac(self) -> float:
        return self.mss / self.tau

    @property
    def pmax_rel(self) -> float:
        """Maximal relative power of the model, MSS * MAC / 4 (W/kg, without air drag)."""
        return self.mss * self.mac / 4.0

    def position(self, t):
        return position(t, self.x0, self.t0, self.mss, self.tau)

    def velocity(self, t):
        return velocity(t, self.t0, self.mss, self.tau)

    def acceleration(self, t):
        return acceleration(t, self.t0, self.mss, self.tau)

    def as_dict(self) -> dict:
        return {"x0": self.x0, "t0": self.t0, "mss": self.mss, "tau": self.tau, "mac": self.mac,
                "pmax_rel": self.pmax_rel, "rmse": self.rmse, "n_samples": self.n_samples,
                "ci95": {k: list(v) for k, v in self.ci95.items()}}


def fit_sprint(t, x, f_scale: float = 0.05) -> SprintFit:
    """Fit the model to samples (t, x); ``f_scale`` (m) is where the robust loss turns linear."""
    t = np.asarray(t, dtype=float).ravel()
    x = np.asarray(x, dtype=float).ravel()
    if t.shape != x.shape:
        raise ValueError(f"times and positions differ in length ({t.size} and {x.size})")
    ok = np.isfinite(t) & np.isfinite(x)
    t, x = t[ok], x[ok]
    if t.size < 20:
        raise ValueError(f"too few body-reference samples to fit the sprint model ({t.size}, need 20)")
    span = float(t.max() - t.min())
    if span < 1.0:
        raise ValueError(f"the body reference spans {span:.2f} s; the sprint model needs at least 1 s of running")
    travelled = float(np.percentile(x, 98) - np.percentile(x, 2))
    if travelled < 2.0:
        raise ValueError(f"the runner covers only {travelled:.2f} m in {span:.2f} s: no sprint in the recording "
                         f"(a standing or walking person?)")
    # Start: the onset where the track leaves its start, MSS from the late slope.
    order = np.argsort(t)
    t, x = t[order], x[order]
    late = t > t.max() - 0.3 * span
    slope = np.polyfit(t[late], x[late], 1)[0]
    if not slope > 1.0:
        raise ValueError(f"the runner is not moving forward at the end of the recording ({slope:.2f} m/s): "
                         f"no sprint to fit")
    x_start = float(np.median(x[: max(10, x.size // 50)]))
    moving = np.flatnonzero(x > x_start + 0.15)
    t0_guess = float(t[moving[0]]) - 0.25 if moving.size else float(t[0])
    best = None
    for tau0 in (0.8, 1.2, 1.8):
        p0 = np.array([x_start, t0_guess, slope * 1.02, tau0])
        r = sprint_model.fit_bounded(lambda p: position(t, *p) - x, p0, [-np.inf, t[0] - 5.0, 0.5, 0.05],
                                     [np.inf, t[-1], 20.0, 10.0], loss="soft_l1", f_scale=f_scale,
                                     x_scale=[1.0, 0.1, 1.0, 0.1], check=False)
        if best is None or r.cost < best.cost:
            best = r
    p = best.x
    res = position(t, *p) - x
    dof = max(t.size - 4, 1)
    # Covariance of the robust fit: residual scale from the MAD, Jacobian at the solution.
    scale = 1.4826 * float(np.median(np.abs(res - np.median(res))))
    J = best.jac
    try:
        cov = np.linalg.inv(J.T @ J) * scale ** 2 * t.size / dof
        se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        se = np.full(4, np.nan)
    names = ("x0", "t0", "mss", "tau")
    ci = {n: (float(v - _Z95 * s), float(v + _Z95 * s)) for n, v, s in zip(names, p, se)}
    return SprintFit(x0=float(p[0]), t0=float(p[1]), mss=float(p[2]), tau=float(p[3]),
                     rmse=float(np.sqrt(np.mean(res ** 2))), ci95=ci, n_samples=int(t.size),
                     t_first=float(t[0]), t_last=float(t[-1]))
