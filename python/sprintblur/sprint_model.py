"""The sprint model, written once for every estimator (the chain's r_t curve, deskew, the sprint
analysis, the force-velocity profile, the live job):

    v(t) = v_max (1 - exp(-(t - t_start) / tau))                       for t > t_start, 0 before
    x(t) = v_max (s - tau (1 - exp(-s / tau))),  s = max(t - t_start, 0)
    a(t) = (v_max / tau) exp(-s / tau)                                 for t >= t_start

and the displacement one frame of ``frame_duration`` centred on t sees, x(t + T/2) - x(t - T/2),
with its Jacobian in (v_max, tau, t_start). ``1 - exp(-s/tau)`` is written ``-expm1(-s/tau)``,
exact near the start. The simulator keeps a formula of its own: the truth shares no code with the
estimators.
"""
from __future__ import annotations

import numpy as np


def _since(t, t_start):
    return np.maximum(np.asarray(t, dtype=np.float64) - t_start, 0.0)


def distance(t, v_max, tau, t_start):
    """Distance covered by time t."""
    s = _since(t, t_start)
    return v_max * (s - tau * (-np.expm1(-s / tau)))


def velocity(t, v_max, tau, t_start):
    return -v_max * np.expm1(-_since(t, t_start) / tau)


def acceleration(t, v_max, tau, t_start):
    u = np.asarray(t, dtype=np.float64) - t_start
    return np.where(u >= 0, (v_max / tau) * np.exp(-np.maximum(u, 0.0) / tau), 0.0)


def time_at_distance(d, v_max, tau):
    """Time after the start at which distance ``d`` is covered (Newton on a convex, increasing
    function, started beyond the root)."""
    d = np.asarray(d, dtype=float)
    u = d / v_max + tau
    u = np.maximum(u, 1e-6)
    for _ in range(60):
        f = v_max * (u + tau * np.expm1(-u / tau)) - d
        fp = -v_max * np.expm1(-u / tau)
        step = f / np.maximum(fp, 1e-12)
        u = np.maximum(u - step, 1e-9)
        if np.all(np.abs(step) < 1e-12):
            break
    return u


def frame_displacement(t, frame_duration, v_max, tau, t_start):
    """Displacement within the frame of ``frame_duration`` centred on t."""
    t = np.asarray(t, dtype=np.float64)
    half = 0.5 * frame_duration
    return distance(t + half, v_max, tau, t_start) - distance(t - half, v_max, tau, t_start)


def frame_displacement_jacobian(t, frame_duration, v_max, tau, t_start):
    """(frame_displacement, its Jacobian (N, 3) in v_max, tau, t_start): the same values as
    ``frame_displacement``, bit for bit."""
    half = 0.5 * frame_duration
    out = np.zeros(t.shape)
    jac = np.zeros(t.shape + (3,))
    for sign, tt in ((1.0, t + half), (-1.0, t - half)):
        s = np.maximum(tt - t_start, 0.0)
        e = np.exp(-s / tau)
        one = -np.expm1(-s / tau)                     # 1 - e, exact near 0
        dist = s - tau * one
        out += sign * v_max * dist
        jac[:, 0] += sign * dist
        jac[:, 1] += sign * -v_max * (one - (s / tau) * e)
        jac[:, 2] += sign * np.where(s > 0, -v_max * one, 0.0)
    return out, jac
