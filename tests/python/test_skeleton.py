"""The skeleton: its splines against scipy's B-splines, its derivatives against finite
differences, the carry against the model's own rigid motion, the tracker against the
simulator's joints (which it never reads), and bad input."""
import numpy as np
import pytest
from scipy.interpolate import BSpline

from sprintblur.skeleton import JOINT_NAMES, track_skeleton
from sprintblur.skeleton.carry import carry
from sprintblur.skeleton.fit import Fit
from sprintblur.skeleton.model import FUNCTIONS, PARAM_COUNT, SEG, SEGMENTS, Shape, closest, jacobian, pose
from sprintblur.skeleton.splines import Knots


def test_splines_match_scipy_bsplines_and_their_derivative():
    kn = Knots.covering(0.3, 2.1, 0.05)
    rng = np.random.default_rng(0)
    coef = rng.normal(size=(kn.count, 2))
    knots = kn.start + kn.spacing * np.arange(-3, kn.intervals + 4)
    t = np.linspace(0.3, 2.1 - 1e-9, 400)
    for j in range(2):
        ref = BSpline(knots, coef[:, j], 3)
        assert np.allclose(kn.evaluate(coef, t)[:, j], ref(t), atol=1e-12)
        assert np.allclose(kn.evaluate(coef, t, derivative=True)[:, j], ref.derivative()(t), atol=1e-9)


def test_spline_fit_follows_a_smooth_curve():
    kn = Knots.covering(0.0, 2.0, 0.05)
    t = np.linspace(0, 2, 300)
    y = np.sin(2 * np.pi * 1.5 * t)
    c = kn.fit(t, y[:, None], smooth=1e-4)
    assert np.abs(kn.evaluate(c, t)[:, 0] - y).max() < 0.01


def _pose_values(rng, n):
    v = np.zeros((n, len(FUNCTIONS)))
    v[:, :3] = [5.0, 0.1, 0.9] + rng.normal(0, 0.05, (n, 3))
    v[:, 3:] = rng.uniform(-0.8, 0.8, (n, len(FUNCTIONS) - 3))
    v[:, FUNCTIONS.index("foot_l")] += 1.5
    v[:, FUNCTIONS.index("foot_r")] += 1.5
    return v


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(1)
    shape = Shape.from_stature(1.8)
    shape.lateral = rng.normal(0, 0.01, shape.lateral.shape)
    # Untapered: the Gauss-Newton step leaves out the taper's term (model's doc).
    shape.radius = {k: (v[0], v[0]) for k, v in shape.radius.items()}
    n = 240
    v = _pose_values(rng, n)
    seg = np.arange(n) % len(SEGMENTS)
    ps = pose(shape, v)
    # Points near (not on) each one's segment, around its middle.
    q = np.empty((n, 3))
    for k, name in enumerate(SEGMENTS):
        m = seg == k
        mid = 0.5 * (ps.seg_start[name][m] + ps.seg_end[name][m])
        q[m] = mid + rng.normal(0, 0.08, (m.sum(), 3))
    r, g, gs = jacobian(shape, ps, v, q, seg)
    eps = 1e-6
    for f in range(len(FUNCTIONS)):
        dv = v.copy()
        dv[:, f] += eps
        r2, _, _ = jacobian(shape, pose(shape, dv), dv, q, seg)
        assert np.allclose((r2 - r) / eps, g[:, f], atol=2e-4), FUNCTIONS[f]
    x = shape.params()
    for k in range(PARAM_COUNT):
        dx = x.copy()
        dx[k] += eps
        s2 = shape.with_params(dx)
        r2, _, _ = jacobian(s2, pose(s2, v), v, q, seg)
        assert np.allclose((r2 - r) / eps, gs[:, k], atol=2e-4), k


