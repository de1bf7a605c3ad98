"""``analyze_sprint``: from a recording (or the runner's points and times) to the figures a
coach reads: onset, the sprint model, velocity, splits, the force-velocity profile, steps,
trunk lean and head height. Figures the data cannot give are listed in ``unresolved``."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..runner_points import runner_points
from .body_reference import FRAME_S, BodyReference, body_reference, local_velocity
from .force_velocity import check_body, force_velocity
from .model_fit import SprintFit, fit_sprint
from .posture import posture
from .splits import DEFAULT_SPLITS, parse_splits, split_times, time_to_fraction
from .steps import find_contacts, step_table, summarise_steps

MIN_DURATION_S = 1.5


@dataclass
class SprintAnalysis:
    fit: SprintFit
    reference: BodyReference
    profile: dict                       # what profile.json holds
    velocity_t: np.ndarray
    velocity: np.ndarray                # measured (local line fits of the body reference)
    velocity_model: np.ndarray
    posture: dict
    notes: list = field(default_factory=list)
    skeleton: object = None             # skeleton.Skeleton where asked for


def analyze_sprint(source, times=None, *, body_mass=None, stature=None, splits=DEFAULT_SPLITS,
                   temperature=20.0, pressure=1013.25, wind=0.0, mounting=None, track_axes=False,
                   extract=None, lane_box=None, skeleton: bool = False) -> SprintAnalysis:
    """Analyse a sprint.

    ``source``: a recording path, a ``PointRecording`` (sensor axes unless ``track_axes``),
    a simulated ``Recording``, or the runner's points (N, 3) in track axes with ``times``
    (s). Points with times are taken as the runner's own unless ``extract=True``; a
    recording is searched for the runner unless ``extract=False``. ``body_mass`` (kg) gives
    the force-velocity profile, with air drag from ``stature`` (m; 1.75 m assumed and said
    so where not given), ``temperature`` (deg C), ``pressure`` (hPa) and ``wind`` (m/s,
    positive from behind); ``stature`` also gives the optimal-profile comparison.
    ``skeleton``: also fit the runner's skeleton (``sprintblur.skeleton``) to the same points;
    toe-offs are then read from its feet where they can be (the steps say which).
    """
    check_body(body_mass, stature)
    dist = parse_splits(splits)
    if extract is None:
        extract = times is None
    p, t, notes = runner_points(source, times, mounting, track_axes, extract, lane_box)
    if len(p) == 0:
        raise ValueError("no runner points: nothing to analyse")
    span = float(t.max() - t.min()) if len(t) else 0.0
    if span < MIN_DURATION_S:
        raise ValueError(f"the recording lasts {span:.2f} s; sprint analysis needs at least {MIN_DURATION_S} s")
    ref = body_reference(p, t)
    fit = fit_sprint(ref.t, ref.x)
    unresolved = []
    t_rec0 = float(t.min())
    if fit.t0 < float(ref.t.min()) - 0.5:
        unresolved.append("t_start: the run had begun long before the recording (onset extrapolated)")

    # Velocity and acceleration at frame middles: measured and from the model.
    vt = ref.frame_t
    v_meas = local_velocity(ref.t, ref.x, vt)
    v_model = fit.velocity(vt)
    a_model = fit.acceleration(vt)

    covered = float(fit.position(ref.t.max()) - fit.x0)
    sp = split_times(fit, dist, covered)
    for s in sp:
        if not s["observed"]:
            unresolved.append(f"split {s['distance']:g} m: beyond the {covered:.1f} m seen (model extrapolation)")

    fv = None
    if body_mass is not None:
        h = stature if stature is not None else 1.75
        if stature is None:
            notes.append("stature not given: air drag computed for 1.75 m; no optimal-profile comparison")
            unresolved.append("fv optimal profile: needs the stature")
        fv = force_velocity(fit.mss, fit.tau, body_mass, h, temperature_c=temperature, pressure_hpa=pressure,
                            wind=wind, optimal_distance=(max(dist) if stature is not None else None))
        fv["stature_assumed"] = stature is None
    else:
        unresolved.append("fv: needs the body mass (--body-mass)")

    contacts = find_contacts(p, t, ref.frame_t, ref.frame_y, distance=fit.position)
    contacts = [c for c in contacts if c["touchdown"] >= fit.t0 - 0.3]
    sk = None
    if skeleton:
        from ..skeleton import track_skeleton
        from ..skeleton.contacts import refine_contacts

        sk = track_skeleton(p, t, stature=stature)
        contacts = refine_contacts(sk, contacts)
    rows = step_table(contacts)
    t_mid = 0.5 * (max(fit.t0, t_rec0) + float(t.max()))
    halves = summarise_steps(rows, t_mid)
    if not contacts:
        unresolved.append("steps: no foot contact seen (feet hidden or too few low points)")
    n_inferred = sum(1 for c in contacts if not c["detected"])
    if n_inferred:
        unresolved.append(f"steps: {n_inferred} contact(s) not seen, placed between their neighbours")
    n_open = sum(1 for r in rows if r["contact_time"] is None and r["detected"])
    if n_open:
        unresolved.append(f"contact and flight time: not resolved for {n_open} contact(s) "
                          f"(too few points at touchdown or toe-off)")
    pos = posture(p, t, fit)

    profile = {
        "t_start": fit.t0 - t_rec0,
        "mss": fit.mss, "tau": fit.tau, "mac": fit.mac, "pmax_rel_model": fit.pmax_rel,
        "time_offset": fit.t0 - t_rec0, "x0": fit.x0,
        "fit": {"rmse": fit.rmse, "n_samples": fit.n_samples, "ci95": {k: list(v) for k, v in fit.ci95.items()}},
        "time_to_90_mss": time_to_fraction(fit, 0.90), "time_to_95_mss": time_to_fraction(fit, 0.95),
        "splits": sp, "distance_covered": covered,
        "velocity": {"t": (vt - t_rec0).tolist(), "v": [None if not np.isfinite(v) else float(v) for v in v_meas],
                     "v_model": v_model.tolist(), "a_model": a_model.tolist()},
        "fv": fv,
        "steps": [{k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in r.items()} |
                  {"touchdown": r["touchdown"] - t_rec0, "toe_off": r["toe_off"] - t_rec0} for r in rows],
        "step_frequency": halves["all"]["step_frequency"], "step_length": halves["all"]["step_length"],
        "steps_by_half": halves, "half_split_time": t_mid - t_rec0,
        "posture": {"t": (pos["t"] - t_rec0).tolist(), "lean_deg": pos["lean_deg"].tolist(),
                    "head_height": pos["head_height"].tolist()},
        "frames_with_body_reference": ref.frames_used, "frames": ref.frames_total,
        "time_origin": t_rec0, "time_axis": "seconds since the recording's first point",
        "unresolved": unresolved, "notes": notes,
    }
    return SprintAnalysis(fit=fit, reference=ref, profile=profile, velocity_t=vt, velocity=v_meas,
                          velocity_model=v_model, posture=pos, notes=notes, skeleton=sk)
