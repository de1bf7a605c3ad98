"""The continuous-time fit: every joint function is a cubic B-spline over the whole recording,
and every point is compared with the body posed at the point's own time. Iteratively
reweighted Gauss-Newton (Cauchy weights) on the spline coefficients and the runner's sizes,
each point re-assigned to its nearest segment between iterations, the coefficients' second
differences penalised (the smoothness that carries a joint through frames where it is hidden)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.linalg import cho_solve_banded, cholesky_banded

from .model import ANGLE_FUNCTIONS, F, FUNCTIONS, LIMB_SEGMENTS, PARAM_COUNT, RADIUS_KINDS, SIZE_NAMES, Shape, distances, jacobian, pose
from .splines import Knots


@dataclass
class FitSettings:
    knot_spacing: float = 0.025      # s
    iterations: int = 18
    points_per_frame: int = 400      # the fit's sample of each frame (every point is carried)
    scale: float = 0.02              # m: Cauchy scale of the residuals at the end ...
    scale_start: float = 0.15        # ... and at the start (wide first: a few far points of a limb
                                     # that the start put elsewhere still pull it over)
    outlier: float = 0.15            # m: points further than this from every segment are left out
    smooth_position: float = 30.0    # penalty on the pelvis coefficients' second differences (per m^2)
    smooth_angle: float = 0.05       # ... on the angles' (per rad^2)
    size_prior: float = 200.0        # pull of the sizes towards the anthropometric ones (per m^2)
    lateral_prior: float = 200.0
    radius_prior: float = 2000.0
    depth_prior: float = 200.0
    radius_relief: float = 1.0        # the trunk's and legs' radii held this much less firmly
    damping: float = 1e-3
    elbow_prior: float = 0.003       # pull of the elbows' flexion to its median (per rad^2 a coefficient)


@dataclass
class Fit:
    knots: Knots
    coef: np.ndarray                 # (knots.count, len(FUNCTIONS))
    shape: Shape
    segment: np.ndarray              # (n,) index into model.SEGMENTS of each point, -1 left out
    residual: np.ndarray             # (n,) signed distance to that segment's surface
    history: list                    # robust cost per iteration
    heading: object = None           # heading.Heading: the model is posed in its straightened frame

    def values(self, t, derivative: bool = False):
        return self.knots.evaluate(self.coef, t, derivative)

    def pose(self, t):
        return pose(self.shape, self.values(np.atleast_1d(t)))


def _penalty(count: int, weights) -> sp.csr_matrix:
    d = sp.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(count - 2, count))
    dtd = (d.T @ d).tocsr()
    return sp.block_diag([w * dtd for w in weights], format="csr")


def solve_banded_with_globals(a, rhs, nf: int, nc: int) -> np.ndarray:
    """Solve the normal equations a x = rhs (symmetric positive definite). The unknowns are nf
    spline functions of nc coefficients (function-major) and then a few global ones. Ordered by
    time instead, the splines' block is a band (4 coefficients a point, nf functions): a banded
    Cholesky for it and a Schur complement for the globals, far cheaper than a general sparse
    factorisation."""
    nt = nf * nc
    f, c = np.divmod(np.arange(nt), nc)
    perm = c * nf + f                              # function-major -> time-major index
    a = a.tocsr()
    att = a[:nt, :nt].tocoo()
    atg = a[:nt, nt:].toarray()
    agg = a[nt:, nt:].toarray()
    i, j = perm[att.row], perm[att.col]
    up = i <= j
    u = 4 * nf - 1
    ab = np.zeros((u + 1, nt))
    np.add.at(ab, (u + i[up] - j[up], j[up]), att.data[up])
    chol = cholesky_banded(ab, lower=False)
    rt = np.empty(nt)
    rt[perm] = rhs[:nt]
    tg = np.empty_like(atg)
    tg[perm] = atg
    sol = cho_solve_banded((chol, False), np.column_stack([rt, tg]))
    inv_r, inv_g = sol[:, 0], sol[:, 1:]
    if agg.size:
        schur = agg - tg.T @ inv_g
        xg = np.linalg.solve(schur, rhs[nt:] - tg.T @ inv_r)
        xt = inv_r - inv_g @ xg
    else:
        xg, xt = np.zeros(0), inv_r
    return np.concatenate([xt[perm], xg])


def _elbow_prior(coef0, nf: int, nc: int, n_global: int, weight: float):
    """A weak pull of each elbow's flexion (forearm minus upper-arm angle) towards its median
    over the run from the start: a sprinter's elbow angle changes far less than the shoulder's,
    and it is what carries an arm hidden in front of the trunk. (A quadratic penalty: its matrix
    and the constant part of its gradient.)"""
    n = nf * nc + n_global
    rows, cols, vals = [], [], []
    rhs = np.zeros(n)
    for tag in ("l", "r"):
        ua, fa = F[f"upper_arm_{tag}"], F[f"forearm_{tag}"]
        bend = float(np.median(coef0[:, fa] - coef0[:, ua]))
        iu, jf = ua * nc + np.arange(nc), fa * nc + np.arange(nc)
        rows += [jf, iu, jf, iu]
        cols += [jf, iu, iu, jf]
        vals += [np.full(nc, weight), np.full(nc, weight), np.full(nc, -weight), np.full(nc, -weight)]
        rhs[jf] += weight * bend
        rhs[iu] -= weight * bend
    mat = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    return mat, rhs


def assign(shape: Shape, ps, q, outlier: float):
    dist = distances(shape, ps, q)
    seg = np.argmin(np.abs(dist), axis=1)
    far = np.abs(dist[np.arange(len(q)), seg]) > outlier
    seg[far] = -1
    return seg


def fit(points, times, knots: Knots, coef0, shape: Shape, settings: FitSettings = FitSettings()) -> Fit:
    q = np.asarray(points, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    coef = np.array(coef0, dtype=np.float64)
    nf, nc = len(FUNCTIONS), knots.count
    prior = shape.params()
    sizes = prior.copy()
    i0, basis = knots.basis(t)
    smooth = [settings.smooth_position] * 3 + [settings.smooth_angle] * len(ANGLE_FUNCTIONS)
    pen = _penalty(nc, smooth)
    size_w = np.array([settings.size_prior] * len(SIZE_NAMES) + [settings.lateral_prior] * len(LIMB_SEGMENTS)
                      + [settings.radius_prior * (1.0 if k in ("upper_arm", "forearm", "head") else settings.radius_relief)
                         for k in RADIUS_KINDS] + [settings.depth_prior])
    elbow_pen, elbow_rhs = _elbow_prior(coef0, nf, nc, PARAM_COUNT, settings.elbow_prior)
    history = []
    seg = np.zeros(len(q), dtype=np.int64)
    r = np.zeros(len(q))
    cur = shape
    scales = np.geomspace(settings.scale_start, settings.scale, settings.iterations)
    for it in range(settings.iterations):
        sigma = float(scales[it])
        cur = shape.with_params(sizes)
        vals = knots.evaluate(coef, t)
        ps = pose(cur, vals)
        seg = assign(cur, ps, q, max(settings.outlier, 3.0 * sigma))
        use = seg >= 0
        qs, ss = q[use], seg[use]
        sub = type(ps)({k: v[use] for k, v in ps.joint.items()}, ps.trunk_dir[use],
                       {k: v[use] for k, v in ps.seg_start.items()}, {k: v[use] for k, v in ps.seg_end.items()},
                       {k: v[use] for k, v in ps.pivot.items()})
        r, g, gs = jacobian(cur, sub, vals[use], qs, ss)
        w = 1.0 / (1.0 + (r / sigma) ** 2)
        history.append(float(np.sum(np.log1p((r / sigma) ** 2))))
        m = len(qs)
        rows = np.repeat(np.arange(m), nf * 4)
        cols = (np.arange(nf)[None, :, None] * nc + i0[use][:, None, None] + np.arange(4)[None, None, :]).reshape(-1)
        vals_j = (g[:, :, None] * basis[use][:, None, :]).reshape(-1)
        keep = vals_j != 0.0
        jf = sp.csr_matrix((vals_j[keep], (rows[keep], cols[keep])), shape=(m, nf * nc))
        jg = sp.csr_matrix(gs)
        jac = sp.hstack([jf, jg], format="csr")
        wj = jac.multiply(w[:, None]).tocsr()
        a = (jac.T @ wj).tocsr()
        rhs = wj.T @ r
        x = np.concatenate([coef.T.reshape(-1), sizes])
        reg = sp.block_diag([pen, sp.diags(size_w)], format="csr")
        target = np.concatenate([np.zeros(nf * nc), prior])
        a = a + reg + elbow_pen
        rhs = rhs + reg @ (x - target) + elbow_pen @ x - elbow_rhs
        diag = a.diagonal()
        a = a + sp.diags(settings.damping * diag + 1e-9)
        step = solve_banded_with_globals(a, rhs, nf, nc)
        x = x - step
        coef = x[: nf * nc].reshape(nf, nc).T.copy()
        sizes = x[nf * nc:]
    cur = shape.with_params(sizes)
    full_r = np.full(len(q), np.nan)
    full_r[seg >= 0] = r
    return Fit(knots, coef, cur, seg, full_r, history)