def test_carry_moves_each_segment_rigidly():
    """A point fixed on a segment at one time is carried onto the same material point at another."""
    rng = np.random.default_rng(2)
    shape = Shape.from_stature(1.75)
    kn = Knots.covering(0.0, 1.0, 0.05)
    t = np.linspace(0, 1, 30)
    base = _pose_values(rng, 1)[0]
    vals = np.tile(base, (30, 1))
    vals[:, 0] += 8.0 * t
    vals[:, 3:] += 0.6 * np.sin(2 * np.pi * 2 * t)[:, None] * rng.uniform(-1, 1, len(FUNCTIONS) - 3)
    coef = kn.fit(t, vals, smooth=1e-8)
    fitted = Fit(kn, coef, shape, np.zeros(0, int), np.zeros(0), [])
    name = "shank_l"
    ta, tb = np.full(50, 0.31), np.full(50, 0.62)
    pa, pb = fitted.pose(ta), fitted.pose(tb)
    s = rng.uniform(0.1, 0.9, 50)[:, None]
    radial = np.array([-1.0, 0.0, 0.0]) * 0.04
    on_a = pa.seg_start[name] + s * (pa.seg_end[name] - pa.seg_start[name]) + radial
    # The same material point at tb: along the segment by s, the radial offset turned with it.
    va, vb = fitted.values(ta), fitted.values(tb)
    turn = vb[:, FUNCTIONS.index(name)] - va[:, FUNCTIONS.index(name)]
    c, sn = np.cos(-turn), np.sin(-turn)
    rad_b = np.stack([c * radial[0] + sn * radial[2], np.zeros(50), -sn * radial[0] + c * radial[2]], axis=1)
    on_b = pb.seg_start[name] + s * (pb.seg_end[name] - pb.seg_start[name]) + rad_b
    moved = carry(fitted, on_a, ta, tb, segment=np.full(50, SEG[name]))
    assert np.abs(moved - on_b).max() < 1e-9
    # Carried back, nothing moves; carried to its own time, nothing moves either.
    assert np.allclose(carry(fitted, moved, tb, ta, segment=np.full(50, SEG[name])), on_a, atol=1e-9)
    assert np.allclose(carry(fitted, on_a, ta, ta, segment=np.full(50, SEG[name])), on_a)


