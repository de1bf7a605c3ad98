"""Sprint analysis: the model fit, splits, force-velocity formulas, steps, bad input, and the
command, against the simulator's truth and hand-computed values."""
import json
import math

import numpy as np
import pytest

import sprintblur
from sprintblur.cli import main
from sprintblur.sprint import analyze_sprint, write_profile
from sprintblur.sprint.force_velocity import air_density, force_velocity, frontal_area, time_to_distance
from sprintblur.sprint.model_fit import fit_sprint, position, time_at_distance, velocity
from sprintblur.sprint.splits import parse_splits, split_times, time_to_fraction


def _track(mss=9.5, tau=1.25, t0=0.4, x0=-0.1, duration=5.0, n=4000, noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.0, duration, n))
    return t, position(t, x0, t0, mss, tau) + rng.normal(0.0, noise, n) if noise else position(t, x0, t0, mss, tau)


# ---- model fit ------------------------------------------------------------------------------
def test_fit_noise_free_track_recovers_the_parameters():
    t, x = _track()
    f = fit_sprint(t, x)
    assert f.mss == pytest.approx(9.5, abs=1e-4)
    assert f.tau == pytest.approx(1.25, abs=1e-4)
    assert f.t0 == pytest.approx(0.4, abs=1e-4)
    assert f.mac == pytest.approx(9.5 / 1.25, rel=1e-4)
    assert f.rmse < 1e-4


def test_fit_noisy_track_with_outliers():
    t, x = _track(mss=10.8, tau=1.05, t0=0.0, noise=0.03, seed=3)
    rng = np.random.default_rng(4)
    bad = rng.choice(len(x), 200, replace=False)
    x = x.copy()
    x[bad] += rng.uniform(-0.6, 0.6, 200)      # swinging arms in the band
    f = fit_sprint(t, x)
    assert abs(f.mss - 10.8) < 0.05 and abs(f.tau - 1.05) < 0.02 and abs(f.t0) < 0.01
    lo, hi = f.ci95["mss"]
    assert lo < f.mss < hi and hi - lo < 0.1


def test_model_closed_forms():
    # x(t) integrates v(t): check against a numerical integral.
    t = np.linspace(0.0, 4.0, 40001)
    v = velocity(t, 0.0, 10.0, 1.2)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    assert np.allclose(position(t, 0.0, 0.0, 10.0, 1.2), x, atol=1e-6)
    # Split time: the national-team 10 m figure of a hand-solved case, x(u) = d.
    u = time_at_distance(np.array([10.0, 40.0]), 10.0, 1.2)
    assert np.allclose(10.0 * (u + 1.2 * np.exp(-u / 1.2) - 1.2), [10.0, 40.0], atol=1e-9)


def test_splits_and_fractions():
    t, x = _track(mss=10.0, tau=1.2, t0=0.0)
    f = fit_sprint(t, x)
    sp = split_times(f, parse_splits("10,5,40"), covered=30.0)
    assert [s["distance"] for s in sp] == [5.0, 10.0, 40.0]
    assert [s["observed"] for s in sp] == [True, True, False]
    # 5 m: solved by hand with bisection on 10 (u + 1.2 e^(-u/1.2) - 1.2) = 5 -> u = 1.2970...
    lo, hi = 0.5, 3.0
    for _ in range(80):
        m = 0.5 * (lo + hi)
        lo, hi = (m, hi) if 10 * (m + 1.2 * math.exp(-m / 1.2) - 1.2) < 5 else (lo, m)
    assert sp[0]["time"] == pytest.approx(lo, abs=1e-4)
    assert time_to_fraction(f, 0.9) == pytest.approx(1.2 * math.log(10), abs=1e-3)
    assert time_to_fraction(f, 0.95) == pytest.approx(1.2 * math.log(20), abs=1e-3)
    with pytest.raises(ValueError, match="splits"):
        parse_splits("5,ten")
    with pytest.raises(ValueError, match="0-400"):
        parse_splits("-5")


