"""The runner's forward motion: centroid track, per-frame displacement and its fitted curve.

The paper (III-A-1, Fig. 2) takes r_t from a curve fitted to the displacement of the body
centroid between consecutive frames. Two curve forms are offered:

* ``"sprint"``: the sprint model v(t) = v_max (1 - exp(-(t - t_s) / tau)) for t > t_s, whose
  displacement over one frame of length D centred on t is x(t + D/2) - x(t - D/2) with
  x(t) = v_max (t' - tau (1 - exp(-t' / tau))), t' = max(t - t_s, 0);
* ``"polynomial"``: a least-squares polynomial in t.

The model's formulas are ``sprint_model``'s. Two fitters of the sprint curve: from a cold start
(``fit_displacement_curve``, the file path's, over the whole recording) and from the last window's
parameters (``fit_sprint_curve``, the live job's, over its moving window).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import sprint_model


def centroid_track(frames) -> np.ndarray:
    """(F, 3) centroid of every frame; NaN rows for empty frames."""
    out = np.full((len(frames), 3), np.nan)
    for k, pts in enumerate(frames):
        pts = getattr(pts, "points", pts)
        if len(pts):
            out[k] = np.asarray(pts, dtype=np.float64).mean(axis=0)
    return out


@dataclass(frozen=True)
class Displacement:
    """Displacement of the centroid from frame k to frame k + 1, stamped at the mid time."""

    t: np.ndarray       # (F-1,) (t_ref[k] + t_ref[k+1]) / 2
    step: np.ndarray    # (F-1, 3) c[k+1] - c[k]

    @property
    def x(self) -> np.ndarray:
        return np.abs(self.step[:, 0])

    @property
    def norm(self) -> np.ndarray:
        return np.linalg.norm(self.step, axis=1)

    def component(self, name: str) -> np.ndarray:
        if name == "x":
            return self.x
        if name == "3d":
            return self.norm
        raise ValueError(f"displacement component must be 'x' or '3d', got {name!r}")


def frame_displacement(centroids, t_ref) -> Displacement:
    """Inter-frame displacement of a centroid track; frames with a NaN centroid are skipped."""
    c = np.asarray(centroids, dtype=np.float64)
    t = np.asarray(t_ref, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != 3 or t.shape != (c.shape[0],):
        raise ValueError(f"need (F, 3) centroids and (F,) times, got {c.shape} and {t.shape}")
    ok = np.isfinite(c).all(axis=1)
    c, t = c[ok], t[ok]
    if c.shape[0] < 2:
        raise ValueError("the displacement needs at least two frames with points")
    return Displacement(0.5 * (t[1:] + t[:-1]), np.diff(c, axis=0))




@dataclass(frozen=True)
class DisplacementCurve:
    """A fitted curve of displacement per frame over time; call it with times."""

    form: str
    params: dict
    frame_duration: float
    rms_residual: float
    t_range: tuple = field(default=(-np.inf, np.inf))

    def __call__(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)
        if self.form == "sprint":
            p = self.params
            return sprint_model.frame_displacement(t, self.frame_duration, p["v_max"], p["tau"], p["t_start"])
        # Outside the fitted range a polynomial runs away: hold its end values instead.
        tc = np.clip(t, *self.t_range)
        return np.polynomial.Polynomial(self.params["coef"])(tc)


def fit_displacement_curve(t, displacement, form: str = "sprint", frame_duration: float = 0.05,
                           poly_degree: int = 3) -> DisplacementCurve:
    """Fit the displacement-per-frame curve of Fig. 2 to samples (t, displacement)."""
    t = np.asarray(t, dtype=np.float64)
    d = np.asarray(displacement, dtype=np.float64)
    if t.shape != d.shape or t.ndim != 1:
        raise ValueError(f"t and displacement must be 1-D of one length, got {t.shape} and {d.shape}")
    ok = np.isfinite(t) & np.isfinite(d)
    t, d = t[ok], d[ok]
    if form == "polynomial":
        if t.size < poly_degree + 1:
            raise ValueError(f"a degree-{poly_degree} polynomial needs {poly_degree + 1} samples, got {t.size}")
        poly = np.polynomial.Polynomial.fit(t, d, poly_degree).convert()
        resid = d - poly(t)
        return DisplacementCurve("polynomial", {"coef": poly.coef.tolist()}, frame_duration,
                                 float(np.sqrt(np.mean(resid ** 2))), (float(t.min()), float(t.max())))
    if form != "sprint":
        raise ValueError(f"curve form must be 'sprint' or 'polynomial', got {form!r}")
    if t.size < 3:
        raise ValueError(f"the sprint curve has 3 parameters and needs at least 3 samples, got {t.size}")

    def model(tt, v_max, tau, t_start):
        return sprint_model.frame_displacement(tt, frame_duration, v_max, tau, t_start)

    p0, lower, upper = _sprint_curve_start(t, d, frame_duration)
    params = sprint_model.fit_bounded(lambda p: model(t, *p) - d, p0, lower, upper, max_nfev=20000).x
    resid = d - model(t, *params)
    return DisplacementCurve("sprint", {"v_max": float(params[0]), "tau": float(params[1]),
                                        "t_start": float(params[2])}, frame_duration,
                             float(np.sqrt(np.mean(resid ** 2))), (float(t.min()), float(t.max())))


def _sprint_curve_start(t, d, frame_duration):
    """(start, lower, upper) of the sprint curve's (v_max, tau, t_start) on samples (t, d): from the
    top speed seen and a typical sprinter's tau (field notes: 1.0-1.4 s), the start just inside."""
    top = float(np.percentile(d, 95)) / frame_duration
    span = float(t.max() - t.min())
    lower = np.array([0.0, 0.05, float(t.min()) - max(span, 1.0)])
    upper = np.array([max(4.0 * top, 1.0), 20.0, float(t.max())])
    start = np.array([max(top, 0.1), 1.2, float(t.min()) - 0.05])
    return np.clip(start, lower + 1e-9, upper - 1e-9), lower, upper