def test_signed_distance_of_a_capsule():
    shape = Shape.from_stature(1.75)
    v = _pose_values(np.random.default_rng(3), 1)
    ps = pose(shape, v)
    a, b = ps.seg_start["thigh_l"][0], ps.seg_end["thigh_l"][0]
    mid = 0.5 * (a + b)
    axis = (b - a) / np.linalg.norm(b - a)
    side = np.cross(axis, [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    d, n, s = closest(shape, type(ps)({}, ps.trunk_dir, {"thigh_l": a[None]}, {"thigh_l": b[None]}), "thigh_l",
                      (mid + 0.2 * side)[None])
    r0, r1 = shape.radius["thigh"]
    assert abs(s[0] - 0.5) < 1e-9 and abs(d[0] - (0.2 - 0.5 * (r0 + r1))) < 1e-9


@pytest.mark.parametrize("points, times, msg", [
    (np.zeros((0, 3)), np.zeros(0), "at least"),
    (np.zeros((500, 2)), np.zeros(500), "shape"),
    (np.zeros((500, 3)), np.zeros(499), "one time per point"),
    (np.full((500, 3), np.nan), np.linspace(0, 1, 500), "finite"),
    (np.zeros((500, 3)), np.full(500, np.inf), "finite"),
    (np.zeros((500, 3)), np.zeros(500), "span"),
    (np.zeros((500, 3), dtype=bool), np.linspace(0, 1, 500), "numeric"),
    (np.full((500, 3), 1e9), np.linspace(0, 1, 500), "beyond"),
])
def test_bad_input_is_a_value_error(points, times, msg):
    with pytest.raises(ValueError, match=msg):
        track_skeleton(points, times)


@pytest.mark.parametrize("stature", [0.5, 3.0, True, "1.8", float("nan")])
def test_absurd_stature_is_a_value_error(stature):
    with pytest.raises(ValueError, match="stature"):
        track_skeleton(np.zeros((500, 3)), np.linspace(0, 1, 500), stature=stature)


@pytest.fixture(scope="module")
def default_skeleton():
    from sprintblur.sim.recording import default_recording

    rec = default_recording()
    return rec, track_skeleton(rec)


@pytest.mark.slow
def test_skeleton_of_the_default_run_against_the_truths_joints(default_skeleton):
    rec, sk = default_skeleton
    assert tuple(sk.joint_names) == tuple(rec.joint_names) == JOINT_NAMES
    assert sk.positions.shape == (len(sk.times), 15, 3) and sk.confidence.shape == (len(sk.times), 15)
    truth = rec.joints_at(np.clip(sk.times, 0, rec.config.duration))
    err = np.linalg.norm(sk.positions - truth, axis=2)
    h = len(sk.times) // 2
    # Where it stands (docs/skeleton.md): 0.063 / 0.054 m; the torso joints within a few cm.
    assert err[:h].mean() < 0.08 and err[h:].mean() < 0.07
    torso = [JOINT_NAMES.index(n) for n in ("head", "neck", "left_shoulder", "right_shoulder")]
    assert err[h:, torso].mean() < 0.05
    assert abs(sk.stature - rec.config.height) < 0.12
    assert np.allclose(sk.at(sk.times[10]), sk.positions[10])
    with pytest.raises(ValueError, match="within the run"):
        sk.at(sk.times[-1] + 1.0)
    lean = sk.angles["trunk_lean"]
    d = truth[:, 1] - truth[:, 8]
    true_lean = np.degrees(np.arctan2(d[:, 0], d[:, 2]))
    assert np.sqrt(np.mean((lean[h:] - true_lean[h:]) ** 2)) < 4.0     # 2.0 deg measured


@pytest.mark.slow
def test_skeleton_method_beats_deskew_on_the_true_surface():
    from sprintblur.sim.recording import default_recording
    from sprintblur.study import run_study

    st = run_study(default_recording(), methods=["deskew", "skeleton"])
    err = {m: g["summary"]["all"]["mean_error"] for m, g in st.geometry.items()}
    second = {m: g["summary"]["second_half"]["mean_error"] for m, g in st.geometry.items()}
    assert err["skeleton"] < err["deskew"] and second["skeleton"] < second["deskew"]
    # With the proposed correction after it: 0.0256 / 0.0321 m measured (targets 0.028 / 0.033).
    st2 = run_study(default_recording(), methods=["skeleton+proposed"])
    s2 = st2.geometry["skeleton+proposed"]["summary"]
    assert s2["all"]["mean_error"] < 0.028 and s2["second_half"]["mean_error"] < 0.033


@pytest.mark.slow
def test_contact_ends_from_the_feet_are_nearer_the_truth_than_the_points():
    # The default run: toe-offs from the fitted toes (0.008 s median error measured, the points
    # alone 0.035 s, reading the foot's last still points before the toes leave), touchdowns from
    # the middle of the foot where it agrees with the points (0.004 s median, 0.011 s alone).
    from sprintblur.sim.recording import default_recording
    from sprintblur.sprint import analyze_sprint

    rec = default_recording()
    errors = {}
    for use in (False, True):
        a = analyze_sprint(rec, skeleton=use)
        o = a.profile["time_origin"]
        td_err, to_err = [], []
        for s in a.profile["steps"]:
            if not s.get("detected", True) or s["touchdown"] + o < 0.05:
                continue
            truth = rec.contacts[rec.contacts[:, 1] == (0 if s["foot"] == "left" else 1)]
            j = int(np.argmin(np.abs(truth[:, 2] - (s["touchdown"] + o))))
            td_err.append(abs(s["touchdown"] + o - truth[j, 2]))
            if s.get("resolved") or s.get("toe_off_source") == "skeleton":
                to_err.append(abs(s["toe_off"] + o - truth[j, 3]))
        errors[use] = (np.median(td_err), np.median(to_err), np.max(td_err))
        if use:
            for key in ("touchdown_source", "toe_off_source"):
                sources = [s[key] for s in a.profile["steps"] if s.get("detected", True)]
                assert set(sources) <= {"points", "skeleton"} and sources.count("skeleton") > len(sources) / 2
            assert a.skeleton is not None
    assert errors[True][0] < 0.7 * errors[False][0] and errors[True][0] <= 0.010
    assert errors[True][1] < 0.5 * errors[False][1] and errors[True][1] <= 0.015
    assert errors[True][2] <= errors[False][2] + 1e-9        # no touchdown worse than the points' worst


def test_elbow_prior_is_the_gradient_of_its_penalty():
    from sprintblur.skeleton.fit import _elbow_prior
    from sprintblur.skeleton.model import F

    rng = np.random.default_rng(4)
    nf, nc, ng = len(FUNCTIONS), 12, 3
    coef0 = rng.normal(size=(nc, nf))
    mat, rhs = _elbow_prior(coef0, nf, nc, ng, 0.7)
    x = rng.normal(size=nf * nc + ng)

    def penalty(x):
        total = 0.0
        for tag in ("l", "r"):
            ua, fa = F[f"upper_arm_{tag}"], F[f"forearm_{tag}"]
            bend = np.median(coef0[:, fa] - coef0[:, ua])
            total += 0.5 * 0.7 * np.sum((x[fa * nc:(fa + 1) * nc] - x[ua * nc:(ua + 1) * nc] - bend) ** 2)
        return total

    eps = 1e-6
    fd = np.array([(penalty(x + eps * np.eye(len(x))[i]) - penalty(x - eps * np.eye(len(x))[i])) / (2 * eps)
                   for i in range(len(x))])
    assert np.allclose(mat @ x - rhs, fd, atol=1e-6)
    assert abs(penalty(x) - 0.5 * x @ (mat @ x) + rhs @ x - penalty(np.zeros_like(x))) < 1e-9
