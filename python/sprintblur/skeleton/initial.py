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
COARSE = (7.5, 12.0)   # degrees: the limbs' first grid (proximal angle, bend), refined around its minima
CANDIDATES = 5         # distinct placements of each limb a frame keeps for the pass over time
DISTINCT = 20.0        # degrees apart (either angle) for two placements to be distinct
STEP_SIGMA = 25.0      # degrees: a limb's typical turn from one frame to the next ...
STEP_WEIGHT = 0.3      # ... costs this much (against the share of points a placement leaves unexplained)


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
    fwd = np.stack([up[:, 2], np.zeros(len(up)), -up[:, 0]], axis=1)
    a = base - shape.pelvis_drop * up - shape.buttock * fwd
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


def _limb(q, tree, root, lengths, radii, prox_range, bend_range, bend_sign, tail=None, keep: int = CANDIDATES):
    """Up to ``keep`` distinct placements [(proximal angle, distal angle, cost)] of a two-segment
    limb hanging from ``root`` (3,), best first: a coarse grid of proximal angles and bends
    (distal = proximal + bend_sign * bend), its distinct minima each refined on a fine grid.
    The cost is the share of the points badly explained (0 all fit, 1 none)."""
    pg = np.arange(prox_range[0], prox_range[1] + 1e-9, COARSE[0]) * _DEG
    bg = np.arange(bend_range[0], bend_range[1] + 1e-9, COARSE[1]) * _DEG
    P, B = (g.ravel() for g in np.meshgrid(pg, bg, indexing="ij"))
    cost = _limb_cost(q, tree, root, lengths, radii, P, P + bend_sign * B, tail)
    seeds = []
    for k in np.argsort(cost):
        if all(abs(P[k] - p) > DISTINCT * _DEG or abs(B[k] - b) > DISTINCT * _DEG for p, b in seeds):
            seeds.append((P[k], B[k]))
            if len(seeds) == keep:
                break
    norm = max(len(q), 1) * TRUNCATE ** 2
    out = []
    for p0, b0 in seeds:
        fp = p0 + np.arange(-COARSE[0], COARSE[0] + 1e-9, 2.5) * _DEG
        fb = np.clip(b0 + np.arange(-COARSE[1], COARSE[1] + 1e-9, 4.0) * _DEG, bend_range[0] * _DEG,
                     bend_range[1] * _DEG)
        FP, FB = (g.ravel() for g in np.meshgrid(fp, fb, indexing="ij"))
        c = _limb_cost(q, tree, root, lengths, radii, FP, FP + bend_sign * FB, tail)
        k = int(np.argmin(c))
        out.append((float(FP[k]), float(FP[k] + bend_sign * FB[k]), float(c[k]) / norm))
    return sorted(out, key=lambda x: x[2])


def _foot(q, ankle, shank_angle, length, radii):
    grid = shank_angle + np.arange(40, 181, 10) * _DEG
    toe = ankle[None] + length * direction(grid)
    dist = np.abs(_capsule_distance(q, np.broadcast_to(ankle, toe.shape), toe, *radii))
    return float(grid[int(np.argmin(_score(dist)))])


