"""Uniform cubic B-splines in time: the smooth functions the skeleton's joint angles and pelvis
track are made of (each value at time t is a weighted sum of 4 neighbouring coefficients)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Knots:
    """Knots every ``spacing`` seconds from ``start``: ``count`` coefficients cover [start, end]."""

    start: float
    spacing: float
    intervals: int

    @classmethod
    def covering(cls, t0: float, t1: float, spacing: float) -> "Knots":
        if not (np.isfinite(t0) and np.isfinite(t1) and t1 >= t0):
            raise ValueError(f"spline span must be finite and ordered, got {t0} .. {t1}")
        if not spacing > 0:
            raise ValueError(f"knot spacing must be positive, got {spacing}")
        n = max(1, int(np.ceil((t1 - t0) / spacing - 1e-9)))
        return cls(float(t0), float(spacing), n)

    @property
    def count(self) -> int:
        return self.intervals + 3

    @property
    def end(self) -> float:
        """The span's last time."""
        return self.start + self.spacing * self.intervals

    def basis(self, t):
        """(first coefficient index (n,), weights (n, 4)) at times t; clamped to the span."""
        u = (np.asarray(t, dtype=np.float64) - self.start) / self.spacing
        u = np.clip(u, 0.0, self.intervals - 1e-12)
        i = np.floor(u).astype(np.int64)
        f = u - i
        f2, f3 = f * f, f * f * f
        w = np.stack([(1 - f) ** 3, 3 * f3 - 6 * f2 + 4, -3 * f3 + 3 * f2 + 3 * f + 1, f3], axis=-1) / 6.0
        return i, w

    def derivative_basis(self, t):
        """As ``basis`` for the first time derivative (per second)."""
        u = (np.asarray(t, dtype=np.float64) - self.start) / self.spacing
        u = np.clip(u, 0.0, self.intervals - 1e-12)
        i = np.floor(u).astype(np.int64)
        f = u - i
        f2 = f * f
        w = np.stack([-3 * (1 - f) ** 2, 9 * f2 - 12 * f, -9 * f2 + 6 * f + 3, 3 * f2], axis=-1) / (6.0 * self.spacing)
        return i, w

    def evaluate(self, coef, t, derivative: bool = False):
        """Values (n, m) of the m functions whose coefficients are coef (count, m) at times t."""
        i, w = self.derivative_basis(t) if derivative else self.basis(t)
        c = np.asarray(coef)
        return np.einsum("nj,njm->nm", w, c[i[:, None] + np.arange(4)[None, :]])

    def fit(self, t, values, smooth: float = 1e-3, weights=None):
        """Coefficients (count, m) of the smoothing fit to values (n, m) at times t (second
        differences of the coefficients penalised by ``smooth`` per sample)."""
        t = np.asarray(t, dtype=np.float64)
        v = np.asarray(values, dtype=np.float64).reshape(t.size, -1)
        w = np.ones(t.size) if weights is None else np.asarray(weights, dtype=np.float64)
        i, b = self.basis(t)
        a = np.zeros((self.count, self.count))
        rhs = np.zeros((self.count, v.shape[1]))
        for j in range(4):
            np.add.at(rhs, i + j, (w * b[:, j])[:, None] * v)
            for k in range(4):
                np.add.at(a, (i + j, i + k), w * b[:, j] * b[:, k])
        d = np.diff(np.eye(self.count), 2, axis=0)
        a += smooth * max(float(w.sum()), 1.0) / self.count * d.T @ d + 1e-9 * np.eye(self.count)
        return np.linalg.solve(a, rhs)