# ---- force-velocity -----------------------------------------------------------------------
def test_air_and_drag_hand_computed():
    # rho = p / (R T): 101325 / (287.058 * 293.15) = 101325 / 84151.05 = 1.204085 kg/m^3
    assert air_density(20.0, 1013.25) == pytest.approx(1.204085, abs=2e-6)
    assert air_density(0.0, 1000.0) == pytest.approx(100000 / (287.058 * 273.15), rel=1e-12)
    # Af = 0.2025 * 1.80^0.725 * 75^0.425 * 0.266 = 0.2025 * 1.531343 * 6.264711 * 0.266 = 0.516750 m^2
    assert frontal_area(75.0, 1.80) == pytest.approx(0.516750, abs=1e-6)
    with pytest.raises(ValueError, match="pressure"):
        air_density(20.0, 20.0)


def test_fv_without_drag_equals_the_closed_form():
    # With no air (k -> 0) F_H = m (MSS - v) / tau exactly: F0 = m MSS / tau, V0 = MSS.
    fv = force_velocity(10.0, 1.25, 80.0, 1.8, pressure_hpa=500.0, temperature_c=60.0)
    k = fv["drag_k"]
    assert k == pytest.approx(0.5 * 0.9 * frontal_area(80.0, 1.8) * 50000 / (287.058 * 333.15), rel=1e-9)
    # Regression by hand of F(v) = m (MSS - v)/tau + k v^2 over the same samples.
    t = np.linspace(0.0, -1.25 * math.log(0.05), 1000)
    v = 10.0 * (1 - np.exp(-t / 1.25))
    F = 80.0 * (10.0 - v) / 1.25 + k * v ** 2
    n = len(v)
    sx, sy, sxx, sxy = v.sum(), F.sum(), (v * v).sum(), (v * F).sum()
    slope = (n * sxy - sx * sy) / (n * sxx - sx ** 2)
    f0 = (sy - slope * sx) / n
    assert fv["F0"] == pytest.approx(f0, rel=1e-9)
    assert fv["V0"] == pytest.approx(-f0 / slope, rel=1e-9)
    assert fv["Pmax"] == pytest.approx(f0 * (-f0 / slope) / 4, rel=1e-9)
    assert fv["FV_slope_rel"] == pytest.approx(slope / 80.0, rel=1e-9)
    # k = 0 limit by hand: F0 = 640 N, V0 = 10 m/s; the small drag moves them by under 5 %.
    assert abs(fv["F0"] / 640.0 - 1) < 0.05 and abs(fv["V0"] / 10.0 - 1) < 0.05


def test_fv_ratio_of_forces_and_published_ranges():
    fv = force_velocity(10.0, 1.2, 75.0, 1.80, optimal_distance=30.0)
    # RF at t = 0.3 s by hand: a = (10/1.2) e^-0.25, v = 10 (1 - e^-0.25)
    a = 10 / 1.2 * math.exp(-0.25)
    v = 10 * (1 - math.exp(-0.25))
    F = 75 * a + fv["drag_k"] * v * v
    rf = F / math.hypot(F, 75 * 9.80665)
    assert fv["RF_max"] == pytest.approx(rf, abs=2e-3)
    # A trained sprinter (Samozino 2016): F0 7-10 N/kg, Pmax 15-30 W/kg, DRF about -0.05..-0.1.
    assert 7 < fv["F0_rel"] < 10 and 15 < fv["Pmax_rel"] < 30 and -0.1 < fv["DRF"] < -0.05
    # The optimal profile of the same Pmax is at least as fast.
    assert fv["time_optimal_profile"] <= fv["time_actual_profile"] + 1e-6
    assert fv["F0_opt"] * fv["V0_opt"] / 4 == pytest.approx(fv["Pmax"], rel=1e-9)


def test_time_to_distance_without_drag_matches_the_model():
    # No drag: m dv/dt = F0 (1 - v/V0) is the mono-exponential model with MSS = V0, tau = m V0 / F0.
    t = time_to_distance(640.0, 10.0, 80.0, 0.0, 30.0)
    assert t == pytest.approx(float(time_at_distance(30.0, 10.0, 1.25)), abs=1e-6)


# ---- on simulated runs ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def rec(default_rec):
    return default_rec


