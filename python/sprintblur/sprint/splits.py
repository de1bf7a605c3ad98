"""Split times from the fitted sprint model: time from the onset of motion until the body
reference has covered each distance, and the times to reach a fraction of MSS."""
from __future__ import annotations

import numpy as np

from .model_fit import SprintFit, time_at_distance

DEFAULT_SPLITS = (5.0, 10.0, 20.0, 30.0, 40.0)


def parse_splits(text) -> tuple:
    """'5,10,20' or a sequence of numbers -> sorted distinct positive distances (m)."""
    if isinstance(text, str):
        try:
            vals = [float(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise ValueError(f"splits must be comma-separated distances in metres, got {text!r}") from None
    else:
        vals = [float(v) for v in text]
    if not vals:
        raise ValueError("no split distances given")
    if not all(np.isfinite(v) and 0 < v <= 400 for v in vals):
        raise ValueError(f"split distances must be within 0-400 m, got {vals}")
    return tuple(sorted(set(vals)))


def split_times(fit: SprintFit, distances, covered: float) -> list:
    """One {"distance", "time", "observed"} per distance; ``observed`` is False where the
    distance lies beyond what the recording covered (``covered``, metres from the onset),
    so the time is the model's extrapolation."""
    d = np.asarray(distances, dtype=float)
    t = time_at_distance(d, fit.mss, fit.tau)
    return [{"distance": float(di), "time": float(ti), "observed": bool(di <= covered + 1e-9)}
            for di, ti in zip(d, t)]


def time_to_fraction(fit: SprintFit, fraction: float) -> float:
    """Time after onset to reach ``fraction`` of MSS: -tau ln(1 - fraction)."""
    if not 0 < fraction < 1:
        raise ValueError("fraction must be within (0, 1)")
    return float(-fit.tau * np.log1p(-fraction))
