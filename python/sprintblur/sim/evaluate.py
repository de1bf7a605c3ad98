"""Score the paper's chain (any method) on a simulated recording against its ground truth."""
from __future__ import annotations

import numpy as np

from ..frames import Frame
from .config import FRAME_DURATION_S
from .metrics import frame_metrics, summarize

SELECTIONS = ("runner", "region")


def frames_of(rec, selection: str = "region", margin: float = 0.3):
    """Per frame: (Frame in track axes, with per-point times, FrameTruth) for the chosen input
    selection.

    ``runner``: only points on the runner; ``region``: an ideal extraction, the runner plus
    the stray/mixed returns within ``margin`` of it (see ``Recording.runner_region_mask``).
    """
    if selection not in SELECTIONS:
        raise ValueError(f"selection must be one of {SELECTIONS}, got {selection!r}")
    mask = rec.labels == 0 if selection == "runner" else rec.runner_region_mask(margin)
    out = []
    for k in range(rec.n_frames):
        p, t = rec.frame_points(k, mask=mask)
        half = 0.5 * FRAME_DURATION_S
        t_ref = float(rec.t_ref[k])
        frame = Frame(k, t_ref - half, t_ref + half, p, np.asarray(t, dtype=np.float64),
                      np.flatnonzero(rec.frame_mask(k) & mask))
        out.append((frame, rec.frame_truth(k, mask=mask)))
    return out


def evaluate(rec, method: str = "proposed", selection: str = "region", config=None, frames=None) -> dict:
    """Run ``sprintblur.pipeline.process_frames`` with ``method`` on the recording's frames and
    compare every output frame with the truth. Returns per-frame metrics, their means over
    the run and its halves, and the chain's per-frame parameters."""
    from ..pipeline import process_frames

    frames = frames if frames is not None else frames_of(rec, selection)
    pts = [p for p, _ in frames]
    res = process_frames(pts, rec.t_ref[: len(pts)], method=method, config=config)
    by_id = {int(i): j for j, i in enumerate(res.params.frame_index)}
    per_frame = []
    for k, (p, truth) in enumerate(frames):
        j = by_id.get(k)
        if j is None:
            continue
        m = frame_metrics(res.frames[j], truth, index=res.kept[j])
        m["frame"] = k
        m["n_non_runner"] = int(np.sum(~np.all(np.isfinite(truth.truth[res.kept[j]]), axis=1)))
        per_frame.append(m)
    return {"method": method, "selection": selection, "per_frame": per_frame, "summary": summarize(per_frame),
            "params": res.params.as_table(), "seconds_per_frame": res.seconds_per_frame()}