@pytest.fixture(scope="module")
def analysis(rec):
    r = rec.labels == rec.LABELS.index("runner")
    return analyze_sprint(rec.points_track()[r], rec.times[r], body_mass=75.0, stature=1.75)


def test_truth_sidecar_has_the_reference_and_the_contacts(rec):
    sp = rec.config.sprint
    assert np.allclose(rec.reference_velocity, sp.v_max * (1 - np.exp(-rec.reference_t / sp.tau)))
    c = rec.contacts
    assert np.all(np.diff(c[:, 2]) > 0) and np.all(c[:, 3] > c[:, 2])
    assert np.array_equal(c[:, 1], c[:, 0] % 2)                     # left, right, left, ...
    assert np.all(np.abs(np.abs(c[:, 5]) - 0.107) < 0.02)          # feet either side of the lane
    assert np.all(c[:, 6] < 0.02)                                   # on the ground
    # Contact times run from contact_start towards contact_end.
    ct = c[:, 3] - c[:, 2]
    assert 0.15 < ct[0] <= sp.contact_start + 1e-6 and ct[-1] < 0.11


@pytest.mark.slow
def test_default_run_against_the_truth(rec, analysis):
    pr = analysis.profile
    sp = rec.config.sprint
    assert abs(pr["mss"] - sp.v_max) < 0.15
    assert abs(pr["tau"] - sp.tau) < 0.06
    assert abs(pr["t_start"] - rec.onset) < 0.03
    vt = np.array(pr["velocity"]["t"])
    vm = np.array([np.nan if v is None else v for v in pr["velocity"]["v"]])
    ok = np.isfinite(vm) & (vt > 0.2)
    v_true = np.interp(vt, rec.reference_t, rec.reference_velocity)
    assert np.sqrt(np.mean((vm[ok] - v_true[ok]) ** 2)) <= 0.12
    truth = time_at_distance(np.array([s["distance"] for s in pr["splits"]]), sp.v_max, sp.tau)
    for s, tt in zip(pr["splits"], truth):
        if s["observed"]:
            assert abs(s["time"] - tt) < 0.03
    # Steps: every contact after the block start found (seen, none placed), on the right foot,
    # and nothing else reported; touchdown against the truth contact by contact; both halves'
    # step frequency and length against the truth over the same steps.
    tc = rec.contacts[rec.contacts[:, 2] > 0.05]
    steps = [s for s in pr["steps"] if s["touchdown"] > 0.05]
    assert len(steps) == len(tc) and all(s["detected"] for s in steps)
    err = np.array([s["touchdown"] - c[2] for s, c in zip(steps, tc)])
    assert np.all(np.abs(err) < 0.06)
    assert np.median(np.abs(err)) < 0.02 and np.mean(np.abs(err) <= 0.03) >= 0.75
    assert [s["foot"] for s in steps] == ["left" if c[1] == 0 else "right" for c in tc]
    for half, sel in (("first_half", rec.contacts[:, 2] < pr["half_split_time"]),
                      ("second_half", rec.contacts[:, 2] >= pr["half_split_time"])):
        c = rec.contacts[sel]
        if half == "first_half":            # its last step ends at the second half's first contact
            c = rec.contacts[: int(sel.sum()) + 1]
        true_f = 1.0 / np.mean(np.diff(c[:, 2]))
        true_l = np.mean(np.diff(c[:, 4]))
        h = pr["steps_by_half"][half]
        assert abs(h["step_frequency"] - true_f) < 0.1 and abs(h["step_length"] - true_l) < 0.05
    assert pr["fv"]["F0"] > 0 and "FV_imbalance" in pr["fv"]


