"""Checks of the reader options users pass by keyword (or the command line forwards), so that a bad
value is a ValueError that names the option instead of a TypeError or a silent misreading."""
from __future__ import annotations

import math
import numbers


def count(name, value, *, allow_none=True, minimum=0):
    """An integer option such as ``max_points`` or ``chunk_points`` (None passes when allowed)."""
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        if not (isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
                and float(value).is_integer()):
            raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    value = int(value)
    if value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value}")
    return value


def interval_ns(value):
    """``point_interval_ns``: None (the device's) or an integer number of ns in [0, 1 s]."""
    v = count("point_interval_ns", value)
    if v is not None and v > 1_000_000_000:
        raise ValueError(f"point_interval_ns must be at most 1e9 (1 s between points), got {v}")
    return v


def time_window(value):
    """``time_window``: None or (t0, t1) finite seconds with t0 <= t1."""
    if value is None:
        return None
    try:
        t0, t1 = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"time_window must be (t0, t1) in seconds, got {value!r}") from None
    if not (math.isfinite(t0) and math.isfinite(t1)) or t1 < t0:
        raise ValueError(f"time_window must be finite (t0, t1) with t0 <= t1, got {value!r}")
    return t0, t1