def frame_pose(q, shape: Shape):
    """The function values (len(FUNCTIONS),) of the best coarse pose of one frame's points q (n, 3)
    (all at one time), and the number of points found for each limb."""
    v = np.zeros(len(FUNCTIONS))
    support, cands = {}, {}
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
            found = _limb(sub, cKDTree(leg), hip, (shape.thigh, shape.shank), (R["thigh"], R["shank"]),
                          leg_grid, knee_grid, -1.0, tail=(shape.foot, 95 * _DEG, R["foot"]))
            cands[f"leg_{tag}"] = [(th_a, sh_a, c, _foot(sub, hip + shape.thigh * direction(th_a) + shape.shank
                                                         * direction(sh_a), sh_a, shape.foot, R["foot"]))
                                   for th_a, sh_a, c in found]
            th_a, sh_a, _, ft_a = cands[f"leg_{tag}"][0]
            v[F[f"thigh_{tag}"]], v[F[f"shank_{tag}"]], v[F[f"foot_{tag}"]] = th_a, sh_a, ft_a
        else:
            v[F[f"thigh_{tag}"]] = v[F[f"shank_{tag}"]] = np.nan
            v[F[f"foot_{tag}"]] = np.nan
        shoulder = pel + (shape.trunk - shape.shoulder_drop) * up + side * shape.shoulder_half * np.array([0, 1.0, 0])
        arm = q[(lateral > 0.6 * shape.shoulder_half) & (q[:, 2] > pz - 0.15)
                & (np.linalg.norm(q - shoulder, axis=1) < shape.upper_arm + shape.forearm + shape.hand)]
        support[f"arm_{tag}"] = len(arm)
        if len(arm) >= 6:
            sub = arm if len(arm) <= 200 else arm[np.linspace(0, len(arm) - 1, 200).astype(int)]
            cands[f"arm_{tag}"] = _limb(sub, cKDTree(arm), shoulder, (shape.upper_arm, shape.forearm + shape.hand),
                                        (R["upper_arm"], R["forearm"]), arm_grid, elbow_grid, 1.0)
            v[F[f"upper_arm_{tag}"]], v[F[f"forearm_{tag}"]] = cands[f"arm_{tag}"][0][:2]
        else:
            v[F[f"upper_arm_{tag}"]] = v[F[f"forearm_{tag}"]] = np.nan
    return v, support, cands


def _best_path(options):
    """Per frame, the index of the chosen placement: the sequence of least total cost, each
    frame's placement cost plus the turn from the previous chosen placement (a Viterbi pass).
    options: per frame a list of (proximal, distal, cost, ...), empty where the limb was unseen."""
    frames = [k for k, o in enumerate(options) if o]
    if not frames:
        return {}
    sig = STEP_SIGMA * _DEG
    total = np.array([o[2] for o in options[frames[0]]])
    back = []
    for prev, cur in zip(frames[:-1], frames[1:]):
        a = np.array([o[:2] for o in options[prev]])
        b = np.array([o[:2] for o in options[cur]])
        gap = cur - prev
        turn = (((b[None, :, :] - a[:, None, :]) / sig) ** 2).sum(axis=2) / gap
        step = total[:, None] + STEP_WEIGHT * turn
        back.append(np.argmin(step, axis=0))
        total = step.min(axis=0) + np.array([o[2] for o in options[cur]])
    pick = {frames[-1]: int(np.argmin(total))}
    for i in range(len(frames) - 1, 0, -1):
        pick[frames[i - 1]] = int(back[i - 1][pick[frames[i]]])
    return pick


def initial_values(frames, shape: Shape):
    """(F, len(FUNCTIONS)) coarse poses of all frames: each limb's placements chosen over time
    by ``_best_path``, gaps (NaN) filled from the neighbours."""
    found = [frame_pose(q, shape) if len(q) >= 20 else (np.full(len(FUNCTIONS), np.nan), {}, {}) for q in frames]
    vals = np.array([f[0] for f in found])
    for limb, names in (("leg", ("thigh", "shank", "foot")), ("arm", ("upper_arm", "forearm"))):
        for tag in ("l", "r"):
            options = [f[2].get(f"{limb}_{tag}", []) for f in found]
            for k, i in _best_path(options).items():
                choice = options[k][i]
                vals[k, F[f"{names[0]}_{tag}"]], vals[k, F[f"{names[1]}_{tag}"]] = choice[0], choice[1]
                if len(names) == 3:
                    vals[k, F[f"{names[2]}_{tag}"]] = choice[3]
    for j in range(vals.shape[1]):
        col = vals[:, j]
        ok = np.isfinite(col)
        if not ok.any():
            col[:] = 0.0
            continue
        idx = np.arange(len(col))
        col[~ok] = np.interp(idx[~ok], idx[ok], col[ok])
    return vals
