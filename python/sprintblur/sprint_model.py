"""The sprint model, written once for every estimator (the chain's r_t curve, deskew, the sprint
analysis, the force-velocity profile, the live job):

    v(t) = v_max (1 - exp(-(t - t_start) / tau))                       for t > t_start, 0 before
    x(t) = v_max (s - tau (1 - exp(-s / tau))),  s = max(t - t_start, 0)
    a(t) = (v_max / tau) exp(-s / tau)                                 for t >= t_start

and the displacement one frame of ``frame_duration`` centred on t sees, x(t + T/2) - x(t - T/2),
with its Jacobian in (v_max, tau, t_start), and ``fit_bounded``, the one fitter every estimator
fits its parameters with. ``1 - exp(-s/tau)`` is written ``-expm1(-s/tau)``, exact near the start. The simulator keeps a formula of its own: the truth shares no code with the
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


def fit_bounded(fun, start, lower, upper, *, jac=None, loss: str = "linear", f_scale: float = 1.0,
                x_scale=None, max_nfev=None, tol: float = 1e-8, warm=None, accept=None, check: bool = True):
    """The one fitter of the model's parameters, for every estimator: bounded least squares of the
    residuals ``fun(p)`` (SciPy's trust-region reflective method; ``jac``: the residuals'
    Jacobian, else by finite differences; ``loss``: "linear" or a robust one such as "soft_l1"
    with ``f_scale``; ``tol``: its ftol, xtol and gtol).

    ``warm``: a start near the solution (the last window's parameters): a bounded
    Levenberg-Marquardt from there first, with ``jac``, which a moving window needs a few steps
    of. A warm solution that fails ``accept(x)`` (say, on a bound, where the cost may have
    another minimum) stands only where the same steps from ``start`` reach it too. Returns an
    object with ``x`` (and, from the cold fit, SciPy's ``cost``, ``jac``, ``success``); a cold
    fit that does not converge raises ValueError where ``check``."""
    lower, upper = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    if warm is not None:
        if jac is None or loss != "linear":
            raise ValueError("a warm start needs the Jacobian and the linear loss")

        def both(p):
            return fun(p), jac(p)

        x = _refine(both, np.clip(np.asarray(warm, float), lower, upper), lower, upper)
        if x is not None and accept is not None and not accept(x):
            y = _refine(both, np.clip(np.asarray(start, float), lower, upper), lower, upper)
            if y is None or np.abs(y - x).max() > 1e-6 * (1 + np.abs(x).max()):
                x = None
        if x is not None:
            return _Solution(x)
    from scipy.optimize import least_squares  # here: SciPy's optimiser costs ~1 s to import

    extra = {} if x_scale is None else {"x_scale": x_scale}
    res = least_squares(fun, np.atleast_1d(start), jac="2-point" if jac is None else jac, bounds=(lower, upper),
                        method="trf", loss=loss, f_scale=f_scale, max_nfev=max_nfev, ftol=tol, xtol=tol, gtol=tol,
                        **extra)
    if check and not res.success:
        raise ValueError(f"the sprint model did not fit: {res.message}")
    return res


class _Solution:
    def __init__(self, x):
        self.x = x


def _refine(both, p, lower, upper, max_iter=60):
    """Levenberg-Marquardt steps kept inside the bounds, from ``p``; None where it does not settle.
    ``both(p)``: (residuals, Jacobian)."""
    r, jac = both(p)
    cost, lam = float(r @ r), 1e-3
    n = p.size
    for _ in range(max_iter):
        a, g = jac.T @ jac, jac.T @ r
        while True:
            # A parameter on a bound that the gradient pushes outwards stays there (active set).
            free = ~(((p <= lower) & (g > 0)) | ((p >= upper) & (g < 0)))
            step = np.zeros(n)
            af = a[np.ix_(free, free)]
            try:
                step[free] = np.linalg.solve(af + lam * np.diag(np.diag(af) + 1e-12), -g[free])
            except np.linalg.LinAlgError:
                return None
            pn = np.clip(p + step, lower, upper)
            rn, jn = both(pn)
            cn = float(rn @ rn)
            if np.isfinite(cn) and cn <= cost:
                break
            lam *= 10.0
            if lam > 1e10:                   # no step lowers the cost: a minimum
                return p
        # least_squares' default tolerances (ftol, xtol 1e-8)
        done = cost - cn < 1e-8 * cost or np.linalg.norm(pn - p) < 1e-8 * (1e-8 + np.linalg.norm(p))
        p, r, jac, cost, lam = pn, rn, jn, cn, max(lam * 0.3, 1e-12)
        if done:
            return p
    return None
