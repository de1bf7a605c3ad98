"""The paper's figures and tables from any processed run, as PNG images and one HTML page.

* Fig. 2: displacement of the centroid per frame over time, with the fitted curve and r_t;
* Fig. 3: the head vertex's y (left axis) and z (right axis) per frame;
* Figs. 7-9: side, rear and front views of chosen frames, one row per method of the figures
  (``methods.FIGURE_METHODS``: the paper's three and deskew);
* an interactive 3-D view of every frame and method (``report_viewer``);
* Tables I-III when a recognition evaluation is given, and the parameters used.

The report is built in a temporary folder beside the target and moved into place at the end
(``io.atomic.output_folder``), so a failed or killed run never leaves half a report; an
existing report is replaced only on request, and a folder holding other files never.
"""
from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np

from .methods import FIGURE_METHODS, REGISTRY
from .report_viewer import ERROR_TRAP, viewer_section, write_viewer_files

METHOD_TITLES = {m.name: m.title for m in REGISTRY.values()}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # no screen needed
    import matplotlib.pyplot as plt

    return plt


def plot_displacement(result, path) -> None:
    """Fig. 2: inter-frame displacement of the body centroid and the fitted curve."""
    plt = _pyplot()
    disp, curve, p = result.displacement, result.curve, result.params
    comp = result.config.displacement_component
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(disp.t, disp.component(comp), "o", ms=3, label=f"centroid displacement per frame ({comp})")
    tt = np.linspace(p.t_ref.min(), p.t_ref.max(), 400)
    ax.plot(tt, curve(tt), "-", lw=2, label=f"fitted curve ({curve.form})")
    ax.plot(p.t_ref, p.r_t, ".", ms=4, color="k", label="r_t per frame")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("displacement in one frame [m]")
    ax.set_title("Distance advanced in one frame")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_head(result, path) -> None:
    """Fig. 3: lateral (y) and vertical (z) position of the head vertex, and y_t, z_t."""
    plt = _pyplot()
    p = result.params
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(p.t_ref, p.head[:, 1], "-o", ms=3, color="tab:blue", label="head y")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("y [m]", color="tab:blue")
    ax2 = ax.twinx()
    ax2.plot(p.t_ref, p.head[:, 2], "-s", ms=3, color="tab:red", label="head z")
    ax2.set_ylabel("z [m]", color="tab:red")
    ax.set_title("Lateral (y) and vertical (z) position of the runner's head")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 3))
    ax.plot(p.t_ref, p.y_t, label="y_t")
    ax.plot(p.t_ref, p.z_t, label="z_t")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("threshold [m]")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(Path(path).with_name(Path(path).stem + "_thresholds.png"), dpi=120)
    plt.close(fig)


def plot_views(frames_by_method: Mapping[str, np.ndarray], path, title: str = "",
               truth: Optional[np.ndarray] = None) -> None:
    """Figs. 7-9: side (x-z), rear (y-z seen from behind) and front (y-z seen from ahead) views."""
    plt = _pyplot()
    rows = list(frames_by_method.items()) + ([("truth", truth)] if truth is not None else [])
    fig, axes = plt.subplots(len(rows), 3, figsize=(9, 3.2 * len(rows)), squeeze=False)
    everything = np.concatenate([np.asarray(f, float) for _, f in rows if len(f)]) if rows else np.zeros((0, 3))
    def limits(values):
        return (values.min() - 0.05, values.max() + 0.05) if len(values) else (-1.0, 1.0)

    # Shared limits per column, so the methods are compared at one scale.
    zlim = limits(everything[:, 2])
    hlim = [limits(everything[:, 0]), limits(everything[:, 1]), limits(-everything[:, 1])]
    for r, (name, pts) in enumerate(rows):
        pts = np.asarray(pts, float)
        label = METHOD_TITLES.get(name, "Ground truth" if name == "truth" else name)
        views = (("side view", pts[:, 0], "x [m]"), ("rear view", pts[:, 1], "y [m]"),
                 ("front view", -pts[:, 1], "-y [m]"))
        for c, (view, horiz, xlabel) in enumerate(views):
            ax = axes[r, c]
            ax.scatter(horiz, pts[:, 2], s=1.5, c=pts[:, 0] if c else pts[:, 1], cmap="viridis")
            ax.set_xlim(*hlim[c])
            ax.set_ylim(*zlim)
            ax.set_aspect("equal")
            ax.set_xlabel(xlabel)
            ax.set_ylabel("z [m]")
            ax.set_title(f"{label}: {view} ({len(pts)} pts)", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _table_html(rows: Sequence[Mapping]) -> str:
    if not rows:
        return ""
    cols = list(rows[0].keys())
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in cols)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(r.get(c)))}</td>" for c in cols) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return "" if v is None else str(v)


def _instrument_section(tmp: Path, parts: list) -> None:
    """The forty-class instrument's measured blur curve and figures, as shipped with its weights."""
    import shutil

    weights = Path(__file__).parent / "recognition" / "weights"
    curve, measures = weights / "lidar40_blur_curve.png", weights / "lidar40_measures.json"
    if not (curve.is_file() and measures.is_file()):
        return
    shutil.copyfile(curve, tmp / "lidar40_blur_curve.png")
    m = json.loads(measures.read_text())["modelnet"]["lidar40"]
    full, single = m.get("full", {}).get("overall"), m.get("single", {}).get("overall")
    text = ("The forty-class instrument (lidar40, PointNet++ trained on single LiDAR-like views; see "
            "MODEL_CARD_lidar40.md beside its weights): test accuracy "
            + (f"{100 * full:.1f} % on full surfaces" if full is not None else "")
            + (f", {100 * single:.1f} % on single views" if single is not None else "") + ".")
    parts.insert(-1, "<h2>p(person) against speed, by the forty-class instrument</h2><p>" + html.escape(text)
                 + "</p><img src='lidar40_blur_curve.png'>")


