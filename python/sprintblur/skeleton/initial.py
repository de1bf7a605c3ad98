"""A first pose in every frame, found without any prior pose (no truth, no previous frame):
exhaustive searches over a coarse grid of the trunk's and each limb's angles, scored by how
well the points of the frame (the body's own motion taken out, so all at the frame's time)
fit the model's surface. The fit over the whole recording starts from these."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .model import FUNCTIONS, F, Shape, direction

TRUNCATE = 0.06        # m: a point further from the model counts as this far (another part)
_DEG = np.pi / 180.0


def estimate_stature(frames) -> float:
    """The stature (m) from the heads' tops: the highest points of the upright frames (a runner
    leans and bends the knees, a few percent below standing)."""
    tops = [float(np.percentile(q[:, 2], 99.5)) for q in frames if len(q) >= 50]
    if not tops:
        raise ValueError("too few runner points to estimate the stature (give it)")
    return float(np.clip(np.percentile(tops, 85) / 0.97, 1.2, 2.2))


def _capsule_distance(q, a, b, r0, r1):
    """Signed distance (H, n) of points q (n, 3) to capsules a -> b (H, 3), tapered r0 -> r1."""
    ab = b - a
    rel = q[None, :, :] - a[:, None, :]
    s = np.clip(np.einsum("hnj,hj->hn", rel, ab) / np.maximum(np.einsum("hj,hj->h", ab, ab), 1e-12)[:, None], 0, 1)
    d = rel - s[:, :, None] * ab[:, None, :]
    return np.sqrt(np.einsum("hnj,hnj->hn", d, d)) - (r0 + s * (r1 - r0))


def _score(dist, coverage=None):
    """Robust fit cost of each hypothesis from (H, n) distances (and the model's own coverage)."""
    c = np.minimum(dist ** 2, TRUNCATE ** 2).sum(axis=1)
    return c if coverage is None else c + coverage


def _coverage(tree, a, b, radius, weight):
    """How much of each hypothesis' segment a -> b (H, 3) lies where no point is: samples on the
    side facing the sensor (-x), their truncated distance to the nearest point."""
    if tree is None:
        return 0.0
    s = np.linspace(0.15, 0.95, 6)
    pts = a[:, None, :] + s[None, :, None] * (b - a)[:, None, :]
    pts[..., 0] -= radius
    d, _ = tree.query(pts.reshape(-1, 3), distance_upper_bound=TRUNCATE)
    d = np.minimum(d, TRUNCATE).reshape(pts.shape[:2])
    return weight * (d ** 2).sum(axis=1)


def _trunk_head_distance(q, shape: Shape, base, up):
    """(H, n) distance of points q to the trunk sheet and head of H placements (pelvis base (H, 3),
    trunk direction up (H, 3))."""
    a = base - shape.pelvis_drop * up
    b = base + shape.trunk * up
    ry = np.clip(q[None, :, 1] - base[:, None, 1], -shape.trunk_half_width, shape.trunk_half_width)
    rel = q[None] - a[:, None]
    ab = b - a
    s = np.clip(np.einsum("hnj,hj->hn", rel, ab) / np.einsum("hj,hj->h", ab, ab)[:, None], 0, 1)
    d = rel - s[:, :, None] * ab[:, None, :]
    d[..., 1] -= ry
    trunk_d = np.sqrt(np.einsum("hnj,hnj->hn", d, d)) - shape.radius["trunk"][0]
    head = b + shape.head_offset * up
    head_d = np.linalg.norm(q[None] - head[:, None], axis=2) - shape.radius["head"][0]
    return np.minimum(np.abs(trunk_d), np.abs(head_d))


def _trunk(q, shape: Shape):
    """(pelvis x, pelvis z, trunk lean) of the best trunk-and-head placement."""
    h = shape.stature
    rt = shape.radius["trunk"][0]
    upper = q[q[:, 2] > 0.35 * h]
    if len(upper) < 10:
        upper = q
    if len(upper) > 150:
        upper = upper[np.linspace(0, len(upper) - 1, 150).astype(int)]
    x0 = float(np.median(upper[:, 0])) + rt
    y0 = float(np.median(q[:, 1]))

    def search(xs, zs, ths):
        X, Z, T = (a.ravel() for a in np.meshgrid(xs, zs, ths, indexing="ij"))
        up = np.stack([np.sin(T), np.zeros_like(T), np.cos(T)], axis=1)
        base = np.stack([X, np.full_like(X, y0), Z], axis=1)
        best = int(np.argmin(_score(_trunk_head_distance(upper, shape, base, up))))
        return float(X[best]), float(Z[best]), float(T[best])

    # Coarse over the whole range, then fine around the best.
    x, z, th = search(x0 + np.arange(-0.30, 0.301, 0.06), h * np.arange(0.30, 0.61, 0.04), np.arange(-10, 75, 10) * _DEG)
    x, z, th = search(x + np.arange(-0.06, 0.061, 0.02), z + h * np.arange(-0.04, 0.041, 0.01),
                      th + np.arange(-10, 10.1, 2.5) * _DEG)
    return x, z, th


def _limb_cost(q, tree, root, lengths, radii, P, D, tail):
    a = np.broadcast_to(root, (P.size, 3))
    mid = a + lengths[0] * direction(P)
    end = mid + lengths[1] * direction(D)
    dist = np.minimum(np.abs(_capsule_distance(q, a, mid, *radii[0])), np.abs(_capsule_distance(q, mid, end, *radii[1])))
    if tail is not None:   # the foot, roughly square to the shank
        toe = end + tail[0] * direction(D + tail[1])
        dist = np.minimum(dist, np.abs(_capsule_distance(q, end, toe, *tail[2])))
    return _score(dist, _coverage(tree, a, mid, radii[0][0], 0.5) + _coverage(tree, mid, end, radii[1][0], 0.5))


def _limb(q, tree, root, lengths, radii, prox_range, bend_range, bend_sign, tail=None):
    """(proximal angle, distal angle) of a two-segment limb hanging from ``root`` (3,): a coarse
    grid of proximal angles and bends (distal = proximal + bend_sign * bend), then a fine one
    around the best."""
    best_p, best_b = None, None
    for step_p, step_b, span in ((10.0, 16.0, None), (2.5, 4.0, (10.0, 16.0))):
        if span is None:
            pg = np.arange(prox_range[0], prox_range[1] + 1e-9, step_p) * _DEG
            bg = np.arange(bend_range[0], bend_range[1] + 1e-9, step_b) * _DEG
        else:
            pg = best_p + np.arange(-span[0], span[0] + 1e-9, step_p) * _DEG
            bg = np.clip(best_b + np.arange(-span[1], span[1] + 1e-9, step_b) * _DEG,
                         bend_range[0] * _DEG, bend_range[1] * _DEG)
        P, B = (g.ravel() for g in np.meshgrid(pg, bg, indexing="ij"))
        k = int(np.argmin(_limb_cost(q, tree, root, lengths, radii, P, P + bend_sign * B, tail)))
        best_p, best_b = float(P[k]), float(B[k])
    return best_p, best_p + bend_sign * best_b


def _foot(q, ankle, shank_angle, length, radii):
    grid = shank_angle + np.arange(40, 181, 10) * _DEG
    toe = ankle[None] + length * direction(grid)
    dist = np.abs(_capsule_distance(q, np.broadcast_to(ankle, toe.shape), toe, *radii))
    return float(grid[int(np.argmin(_score(dist)))])


def frame_pose(q, shape: Shape):
    """The function values (len(FUNCTIONS),) of the best coarse pose of one frame's points q (n, 3)
    (all at one time), and the number of points found for each limb."""
    v = np.zeros(len(FUNCTIONS))
    support = {}
    px, pz, th = _trunk(q, shape)
    py = float(np.median(q[:, 1]))
    v[:4] = px, py, pz, th
    up = np.array([np.sin(th), 0.0, np.cos(th)])
    pel = np.array([px, py, pz])
    # What the trunk and head explain is no limb's.
    q = q[_trunk_head_distance(q, shape, pel[None], up[None])[0] > 0.03]
    leg_grid, knee_grid = (-70.0, 120.0), (0.0, 160.0)     # degrees
    arm_grid, elbow_grid = (-80.0, 100.0), (0.0, 150.0)
    R = shape.radius
    for side, tag in ((1.0, "l"), (-1.0, "r")):
        lateral = side * (q[:, 1] - py)
        leg = q[(lateral > 0.0) & (q[:, 2] < pz - 0.5 * shape.pelvis_drop)]
        hip = pel + side * shape.hip_half * np.array([0.0, 1.0, 0.0])
        support[f"leg_{tag}"] = len(leg)
        if len(leg) >= 8:
            sub = leg if len(leg) <= 250 else leg[np.linspace(0, len(leg) - 1, 250).astype(int)]
            th_a, sh_a = _limb(sub, cKDTree(leg), hip, (shape.thigh, shape.shank), (R["thigh"], R["shank"]),
                               leg_grid, knee_grid, -1.0, tail=(shape.foot, 95 * _DEG, R["foot"]))
            ankle = hip + shape.thigh * direction(th_a) + shape.shank * direction(sh_a)
            v[F[f"thigh_{tag}"]], v[F[f"shank_{tag}"]] = th_a, sh_a
            v[F[f"foot_{tag}"]] = _foot(sub, ankle, sh_a, shape.foot, R["foot"])
        else:
            v[F[f"thigh_{tag}"]] = v[F[f"shank_{tag}"]] = np.nan
            v[F[f"foot_{tag}"]] = np.nan
        shoulder = pel + (shape.trunk - shape.shoulder_drop) * up + side * shape.shoulder_half * np.array([0, 1.0, 0])
        arm = q[(lateral > 0.6 * shape.shoulder_half) & (q[:, 2] > pz - 0.15)
                & (np.linalg.norm(q - shoulder, axis=1) < shape.upper_arm + shape.forearm + shape.hand)]
        support[f"arm_{tag}"] = len(arm)
        if len(arm) >= 6:
            sub = arm if len(arm) <= 200 else arm[np.linspace(0, len(arm) - 1, 200).astype(int)]
            ua, fa = _limb(sub, cKDTree(arm), shoulder, (shape.upper_arm, shape.forearm + shape.hand),
                           (R["upper_arm"], R["forearm"]), arm_grid, elbow_grid, 1.0)
            v[F[f"upper_arm_{tag}"]], v[F[f"forearm_{tag}"]] = ua, fa
        else:
            v[F[f"upper_arm_{tag}"]] = v[F[f"forearm_{tag}"]] = np.nan
    return v, support


def initial_values(frames, shape: Shape):
    """(F, len(FUNCTIONS)) coarse poses of all frames, gaps (NaN) filled from the neighbours,
    single-frame flips removed by a running median of three."""
    vals = np.array([frame_pose(q, shape)[0] if len(q) >= 20 else np.full(len(FUNCTIONS), np.nan) for q in frames])
    for j in range(vals.shape[1]):
        col = vals[:, j]
        ok = np.isfinite(col)
        if not ok.any():
            col[:] = 0.0
            continue
        idx = np.arange(len(col))
        col[~ok] = np.interp(idx[~ok], idx[ok], col[ok])
        if j >= 3 and len(col) >= 3:
            med = np.median(np.stack([np.r_[col[0], col[:-1]], col, np.r_[col[1:], col[-1]]]), axis=0)
            col[:] = med
    return vals
