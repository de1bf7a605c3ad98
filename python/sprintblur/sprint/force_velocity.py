"""The horizontal force-velocity profile of a sprint (Samozino et al. 2016, the "simple
method"), from the fitted model, body mass, stature and the air.

    F_H(t) = m a(t) + k (v(t) - v_wind)^2,   k = 0.5 rho Af Cd,
    Af = 0.2025 h^0.725 m^0.425 * 0.266 (frontal area, m^2),  Cd = 0.9,
    rho = p / (R_dry T)  (dry air; p in Pa, T in K).

F_H against v over the acceleration (from the onset until 95 % of MSS, 1,000 samples
uniform in time) is fitted by a straight line: F0 its intercept, V0 where it reaches zero,
Pmax = F0 V0 / 4, S_Fv = -F0 / V0. RF = F_H / sqrt(F_H^2 + (m g)^2) (the ratio of forces);
RF max is its largest value from 0.3 s after onset, DRF the slope of RF against v over the
same samples. The optimal profile (Samozino et al. 2022) is the F0-V0 pair of the same Pmax
that covers ``distance`` fastest under the same drag; FV_imbalance = S_Fv / S_Fv_opt (100 %:
optimal, above: too much force).
"""
from __future__ import annotations

import numpy as np

from .. import sprint_model

G = 9.80665            # standard gravity (m/s^2)
R_DRY_AIR = 287.058    # specific gas constant of dry air (J/(kg K))
CD = 0.9               # drag coefficient of a sprinter
N_SAMPLES = 1000
RF_FROM_S = 0.3


def air_density(temperature_c: float = 20.0, pressure_hpa: float = 1013.25) -> float:
    if not (-50.0 <= temperature_c <= 60.0):
        raise ValueError(f"air temperature must be within -50..60 deg C, got {temperature_c}")
    if not (500.0 <= pressure_hpa <= 1100.0):
        raise ValueError(f"air pressure must be within 500..1100 hPa, got {pressure_hpa}")
    return pressure_hpa * 100.0 / (R_DRY_AIR * (temperature_c + 273.15))


def frontal_area(body_mass: float, stature: float) -> float:
    return 0.2025 * stature ** 0.725 * body_mass ** 0.425 * 0.266


def drag_coefficient_k(body_mass: float, stature: float, rho: float) -> float:
    """k of the drag force k v^2 (kg/m)."""
    return 0.5 * rho * frontal_area(body_mass, stature) * CD


def check_body(body_mass, stature) -> None:
    if body_mass is not None and not (20.0 <= body_mass <= 250.0):
        raise ValueError(f"body mass must be within 20-250 kg, got {body_mass}")
    if stature is not None and not (1.0 <= stature <= 2.5):
        raise ValueError(f"stature must be within 1.0-2.5 m, got {stature}")


def _line(v, f):
    slope, intercept = np.polyfit(v, f, 1)
    return float(slope), float(intercept)


def force_velocity(mss: float, tau: float, body_mass: float, stature: float, *, temperature_c: float = 20.0,
                   pressure_hpa: float = 1013.25, wind: float = 0.0, optimal_distance: float | None = None) -> dict:
    """The profile of a sprint with model parameters ``mss`` (m/s) and ``tau`` (s)."""
    check_body(body_mass, stature)
    if not (mss > 0 and tau > 0):
        raise ValueError("MSS and tau must be positive")
    m = float(body_mass)
    rho = air_density(temperature_c, pressure_hpa)
    af = frontal_area(m, stature)
    k = 0.5 * rho * af * CD
    t_end = -tau * np.log(0.05)
    t = np.linspace(0.0, t_end, N_SAMPLES)
    v = sprint_model.velocity(t, mss, tau, 0.0)
    a = sprint_model.acceleration(t, mss, tau, 0.0)
    f_h = m * a + k * (v - wind) ** 2
    slope, f0 = _line(v, f_h)
    v0 = -f0 / slope
    rf = f_h / np.hypot(f_h, m * G)
    late = t >= RF_FROM_S
    drf, _ = _line(v[late], rf[late])
    out = {
        "F0": f0, "F0_rel": f0 / m, "V0": v0, "Pmax": f0 * v0 / 4.0, "Pmax_rel": f0 * v0 / 4.0 / m,
        "FV_slope": slope, "FV_slope_rel": slope / m, "RF_max": float(rf[late].max()), "DRF": drf,
        "body_mass": m, "stature": float(stature), "air_density": rho, "frontal_area": af, "drag_k": k,
        "temperature_c": float(temperature_c), "pressure_hpa": float(pressure_hpa), "wind": float(wind),
    }
    if optimal_distance is not None:
        out.update(optimal_profile(out["Pmax"], m, k, optimal_distance, f0, v0, wind))
    return out


def time_to_distance(f0: float, v0: float, m: float, k: float, distance: float, wind: float = 0.0,
                     dt: float = 1e-3) -> float:
    """Time to cover ``distance`` from rest with m dv/dt = F0 (1 - v / V0) - k (v - wind)^2
    (classic fourth-order Runge-Kutta, the last step interpolated)."""
    def acc(v):
        return (f0 * (1.0 - v / v0) - k * (v - wind) ** 2) / m

    t = x = v = 0.0
    while x < distance:
        if t > 120.0:
            return float("inf")
        k1v, k1x = acc(v), v
        k2v, k2x = acc(v + 0.5 * dt * k1v), v + 0.5 * dt * k1v
        k3v, k3x = acc(v + 0.5 * dt * k2v), v + 0.5 * dt * k2v
        k4v, k4x = acc(v + dt * k3v), v + dt * k3v
        dx = dt * (k1x + 2 * k2x + 2 * k3x + k4x) / 6.0
        if x + dx >= distance:
            return t + dt * (distance - x) / dx
        x += dx
        v += dt * (k1v + 2 * k2v + 2 * k3v + k4v) / 6.0
        t += dt
    return t


def optimal_profile(pmax: float, m: float, k: float, distance: float, f0: float, v0: float,
                    wind: float = 0.0) -> dict:
    """The F0-V0 pair with F0 V0 / 4 = ``pmax`` that covers ``distance`` fastest."""
    if not (0 < distance <= 400):
        raise ValueError("the distance for the optimal profile must be within 0-400 m")

    def cost(lv):
        vv = np.exp(lv)
        return time_to_distance(4.0 * pmax / vv, vv, m, k, distance, wind)

    lo, hi = np.log(2.0), np.log(40.0)
    g = (np.sqrt(5.0) - 1) / 2
    a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    fa, fb = cost(a), cost(b)
    for _ in range(40):       # golden section on log V0
        if fa < fb:
            hi, b, fb = b, a, fa
            a = hi - g * (hi - lo)
            fa = cost(a)
        else:
            lo, a, fa = a, b, fb
            b = lo + g * (hi - lo)
            fb = cost(b)
    v_opt = float(np.exp(0.5 * (lo + hi)))
    f_opt = 4.0 * pmax / v_opt
    s_opt = -f_opt / v_opt
    s = -f0 / v0
    return {"optimal_distance": float(distance), "F0_opt": f_opt, "V0_opt": v_opt, "FV_slope_opt": s_opt,
            "FV_imbalance": 100.0 * s / s_opt, "time_actual_profile": time_to_distance(f0, v0, m, k, distance, wind),
            "time_optimal_profile": time_to_distance(f_opt, v_opt, m, k, distance, wind)}
