"""Body mesh, sprint kinematics and the scan pattern of the simulator."""
import numpy as np
import pytest

from sprintblur.sim.body import SEGMENT_INDEX, SEGMENTS, build_body
from sprintblur.sim.kinematics import SprintKinematics, SprintParams
from sprintblur.sim.scan_pattern import ScanPattern, coverage


@pytest.fixture(scope="module")
def body():
    return build_body(1.75)


@pytest.fixture(scope="module")
def motion(body):
    kin = SprintKinematics(body)
    t = np.arange(0.0, 5.3, 0.001)
    rot, pos = kin.pose(t)
    return kin, t, rot, pos


def test_body_proportions(body):
    v, f, seg = body.rest_mesh()
    assert len(SEGMENTS) == 15 and len(f) > 5000
    assert v[:, 2].min() == pytest.approx(0.0, abs=0.01)
    assert v[:, 2].max() == pytest.approx(1.75, abs=0.01)
    width = v[:, 1].max() - v[:, 1].min()
    assert 0.40 < width < 0.55                      # shoulder/arm breadth
    assert 1.6 < body.surface_area() < 2.6          # about a person's skin area (overlaps included)
    # Closed, outward-facing segment meshes: positive volume by the divergence theorem.
    for s in range(body.n_segments):
        t = body.triangles(s)
        vol = np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6.0
        assert vol > 0, SEGMENTS[s]
    assert build_body(1.90).joint_rest[SEGMENT_INDEX["head"], 2] > body.joint_rest[SEGMENT_INDEX["head"], 2]
    with pytest.raises(ValueError):
        build_body(0.3)


def test_velocity_and_steps(motion):
    kin, t, rot, pos = motion
    p = kin.p
    v = np.gradient(pos[:, 0, 0], t)
    # Pelvis speed follows v_max (1 - exp(-t/tau)) (up to the small sway/oscillation).
    ref = p.v_max * (1 - np.exp(-t / p.tau))
    smooth = np.convolve(v, np.ones(221) / 221, mode="same")
    sel = (t > 0.5) & (t < 4.8)
    assert np.max(np.abs(smooth[sel] - ref[sel])) < 0.3
    assert kin.step_frequency(5.0) == pytest.approx(4.5, rel=0.05)
    assert kin.velocity(5.0) / kin.step_frequency(5.0) == pytest.approx(2.2, rel=0.05)
    assert kin.lean(0.0) == pytest.approx(45.0) and kin.lean(5.0) < 10.0


def test_feet_touch_and_leave_the_ground(motion, body):
    kin, t, rot, pos = motion
    lows = []
    for side in "lr":
        s = SEGMENT_INDEX[f"foot_{side}"]
        world = np.einsum("mij,vj->mvi", rot[::5, s], body.vertices[s]) + pos[::5, s][:, None]
        low = world[..., 2].min(axis=1)
        lows.append(low)
        assert low.min() > -0.01                    # never through the track
    lows = np.array(lows)
    contact = lows.min(axis=0) < 0.005
    late = t[::5] > 2.0
    # Both contact and flight phases at speed; flight roughly half of the time or more.
    assert 0.25 < contact[late].mean() < 0.6
    # Vertical oscillation of a few cm at top speed, lateral sway of a couple of cm.
    z = pos[t > 4.0, 0, 2]
    assert 0.02 < z.max() - z.min() < 0.09
    y = pos[t > 4.0, 0, 1]
    assert 0.02 < y.max() - y.min() < 0.08


def test_knee_drive_and_arm_swing(motion, body):
    kin, t, rot, pos = motion
    late = t > 3.0
    thigh = SEGMENT_INDEX["thigh_l"]
    shank = SEGMENT_INDEX["shank_l"]
    d_thigh = -rot[late, thigh][:, :, 2]            # thigh axis (rest: pointing down)
    d_shank = -rot[late, shank][:, :, 2]
    knee = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", d_thigh, d_shank), -1, 1)))
    assert knee.max() > 100 and knee.min() < 25
    hand = pos[late, SEGMENT_INDEX["hand_l"], 0] - pos[late, 0, 0]
    assert hand.max() - hand.min() > 0.4


def test_curve_and_drift(body):
    straight = SprintKinematics(body, SprintParams())
    curved = SprintKinematics(body, SprintParams(curve_radius=40.0))
    drift = SprintKinematics(body, SprintParams(drift=0.05))
    t = np.array([4.0])
    assert abs(straight.pose(t)[1][0, 0, 1]) < 0.05
    assert curved.pose(t)[1][0, 0, 1] > 1.0
    assert drift.pose(t)[1][0, 0, 1] == pytest.approx(0.05 * straight.distance(4.0), abs=0.05)
    with pytest.raises(ValueError):
        SprintParams(curve_radius=3.0)
    with pytest.raises(ValueError):
        SprintParams(tau=0.0)


def test_scan_pattern_fov_and_coverage():
    sp = ScanPattern()
    i = np.arange(240_000 // 10)
    h, v = sp.angles(i * 4167e-9, i % 6)
    assert np.all(np.abs(h) <= 7.25 + 1e-9) and np.all(np.abs(v) <= 8.1 + 1e-9)
    assert np.max(np.hypot(h / 7.25, v / 8.1)) > 0.97
    assert coverage(sp, 0.1, 0.2) > 0.99            # about 99.8 % of the FOV after 100 ms
    assert coverage(sp, 0.1, 0.2) > coverage(sp, 0.02, 0.2)
    d = sp.directions(i * 4167e-9, i % 6)
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0)
    # Non-repetitive: the pattern of the second 50 ms differs from the first.
    h2, v2 = sp.angles((i + 12000) * 4167e-9, i % 6)
    assert np.mean(np.hypot(h2 - h, v2 - v)) > 0.5


def test_culling_never_changes_a_hit(body):
    """The caster's sphere culling against a brute-force cast of every ray at its own time
    against every segment."""
    from sprintblur.sim.raycast import BodyCaster
    kin = SprintKinematics(body)
    caster = BodyCaster(body, kin)
    rng = np.random.default_rng(0)
    m = 4000
    times = 3.0 + np.sort(rng.uniform(0, 0.01, m))
    o = np.tile([-10.0, 0.0, 0.8], (m, 1))
    target = np.stack([kin.distance(times) + rng.uniform(-1, 1, m), rng.uniform(-0.6, 0.6, m),
                       rng.uniform(0, 1.9, m)], 1)
    d = target - o
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    (rng_c, seg_c, _, _), = caster.cast(o, [d], times)
    rot, pos = kin.pose(times)
    best = np.full(m, np.inf)
    for k in range(body.n_segments):
        ol = np.einsum("mji,mj->mi", rot[:, k], o - pos[:, k])
        dl = np.einsum("mji,mj->mi", rot[:, k], d)
        dist, _ = caster.meshes[k].cast(ol, dl)
        best = np.minimum(best, dist)
    assert np.isfinite(best).sum() > 500 and (~np.isfinite(best)).sum() > 500
    assert np.array_equal(np.isfinite(best), np.isfinite(rng_c))
    hit = np.isfinite(best)
    assert np.allclose(best[hit], rng_c[hit], atol=1e-5)
