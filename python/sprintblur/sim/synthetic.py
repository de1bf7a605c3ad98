"""A quick runner-like point stream: a segmented body (ellipsoids and capsules) posed by simple
sprint kinematics, sampled point by point in time so that it carries real motion blur.

It is the stand-in used by tests and benchmarks that need runner-shaped clouds fast; the
physically faithful recording is the simulator's (`sprintblur.sim`). Like the simulator it is
ground truth, so its forward motion is written here, not taken from the estimators' model.
"""
from __future__ import annotations

import numpy as np


def sprint_distance(t, v_max, tau, t_start):
    """The truth's forward motion: v_max (1 - exp(-(t - t_start)/tau)) integrated from t_start."""
    s = np.maximum(np.asarray(t, dtype=np.float64) - t_start, 0.0)
    return v_max * (s + tau * np.expm1(-s / tau))

# (name, parent joint or None, length, radius): limbs as capsules hanging from joints.
_HIP_Y, _SHOULDER_Y = 0.09, 0.19


def _limb_angles(t, step_freq):
    """Leg and arm swing (radians) for left/right; legs swing opposite to the arm on each side."""
    phase = np.pi * step_freq * t  # one stride = two steps
    leg = 0.75 * np.sin(phase)
    arm = 0.8 * np.sin(phase)
    return leg, arm


