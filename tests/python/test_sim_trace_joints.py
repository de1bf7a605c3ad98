"""The simulator driven by a measured sprint, and the joints in its truth."""
import numpy as np
import pytest

from conftest import shared_file
from sprintblur.sim import SimConfig, simulate
from sprintblur.sim.joints import JOINT_NAMES
from sprintblur.sim.trace import ForwardTrace, read_trace

TRACES = ("jb-morin-data", "laser-gun-data", "dynaspeed")


def test_joints_of_the_default_run(default_rec):
    rec = default_rec
    assert rec.joint_names == JOINT_NAMES and len(JOINT_NAMES) == 15
    assert rec.joints.shape == (rec.n_frames, 15, 3)
    np.testing.assert_allclose(rec.joints_at(rec.t_ref), rec.joints, atol=1e-12)
    j = {n: rec.joints[:, i] for i, n in enumerate(JOINT_NAMES)}
    # Rigid segments: the shank and the thigh keep their lengths through the run.
    for side in ("left", "right"):
        for a, b in (("hip", "knee"), ("knee", "ankle"), ("shoulder", "elbow")):
            length = np.linalg.norm(j[f"{side}_{a}"] - j[f"{side}_{b}"], axis=1)
            assert np.ptp(length) < 1e-9 and 0.2 < length[0] < 0.5
    # The pelvis is the hips' midpoint; the head is above the neck, the neck above the pelvis.
    np.testing.assert_allclose(j["pelvis"], 0.5 * (j["left_hip"] + j["right_hip"]), atol=1e-9)
    assert (j["head"][:, 2] > j["neck"][:, 2]).all() and (j["neck"][:, 2] > j["pelvis"][:, 2]).all()
    assert (j["left_hip"][:, 1] > j["right_hip"][:, 1]).all()          # y is left
    # The pelvis joint follows the truth's pelvis track, frame by frame.
    np.testing.assert_allclose(j["pelvis"], rec.pelvis, atol=1e-9)
    # At any time: between two frames' times, the joints move on.
    mid = rec.joints_at(0.5 * (rec.t_ref[40] + rec.t_ref[41]))
    assert mid.shape == (15, 3) and rec.joints[40, 8, 0] < mid[8, 0] < rec.joints[41, 8, 0]
    for bad in (-0.1, rec.config.duration + 1.0, float("nan")):
        with pytest.raises(ValueError, match="within the run"):
            rec.joints_at(bad)


def test_joints_survive_the_sidecar(tmp_path):
    rec = simulate(n_frames=6, t_start=2.0, surface_samples=200)
    again = type(rec).load(rec.save(tmp_path / "r"))
    np.testing.assert_array_equal(again.joints, rec.joints)
    np.testing.assert_allclose(again.joints_at(0.1), rec.joints_at(0.1), atol=1e-12)


def test_a_trace_is_read_and_followed():
    path = shared_file("sprint-traces", "laser-gun-data.csv")
    tr = ForwardTrace.from_csv(path)
    t, d, kind = read_trace(path)
    assert kind == "distance" and tr.distance(0.0) == 0.0 and tr.velocity(-1.0) == 0.0
    # The curve the body follows is the trace's own, from its onset (1 mm steps averaged out, which
    # moves the onset by a few ms: the distances between two times are compared).
    onset = t[np.flatnonzero(d > d[0] + 0.01)[0] - 1]
    for a, b in ((1.0, 2.5), (2.5, 4.0), (1.0, 4.5)):
        measured = np.interp(onset + b, t, d) - np.interp(onset + a, t, d)
        assert abs(float(tr.distance(b) - tr.distance(a)) - measured) < 0.01
    assert (np.diff(tr.distance(np.linspace(0, 6, 600))) >= 0).all()
    assert abs(tr.velocity(tr.end_t + 1.0) - tr.end_v) < 1e-12       # on at the last speed
    radar = ForwardTrace.from_csv(shared_file("sprint-traces", "jb-morin-data.csv"))
    assert 8.5 < radar.top_speed < 9.5


@pytest.mark.parametrize("text, message", [
    ("t,x\n" + "0,0\n" * 30, "needs a 'time' column"),
    ("time,distance\n0,0\n", "1 samples"),
    ("time,distance\n" + "".join(f"{i * 0.01},{i * 0.1}\n" for i in range(30)).replace("0.05,0.5", "0.05,abc"),
     "without a number"),
    ("time,distance\n" + "".join(f"{0.01 * (i % 20)},{i * 0.1}\n" for i in range(30)), "time must increase"),
    ("time,velocity\n" + "".join(f"{i * 0.01},{40.0}\n" for i in range(30)), "a sprinter"),
    ("time,distance\n" + "".join(f"{i * 0.01},0.5\n" for i in range(30)), "no sprint in it"),
    ("time,distance\n" + "".join(f"{i * 0.01},{i * 5.0}\n" for i in range(30)), "moves at up to"),
    ("time,distance\n" + "".join(f"{i * 0.01},nan\n" for i in range(30)), "NaN or inf"),
])
def test_a_broken_trace_is_refused_naming_it(tmp_path, text, message):
    p = tmp_path / "trace.csv"
    p.write_text(text)
    with pytest.raises(ValueError) as e:
        ForwardTrace.from_csv(p)
    assert str(p) in str(e.value) and message in str(e.value), str(e.value)


def test_a_trace_run_has_its_own_key_and_the_default_keeps_its():
    assert SimConfig().key() == SimConfig(trace=None).key()
    path = str(shared_file("sprint-traces", "dynaspeed.csv"))
    assert SimConfig(trace=path).key() != SimConfig().key()
    assert "trace_digest" in SimConfig(trace=path).to_dict()
    assert SimConfig.from_dict(SimConfig(trace=path).to_dict()) == SimConfig(trace=path)


@pytest.mark.slow
@pytest.mark.parametrize("name", TRACES)
def test_the_sprint_analysis_of_a_trace_run_finds_the_traces_own_model(name):
    from sprintblur.sprint import analyze_sprint
    from sprintblur.sprint.model_fit import fit_sprint
    from sprintblur.sprint.splits import split_times

    path = shared_file("sprint-traces", f"{name}.csv")
    rec = simulate(SimConfig(trace=str(path)), cache=True)
    found = analyze_sprint(rec)
    trace = ForwardTrace.from_csv(path)
    t = np.arange(0.0, min(trace.end_t, rec.config.duration), 0.01)
    own = fit_sprint(t, trace.distance(t))          # the same model, fitted to the trace itself
    assert abs(found.fit.mss - own.mss) <= 0.15 and abs(found.fit.tau - own.tau) <= 0.06
    for s, r in zip(found.profile["splits"][:4], split_times(own, (5, 10, 20, 30), 40)):
        assert abs(s["time"] - r["time"]) <= 0.03
    assert len(found.profile["steps"]) >= 15