def write_report(out_dir, results: Mapping, show_frames: Optional[Sequence[int]] = None,
                 tables: Optional[Mapping[str, Sequence[Mapping]]] = None, truth_frames: Optional[Sequence] = None,
                 notes: Sequence[str] = (), overwrite: bool = False, protect: Sequence = (),
                 sprint=None) -> Path:
    """Write the report for ``results`` (method name -> SequenceResult) into ``out_dir``.

    ``tables`` maps a title to a list of row dicts (e.g. Tables I-III); ``truth_frames``, when
    given, adds each shown frame's ground-truth surface to its views. ``protect``: paths (the
    input) that must not be inside the folder replaced. ``sprint``: a ``SprintAnalysis``, whose
    profile (``sprint/``) the report links to.
    """
    from .io.atomic import output_folder

    out_dir = Path(out_dir)
    if not results:
        raise ValueError("no results to report")
    ref = results.get("proposed") or next(iter(results.values()))
    n = ref.n_frames
    if show_frames is None:
        show_frames = sorted({n // 6, n // 2, (5 * n) // 6})
    bad = [k for k in show_frames if not 0 <= k < n]
    if bad:
        raise ValueError(f"frames {bad} out of range: the run has {n} frames")
    with output_folder(out_dir, overwrite, protect, kind="report") as tmp:
        tmp = Path(tmp)
        plot_displacement(ref, tmp / "fig2_displacement.png")
        plot_head(ref, tmp / "fig3_head.png")
        views = []
        for k in show_frames:
            name = f"views_frame_{k:03d}.png"
            chosen = {m: r.frames[k] for m, r in results.items() if m in FIGURE_METHODS} or \
                {m: r.frames[k] for m, r in results.items()}
            truth = truth_frames[k] if truth_frames is not None else None
            plot_views(chosen, tmp / name, f"frame {k} (t = {ref.params.t_ref[k]:.3f} s)", truth)
            views.append(name)
        table = ref.params.as_table()
        cols = list(table)
        lines = [",".join(cols)] + [",".join(_fmt(float(table[c][i])) for c in cols) for i in range(n)]
        (tmp / "parameters.csv").write_text("\n".join(lines) + "\n")
        meta = {"config": ref.config.to_dict(), "curve": {"form": ref.curve.form, **ref.curve.params,
                                                          "rms_residual": ref.curve.rms_residual},
                "methods": {m: {"seconds_per_frame": r.seconds_per_frame()} for m, r in results.items()}}
        (tmp / "parameters.json").write_text(json.dumps(meta, indent=2, default=float))
        write_viewer_files(tmp, results)
        parts = ["<!doctype html><html><head><meta charset='utf-8'><title>sprintblur report</title>",
                 ERROR_TRAP, "<style>body{font-family:sans-serif;max-width:1000px;margin:auto}"
                 "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:3px 8px}</style></head><body>",
                 "<h1>sprintblur report</h1>", viewer_section()]
        parts += [f"<p>{html.escape(s)}</p>" for s in notes]
        for title, rows in (tables or {}).items():
            parts.append(f"<h2>{html.escape(title)}</h2>{_table_html(rows)}")
        parts.append("<h2>Fig. 2: distance advanced in one frame</h2><img src='fig2_displacement.png'>")
        parts.append("<h2>Fig. 3: head position</h2><img src='fig3_head.png'><img src='fig3_head_thresholds.png'>")
        parts.append("<h2>Figs. 7-9: side, rear and front views</h2>")
        parts += [f"<p><img src='{v}' style='max-width:100%'></p>" for v in views]
        speed = [{"method": m, **{k: 1e3 * v for k, v in r.seconds_per_frame().items()}} for m, r in results.items()]
        parts.append("<h2>Time per frame [ms]</h2>" + _table_html(speed))
        parts.append("<h2>Parameters</h2><pre>" + html.escape(json.dumps(meta["config"], indent=2)) + "</pre>"
                     "<p>Fitted curve: " + html.escape(json.dumps(meta["curve"], default=float)) + "</p>"
                     "<p>Per-frame values: <a href='parameters.csv'>parameters.csv</a></p></body></html>")
        _instrument_section(tmp, parts)
        if sprint is not None:
            from .sprint.profile_output import write_profile_files

            (tmp / "sprint").mkdir()
            write_profile_files(tmp / "sprint", sprint)
            pr = sprint.profile
            parts.insert(-1, "<h2>Sprint analysis</h2><p>" + html.escape(
                f"MSS {pr['mss']:.2f} m/s, tau {pr['tau']:.2f} s, MAC {pr['mac']:.2f} m/s2") +
                " (<a href='sprint/index.html'>the profile</a>)</p><img src='sprint/velocity.png'>")
        (tmp / "index.html").write_text("\n".join(parts))
    return out_dir