def _sample_capsules(rng, t, centres_a, centres_b, radius, facing):
    """One surface point per time on the capsule a(t)-b(t) of the given radius."""
    u = rng.random(t.size)
    psi = rng.uniform(0, 2 * np.pi, t.size)
    axis = centres_b - centres_a
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    # A unit vector not parallel to the axis, then an orthonormal frame around it.
    helper = np.where(np.abs(axis[:, [1]]) < 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(axis, e1)
    normal = np.cos(psi)[:, None] * e1 + np.sin(psi)[:, None] * e2
    if facing is not None:  # keep the side a sensor behind the runner sees
        normal = np.where((normal @ facing)[:, None] > 0, -normal, normal)
    return centres_a + u[:, None] * (centres_b - centres_a) + radius * normal


def _body_points(rng, t, x0, lateral, step_freq, lean):
    """Surface points of the posed body at times t (one point per time), track axes."""
    n = t.size
    segment = rng.choice(7, size=n, p=[0.06, 0.30, 0.10, 0.14, 0.14, 0.13, 0.13])
    side = np.where(rng.random(n) < 0.5, 1.0, -1.0)
    leg, arm = _limb_angles(t, step_freq)
    bounce = 0.03 * np.cos(2 * np.pi * step_freq * t)
    hip = np.stack([x0, lateral + side * _HIP_Y, 0.92 + bounce], axis=1)
    # Trunk leans forward by `lean` radians around the hips.
    trunk_dir = np.stack([np.sin(lean), np.zeros(n), np.cos(lean)], axis=1)
    neck = np.stack([x0, lateral, 0.92 + bounce], axis=1) + 0.55 * trunk_dir
    shoulder = neck + np.stack([np.zeros(n), side * _SHOULDER_Y, -0.05 * np.ones(n)], axis=1)
    s = side * 1.0
    leg_a, arm_a = s * leg, -s * arm
    knee = hip + 0.45 * np.stack([np.sin(leg_a), np.zeros(n), -np.cos(leg_a)], axis=1)
    shin_a = leg_a - 0.6 * (1 + np.sin(leg_a + 0.5))  # the knee flexes most behind the body
    foot = knee + 0.45 * np.stack([np.sin(shin_a), np.zeros(n), -np.cos(shin_a)], axis=1)
    elbow = shoulder + 0.3 * np.stack([np.sin(arm_a), np.zeros(n), -np.cos(arm_a)], axis=1)
    hand = elbow + 0.28 * np.stack([np.sin(arm_a + 1.2), np.zeros(n), -np.cos(arm_a + 1.2)], axis=1)
    facing = np.array([-1.0, 0.0, 0.0])
    out = np.empty((n, 3))
    pelvis = np.stack([x0, lateral, 0.92 + bounce], axis=1)
    specs = [  # segment id: (a, b, radius)
        (neck + 0.08 * trunk_dir, neck + 0.30 * trunk_dir, 0.095),   # head
        (pelvis + 0.05 * trunk_dir, neck - 0.02 * trunk_dir, 0.15),   # torso
        (pelvis - 0.02 * trunk_dir, pelvis + 0.12 * trunk_dir, 0.14),  # pelvis
        (hip, knee, 0.075), (knee, foot, 0.05), (shoulder, elbow, 0.045), (elbow, hand, 0.038),
    ]
    for sid, (a, b, r) in enumerate(specs):
        m = segment == sid
        if m.any():
            out[m] = _sample_capsules(rng, t[m], a[m], b[m], r, facing)
    return out


def runner_stream(duration: float = 5.3, seed: int = 0, v_max: float = 10.0, tau: float = 1.2,
                  sensor_distance: float = 10.0, points_at_10m: float = 40000.0, noise: float = 0.01,
                  outlier_fraction: float = 0.01, sway: float = 0.03):
    """(points (N, 3), times (N,)) of a runner starting at x = 0, seen from x = -sensor_distance.

    The point rate falls with the square of the range, as a fixed-angle scanner sees it.
    """
    rng = np.random.default_rng(seed)
    # Draw times from a rate proportional to 1 / range^2 by thinning a uniform stream.
    peak_rate = points_at_10m * (10.0 / sensor_distance) ** 2
    t = np.sort(rng.uniform(0, duration, rng.poisson(peak_rate * duration)))
    x0 = sprint_distance(t, v_max, tau, 0.0)
    keep = rng.random(t.size) < (sensor_distance / (sensor_distance + x0)) ** 2
    t, x0 = t[keep], x0[keep]
    v = v_max * -np.expm1(-t / tau)
    step_freq = 2.5 + 2.0 * (v / v_max)
    lean = np.deg2rad(45.0 - 35.0 * (v / v_max))
    lateral = sway * np.sin(np.pi * step_freq * t)
    pts = _body_points(rng, t, x0, lateral, step_freq, lean)
    pts += rng.normal(0, noise, pts.shape)
    n_out = int(outlier_fraction * t.size)
    if n_out:
        idx = rng.choice(t.size, n_out, replace=False)
        pts[idx] += rng.normal(0, 0.4, (n_out, 3))
    return pts, t


def runner_like_cloud(n_points: int, seed: int = 0, speed: float = 8.0, frame_duration: float = 0.05,
                      points_per_runner: int = 2000) -> np.ndarray:
    """One blurred frame of about ``n_points`` points at constant surface density: above
    ``points_per_runner`` points, more runners stand side by side, 1.2 m apart."""
    rng = np.random.default_rng(seed)
    n_runners = max(1, int(round(n_points / points_per_runner)))
    t = np.sort(rng.uniform(0, frame_duration, n_points))
    runner = rng.integers(0, n_runners, n_points)
    x0 = 20.0 + speed * t
    lateral = 1.2 * (runner - (n_runners - 1) / 2.0)
    n = n_points
    pts = _body_points(rng, t, x0, lateral, np.full(n, 4.5), np.full(n, np.deg2rad(12.0)))
    return pts + rng.normal(0, 0.01, pts.shape)


def scene_stream(duration: float = 5.3, seed: int = 0, background_points: int = 150000, **runner_kwargs):
    """The runner of ``runner_stream`` in a small static scene: ground, a pole and a fence.

    Returns (points, times, is_runner), sorted by time.
    """
    rng = np.random.default_rng(seed)
    pts, t = runner_stream(duration=duration, seed=seed, **runner_kwargs)
    tb = rng.uniform(0, duration, background_points)
    kind = rng.integers(0, 3, tb.size)
    bg = np.stack([rng.uniform(-5, 60, tb.size), rng.uniform(-3, 3, tb.size), rng.normal(0, 0.01, tb.size)], 1)
    pole, fence = kind == 1, kind == 2
    bg[pole] = np.stack([rng.normal(30, 0.05, pole.sum()), rng.normal(2.0, 0.05, pole.sum()),
                         rng.uniform(0, 2, pole.sum())], 1)
    bg[fence] = np.stack([rng.uniform(0, 60, fence.sum()), np.full(fence.sum(), -3.5),
                          rng.uniform(0, 1.2, fence.sum())], 1)
    all_pts = np.concatenate([pts, bg])
    all_t = np.concatenate([t, tb])
    label = np.concatenate([np.ones(t.size, bool), np.zeros(tb.size, bool)])
    order = np.argsort(all_t, kind="stable")
    return all_pts[order], all_t[order], label[order]
