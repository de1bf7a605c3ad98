"""The runner's points (track axes) and their times from any source the analyses take: a
recording path, a ``PointRecording``, a simulated ``Recording``, or points with times."""
from __future__ import annotations

import numpy as np


def runner_points(source, times, mounting, track_axes, extract, lane_box):
    """(points in track axes, times, notes) of the runner from any accepted source."""
    notes = []
    if times is not None:
        p = np.asarray(source, dtype=float)
        t = np.asarray(times, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"points must have shape (N, 3), got {p.shape}")
        if len(t) != len(p):
            raise ValueError(f"{len(p)} points but {len(t)} times")
        if not extract:
            return p, t, notes
    else:
        from .mounting import recording_to_track

        rec = source
        if isinstance(source, (str, bytes)) or hasattr(source, "__fspath__"):
            from .io.read import read

            rec = read(source)
        if hasattr(rec, "points_track") and hasattr(rec, "labels"):   # a simulated recording
            p, t = rec.points_track(), rec.times
        else:
            if not hasattr(rec, "points") or not hasattr(rec, "times"):
                raise ValueError(f"cannot analyse a {type(source).__name__}: give a path, a PointRecording, "
                                 f"or points and times")
            if len(rec.points) == 0:
                raise ValueError("the recording holds no points")
            p, t, _ = recording_to_track(rec, mounting, sensor_axes=not track_axes)
        if not extract:
            return np.asarray(p, float), np.asarray(t, float), notes
    from .extraction import ExtractionConfig, extract_runner

    cfg = ExtractionConfig(lane_box=lane_box) if lane_box is not None else None
    found = extract_runner(p, t, cfg)
    if int(found.mask.sum()) == 0:
        raise ValueError("no runner found in the recording: check the mounting pose and the lane box")
    notes.append(f"runner found in {int(np.isfinite(found.centroids[:, 0]).sum())} of {len(found.frames)} frames")
    return p[found.mask], t[found.mask], notes
