"""The report's interactive 3-D view: every frame of the runner, raw and corrected by each method,
drawn in the browser by a small viewer of our own (``report_assets/view3d.js``, canvas 2-D with
a perspective projection), so the page works from the output folder alone: no server, no
network, no WebGL driver needed.

The points travel in ``view3d_data.js`` (a script, since browsers refuse ``fetch`` of
``file://``): coordinates quantised to int16 over the run's bounding box (under a millimetre for
a 40 m run), each point's time within its frame as one byte, base64 encoded. Methods that keep
the same points of each frame (SOR and every correction after it) share one time array.
"""
from __future__ import annotations

import base64
import hashlib
import html
import json
import shutil
from pathlib import Path
from typing import Mapping

import numpy as np

from .methods import REGISTRY

DATA_FILE = "view3d_data.js"
SCRIPT_FILE = "view3d.js"
_ASSET = Path(__file__).parent / "report_assets" / SCRIPT_FILE
# Methods the view opens with (the others are a click away); any present are shown, else the first.
DEFAULT_PANELS = ("none", "proposed", "deskew")
_INT16_SPAN = 65534.0


def _b64(array: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(array).astype(array.dtype.newbyteorder("<")).tobytes()).decode()


def _frame_phase(result, k: int) -> np.ndarray:
    """Each output point's time within its frame, 0 (start) to 1 (end). The methods keep one
    output point per input point kept (``kept``); without per-point times, stream order stands in."""
    pts, kept, src = result.frames[k], result.kept[k], result.input_frames[k]
    n = len(pts)
    times = getattr(src, "times", None)
    if times is not None and len(kept) == n and n:
        t = np.asarray(times, float)[kept]
        t0, t1 = float(getattr(src, "t_start", t.min())), float(getattr(src, "t_end", t.max()))
        return np.clip((t - t0) / max(t1 - t0, 1e-12), 0.0, 1.0)
    return np.linspace(0.0, 1.0, n) if n > 1 else np.zeros(n)


def viewer_data(results: Mapping) -> dict:
    """The view's data for ``results`` (method name -> SequenceResult, frames aligned)."""
    names = list(results)
    ref = results[names[0]]
    n = ref.n_frames
    if any(r.n_frames != n for r in results.values()):
        raise ValueError("the methods' results have different numbers of frames")
    every = [np.asarray(f, float).reshape(-1, 3) for r in results.values() for f in r.frames]
    cloud = np.concatenate(every) if every else np.zeros((0, 3))
    if len(cloud):
        lo, hi = cloud.min(axis=0), cloud.max(axis=0)
    else:
        lo = hi = np.zeros(3)
    centre = 0.5 * (lo + hi)
    step = max(float((hi - lo).max()) / _INT16_SPAN, 1e-6)   # metres per unit, one for all axes
    time_sets, time_keys, methods = [], {}, []
    for name, r in results.items():
        counts = [len(f) for f in r.frames]
        xyz = np.concatenate([np.asarray(f, float).reshape(-1, 3) for f in r.frames]) if n else np.zeros((0, 3))
        q = np.clip(np.rint((xyz - centre) / step), -32767, 32767).astype(np.int16)
        phase = np.concatenate([_frame_phase(r, k) for k in range(n)]) if n else np.zeros(0)
        t8 = np.rint(phase * 255).astype(np.uint8)
        key = hashlib.sha1(np.asarray(counts, np.int64).tobytes() + t8.tobytes()).hexdigest()
        if key not in time_keys:
            time_keys[key] = len(time_sets)
            time_sets.append(_b64(t8))
        entry = REGISTRY.get(name)
        methods.append({"name": name, "title": entry.title if entry else name, "counts": counts,
                        "xyz": _b64(q), "times": time_keys[key]})
    # The camera follows the runner: the centroid of the first method's points of each frame.
    follow = [np.asarray(f, float).reshape(-1, 3).mean(axis=0).round(4).tolist() if len(f) else None
              for f in ref.frames]
    t_ref = np.asarray(ref.params.t_ref, float)
    frame_ids = np.asarray(ref.params.frame_index)
    shown = [m for m in DEFAULT_PANELS if m in results] or names[:1]
    return {"format": 1, "frame_duration": float(ref.config.frame_duration),
            "frames": [{"index": int(i), "t": round(float(t), 6)} for i, t in zip(frame_ids, t_ref)],
            "centre": centre.round(6).tolist(), "step": step, "follow": follow,
            "methods": methods, "time_sets": time_sets, "shown": shown}


def write_viewer_files(folder, results: Mapping) -> None:
    """Write the view's data and script into ``folder`` (the report being built)."""
    folder = Path(folder)
    payload = json.dumps(viewer_data(results), separators=(",", ":"))
    (folder / DATA_FILE).write_text(f"window.SPRINTBLUR_VIEW3D_DATA = {payload};\n")
    shutil.copyfile(_ASSET, folder / SCRIPT_FILE)


# Installed before any other script: errors anywhere on the page are kept where a test can read them.
ERROR_TRAP = ("<script>window.sprintblurErrors=[];"
              "window.addEventListener('error',function(e){window.sprintblurErrors.push(String(e.message))});"
              "(function(){var c=console.error;console.error=function(){"
              "window.sprintblurErrors.push(Array.prototype.join.call(arguments,' '));"
              "return c.apply(console,arguments)}})();</script>")


def viewer_section(title: str = "Interactive 3-D view") -> str:
    """The page's part that holds the view (the viewer fills ``#view3d``)."""
    return (f"<h2>{html.escape(title)}</h2>"
            "<p>Every frame of the runner, as recorded and after each method, side by side (tick the "
            "methods). Points are coloured by their time within the frame. Drag to turn, wheel to zoom, "
            "double-click to reset; the slider and play step through the frames.</p>"
            "<div id='view3d'><noscript>The 3-D view needs JavaScript.</noscript></div>"
            f"<script src='{DATA_FILE}'></script><script src='{SCRIPT_FILE}'></script>")