@pytest.mark.slow
def test_a_hidden_contact_is_placed_between_its_neighbours(rec):
    # Take away every low point of the right foot around contact 11 (hidden): the contact
    # is placed, marked not detected, on the right foot, near its true touchdown and position;
    # its neighbours are still seen.
    from sprintblur.sprint.body_reference import body_reference
    from sprintblur.sprint.model_fit import fit_sprint
    from sprintblur.sprint.steps import find_contacts

    r = rec.labels == rec.LABELS.index("runner")
    p, t = rec.points_track()[r], rec.times[r]
    ref = body_reference(p, t)
    fit = fit_sprint(ref.t, ref.x)
    k = rec.contacts[11]
    assert k[1] == 1
    side = p[:, 1] < np.interp(t, ref.frame_t, ref.frame_y)
    hide = (t > k[2] - 0.06) & (t < k[3] + 0.06) & (p[:, 2] < 0.4) & side
    cs = find_contacts(p[~hide], t[~hide], ref.frame_t, ref.frame_y, distance=fit.position)
    td = np.array([c["touchdown"] for c in cs])
    j = int(np.argmin(np.abs(td - k[2])))
    assert not cs[j]["detected"] and cs[j]["foot"] == "right" and not cs[j]["resolved"]
    assert abs(td[j] - k[2]) < 0.04
    assert abs((cs[j]["x"] - cs[j - 1]["x"]) - (k[4] - rec.contacts[10, 4])) < 0.15
    assert cs[j - 1]["detected"] and cs[j + 1]["detected"]
    assert abs(td[j - 1] - rec.contacts[10, 2]) < 0.06 and abs(td[j + 1] - rec.contacts[12, 2]) < 0.06


def test_feet_landing_near_the_midline_are_told_apart_by_their_alternation(rec):
    # The low points drawn to 0.3 of their lateral offset and swayed 3 cm either side of the
    # torso's line (a narrow-gait runner whose hips swing over the feet, as in the motion-capture
    # runs): many contacts' points now lie on the other foot's side, or on both. Every contact
    # is still found once, on its own foot; by the side alone, 24 were reported for 22.
    from sprintblur.sprint.body_reference import body_reference
    from sprintblur.sprint.steps import find_contacts

    r = rec.labels == rec.LABELS.index("runner")
    p, t = rec.points_track()[r].copy(), rec.times[r]
    ref = body_reference(p, t)
    low = p[:, 2] < 0.3
    yc = np.interp(t[low], ref.frame_t, ref.frame_y)
    p[low, 1] = yc + 0.3 * (p[low, 1] - yc) + 0.03 * np.sin(2 * np.pi * t[low] / 1.3)
    cs = [c for c in find_contacts(p, t, ref.frame_t, ref.frame_y) if c["touchdown"] > 0.05]
    tc = rec.contacts[rec.contacts[:, 2] > 0.05]
    assert len(cs) == len(tc) and all(c["detected"] for c in cs)
    assert [c["foot"] for c in cs] == ["left" if c[1] == 0 else "right" for c in tc]
    assert np.max(np.abs([c["touchdown"] - k[2] for c, k in zip(cs, tc)])) < 0.06