def radius_per_frame(curve: DisplacementCurve, t_ref, r_scale: float = 1.0, r_min: float = 0.0) -> np.ndarray:
    """r_t of every frame: the fitted displacement at its reference time, scaled and floored."""
    r = r_scale * curve(np.asarray(t_ref, dtype=np.float64))
    return np.maximum(r, r_min)


def fit_sprint_curve(t, d, frame_duration, start=None) -> DisplacementCurve:
    """The sprint displacement curve of ``fit_displacement_curve`` (the same model, bounds
    and start guess), fitted with the model's analytic Jacobian and, given ``start`` (the last
    window's parameters), started from there: a window moved on by one frame converges in a few
    steps. Raises ValueError where it cannot be fitted."""
    t = np.asarray(t, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64)
    ok = np.isfinite(t) & np.isfinite(d)
    t, d = t[ok], d[ok]
    if t.size < 3:
        raise ValueError(f"the sprint curve has 3 parameters and needs at least 3 samples, got {t.size}")
    cold, lower, upper = _sprint_curve_start(t, d, frame_duration)
    last = [None, None]

    def terms(p):                      # the model and its Jacobian, computed once a point
        if last[0] is None or not np.array_equal(last[0], p):
            last[:] = [np.array(p, dtype=np.float64), sprint_model.frame_displacement_jacobian(t, frame_duration, *p)]
        return last[1]

    def interior(x):
        # v_max or tau on a bound (t_start at its lower one is a runner long under way): the
        # cost may have another minimum, the cold guess must reach the same one.
        return not (((x[:2] <= lower[:2]) | (x[:2] >= upper[:2])).any() or x[2] >= upper[2])

    try:
        x = sprint_model.fit_bounded(lambda p: terms(p)[0] - d, cold, lower, upper, jac=lambda p: terms(p)[1],
                                     max_nfev=2000, warm=start, accept=interior).x
    except ValueError:
        raise ValueError("the sprint curve did not fit the displacement samples") from None
    v, tau, ts = (float(a) for a in x)
    resid = d - sprint_model.frame_displacement_jacobian(t, frame_duration, v, tau, ts)[0]
    return DisplacementCurve("sprint", {"v_max": v, "tau": tau, "t_start": ts}, frame_duration,
                             float(np.sqrt(np.mean(resid ** 2))), (float(t.min()), float(t.max())))
