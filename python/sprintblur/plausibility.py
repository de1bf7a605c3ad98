"""Is the runner track physically possible? Checks that catch wrong units, a file without real
per-point times and an extraction that jumps between objects, before they become figures.

The limits are generous on purpose: they flag what no sprinter can do, not a fast one.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PlausibilityLimits:
    max_speed: float = 13.0        # m/s: above the fastest measured sprint peaks (~12.4 m/s)
    max_jump_speed: float = 25.0   # m/s: one frame-to-frame centroid step; beyond it the track jumped
    max_threshold: float = 0.5     # m: y_t, z_t are head motions per frame, not body sizes
    median_window: int = 5         # frames: the running median that smooths the centroid speed


def _running_median(values: np.ndarray, window: int) -> np.ndarray:
    if values.size < window:
        return np.array([np.median(values)]) if values.size else values
    view = np.lib.stride_tricks.sliding_window_view(values, window)
    return np.median(view, axis=1)


def check_track(params, frame_duration: float, r_scale: float = 1.0,
                limits: PlausibilityLimits | None = None) -> list[str]:
    """Problems with a processed sequence's per-frame parameters, each with its likely cause;
    an empty list when the track is one a sprinter can run."""
    lim = limits or PlausibilityLimits()
    problems = []
    t = np.asarray(params.t_ref, float)
    c = np.asarray(params.centroid, float)
    if t.size >= 2:
        dt = np.diff(t)
        speed = np.linalg.norm(np.diff(c, axis=0), axis=1) / dt
        if speed.size and speed.max() > lim.max_jump_speed:
            i = int(np.argmax(speed))
            problems.append(
                f"the runner's centroid jumps {speed[i] * dt[i]:.2f} m between frames {int(params.frame_index[i])} "
                f"and {int(params.frame_index[i + 1])} ({speed[i]:.1f} m/s): the extraction switched between "
                f"objects (give a lane box), or the times are wrong")
        smooth = _running_median(speed, lim.median_window)
        if smooth.size and smooth.max() > lim.max_speed:
            problems.append(
                f"the runner's centroid moves at {smooth.max():.1f} m/s (running median over "
                f"{lim.median_window} frames), faster than any sprinter ({lim.max_speed:g} m/s): times in the "
                f"wrong unit, made-up times, or not a runner")
    r_speed = np.asarray(params.r_t, float) / (r_scale * frame_duration)
    if r_speed.size and np.nanmax(r_speed) > lim.max_speed:
        problems.append(
            f"r_t reaches {np.nanmax(params.r_t):.3f} m a frame ({np.nanmax(r_speed):.1f} m/s), beyond a "
            f"sprinter's {lim.max_speed:g} m/s: the displacement curve was fitted to a track no runner makes")
    for name in ("y_t", "z_t"):
        v = np.asarray(getattr(params, name), float)
        if v.size and np.nanmax(v) > lim.max_threshold:
            problems.append(
                f"{name} reaches {np.nanmax(v):.3f} m, more than a head moves in one frame "
                f"({lim.max_threshold:g} m): the head track jumps between objects, or this is not a runner")
    return problems