def test_an_uneven_gait_keeps_its_feet_alternating():
    # Steps of 0.17 s and 0.28 s in turn (a capture's uneven gait), the feet landing near the
    # torso's line: one contact seen on both sides of it (two candidates 30 ms apart, their
    # points' sides nearly cancelling), one whose points lie just on the wrong side. Every
    # contact once, the feet alternating. (With the median step as the period, 0.17 s, each
    # 0.28 s step looked like two, and the labels followed.)
    from sprintblur.sprint.steps import _sequence

    td = np.cumsum([0.3] + [0.17, 0.28] * 6)
    cands = []
    for i, t0 in enumerate(td):
        foot, y = ("left", 0.015) if i % 2 == 0 else ("right", -0.015)
        if i == 5:
            foot, y = "left", 0.004                     # a right contact's points just left of the line
        c = {"touchdown": t0, "toe_off": t0 + 0.1, "x": 2.0 * i, "y": y, "foot": foot, "n_points": 40,
             "span": 0.12, "resolved": True, "detected": True}
        if i == 3:                                      # one right contact, seen either side
            cands.append(dict(c, foot="left", y=0.028, n_points=23))
            c = dict(c, touchdown=t0 + 0.03, y=-0.019, n_points=29)
        cands.append(c)
    out = _sequence(cands)
    assert len(out) == len(td)
    assert [c["foot"] for c in out] == ["left", "right"] * (len(td) // 2) + ["left"] * (len(td) % 2)
    assert all("lateral" not in c for c in out)


@pytest.mark.slow
def test_a_leg_still_swinging_when_the_recording_ends_is_no_contact(rec):
    # Cut the recording just before and just after touchdowns once running (from the sixth
    # contact: out of the blocks the swing foot skims the track): a leg in the last hundredths
    # of its swing (slowing, its foot not yet down) is not reported as a contact. Every contact
    # reported is a true one, on its foot, its touchdown within 0.06 s (a foot landing just
    # after the cut may be among them), and every contact that has ended before the cut is found.
    from sprintblur.sprint.body_reference import body_reference
    from sprintblur.sprint.steps import find_contacts

    r = rec.labels == rec.LABELS.index("runner")
    p, t = rec.points_track()[r], rec.times[r]
    ref = body_reference(p, t)
    tc = rec.contacts
    for k in range(5, len(tc)):
        for cut in tc[k, 2] + np.array([-0.03, -0.01, 0.01]):
            m = t < cut
            cs = [c for c in find_contacts(p[m], t[m], ref.frame_t, ref.frame_y)
                  if c["detected"] and c["touchdown"] > 0.05]
            j = [int(np.argmin(np.abs(tc[:, 2] - c["touchdown"]))) for c in cs]
            assert len(set(j)) == len(j), cut
            for c, i in zip(cs, j):
                assert abs(c["touchdown"] - tc[i, 2]) < 0.06, (cut, c["touchdown"])
                assert c["foot"] == ("left" if tc[i, 1] == 0 else "right"), cut
            done = np.flatnonzero((tc[:, 2] > 0.05) & (tc[:, 3] < cut))
            assert set(done) <= set(j), cut


def test_contacts_refuse_bad_input():
    from sprintblur.sprint.steps import find_contacts

    with pytest.raises(ValueError, match="shape"):
        find_contacts(np.zeros((10, 2)), np.zeros(10))
    with pytest.raises(ValueError, match="times"):
        find_contacts(np.zeros((10, 3)), np.zeros(9))
    assert find_contacts(np.zeros((0, 3)), np.zeros(0)) == []


def test_profile_output(tmp_path, analysis):
    out = write_profile(tmp_path / "p", analysis)
    pr = json.loads((tmp_path / "p" / "profile.json").read_text())
    for key in ("t_start", "mss", "tau", "mac", "splits", "velocity", "fv", "steps", "step_frequency", "step_length"):
        assert key in pr
    assert {"distance", "time"} <= set(pr["splits"][0])
    assert len(pr["velocity"]["t"]) == len(pr["velocity"]["v"]) > 50
    for f in ("profile.csv", "splits.csv", "velocity.csv", "steps.csv", "posture.csv", "index.html",
              "velocity.png", "force_velocity.png", "step_metrics.png", "steps.png", "posture.png"):
        assert (tmp_path / "p" / f).stat().st_size > 0
    page = (tmp_path / "p" / "index.html").read_text()
    assert "step_metrics.png" in page and "Velocity, with the splits" in page
    with pytest.raises(FileExistsError):
        write_profile(out, analysis)


def test_no_empty_panel_without_a_body_mass(tmp_path, rec):
    r = rec.labels == rec.LABELS.index("runner")
    a = analyze_sprint(rec.points_track()[r], rec.times[r])
    write_profile(tmp_path / "p", a)
    page = (tmp_path / "p" / "index.html").read_text()
    assert not (tmp_path / "p" / "force_velocity.png").exists() and "force_velocity.png" not in page
    assert "fv: needs the body mass" in page and (tmp_path / "p" / "velocity.png").exists()


def _with_profile(analysis, **changes):
    import copy
    import dataclasses

    profile = copy.deepcopy(analysis.profile)
    profile.update(changes)
    return dataclasses.replace(analysis, profile=profile)


def test_a_step_figure_the_data_cannot_give_is_left_out_and_listed(tmp_path, analysis):
    no_contact_times = [dict(s, contact_time=None) for s in analysis.profile["steps"]]
    write_profile(tmp_path / "p", _with_profile(analysis, steps=no_contact_times))
    page = (tmp_path / "p" / "index.html").read_text()
    assert (tmp_path / "p" / "step_metrics.png").exists()        # length, flight, frequency remain
    unresolved = page.split("<h2>Not resolved</h2>")[1].split("</ul>")[0]
    assert "contact time per step" in unresolved and "step length per step" not in unresolved

    write_profile(tmp_path / "q", _with_profile(analysis, steps=[]))
    page = (tmp_path / "q" / "index.html").read_text()
    assert not (tmp_path / "q" / "step_metrics.png").exists() and not (tmp_path / "q" / "steps.png").exists()
    assert "step_metrics.png" not in page and "per-step bars and foot contacts (no foot contact seen)" in page


def test_posture_follows_the_lean(rec, analysis):
    po = analysis.profile["posture"]
    lean = np.array(po["lean_deg"])
    assert lean[:3].mean() > 30 and lean[-20:].mean() < 20      # 45 deg out of the crouch, 8 deg late
    # The top of the head is hidden from a sensor 0.8 m up behind the runner: the highest point
    # seen lies about 10 cm below it, at a steady offset.
    d = np.array(po["head_height"]) - np.interp(po["t"], rec.t_ref, rec.head_top[:, 2])
    assert -0.15 < np.median(d) < 0.0 and np.percentile(np.abs(d - np.median(d)), 90) < 0.08


# ---- bad input ----------------------------------------------------------------------------
def test_standing_person_is_refused():
    rng = np.random.default_rng(0)
    n = 20000
    t = np.sort(rng.uniform(0, 4.0, n))
    z = rng.uniform(0, 1.75, n)
    p = np.column_stack([rng.normal(5.0, 0.1, n), rng.normal(0, 0.15, n), z])
    with pytest.raises(ValueError, match="standing"):
        analyze_sprint(p, t)


def test_too_short_and_empty_are_refused(rec):
    r = (rec.labels == 0) & (rec.times < 1.0)
    with pytest.raises(ValueError, match="at least"):
        analyze_sprint(rec.points_track()[r], rec.times[r])
    with pytest.raises(ValueError, match="no runner"):
        analyze_sprint(np.zeros((0, 3)), np.zeros(0))
    with pytest.raises(ValueError, match="body mass"):
        analyze_sprint(rec.points_track()[:10], rec.times[:10], body_mass=5.0)


def test_no_runner_in_the_points_is_refused():
    # Ground-level clutter only: nothing tall enough to be a person.
    rng = np.random.default_rng(1)
    n = 20000
    t = np.sort(rng.uniform(0, 4.0, n))
    p = np.column_stack([rng.uniform(0, 40, n), rng.uniform(-1, 1, n), rng.uniform(0, 0.3, n)])
    with pytest.raises(ValueError, match="no runner"):
        analyze_sprint(p, t)


def test_without_body_mass_says_what_it_could_not_resolve(rec):
    r = rec.labels == 0
    a = analyze_sprint(rec.points_track()[r], rec.times[r], splits=(10, 60))
    u = " ".join(a.profile["unresolved"])
    assert a.profile["fv"] is None and "body mass" in u and "60 m" in u


@pytest.mark.slow
def test_cli_analyze_on_a_recording_file(tmp_path, capsys):
    sim = sprintblur.simulate(n_frames=40, seed=5)
    sim.save(tmp_path / "rec")
    (tmp_path / "rec" / "recording.truth.npz").unlink()       # a recording without truth
    code = main(["analyze", str(tmp_path / "rec" / "recording.lvx"), "-o", str(tmp_path / "out"),
                 "--body-mass", "75", "--splits", "5,10,20"])
    out = capsys.readouterr().out
    assert code == 0, out
    pr = json.loads((tmp_path / "out" / "profile.json").read_text())
    assert abs(pr["mss"] - 10.0) < 0.5 and "not resolved" in out     # 20 m lies beyond 2 s of running
    assert main(["analyze", str(tmp_path / "rec" / "recording.lvx"), "-o", str(tmp_path / "out2"),
                 "--splits", "a,b"]) == 2
