"""Torch front ends of the C++ grouping kernels (farthest-point sampling, ball query).

The kernels take float32 CPU tensors, run without the GIL and split the batch over threads;
indices carry no gradient, so they sit outside autograd. Pure-PyTorch versions of both
(`*_torch`) are kept as references for tests and benchmarks.
"""
from __future__ import annotations

import numpy as np
import torch

from .. import _core


def _as_batch(xyz: torch.Tensor, name: str) -> np.ndarray:
    if not isinstance(xyz, torch.Tensor):
        raise ValueError(f"{name} must be a torch.Tensor, got {type(xyz).__name__}")
    if xyz.dim() != 3 or xyz.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (batch, n, 3), got {tuple(xyz.shape)}")
    if xyz.device.type != "cpu":
        raise ValueError(f"{name} must be on the CPU, got device {xyz.device}")
    return xyz.detach().to(torch.float32).contiguous().numpy()


def farthest_point_sample(xyz: torch.Tensor, m: int, start: torch.Tensor | None = None,
                          threads: int = 0) -> torch.Tensor:
    """Indices (batch, m) of m farthest points per cloud; the first pick is start[b] (default 0)."""
    pts = _as_batch(xyz, "xyz")
    st = None if start is None else np.ascontiguousarray(torch.as_tensor(start).cpu().numpy(), dtype=np.int64)
    return torch.from_numpy(_core.farthest_point_sample(pts, int(m), st, int(threads)))


def ball_query(xyz: torch.Tensor, centers: torch.Tensor, radius: float, k: int, threads: int = 0) -> torch.Tensor:
    """Indices (batch, m, k) of the first k points within `radius` of each centre (short groups repeat)."""
    pts = _as_batch(xyz, "xyz")
    cen = _as_batch(centers, "centers")
    return torch.from_numpy(_core.ball_query(pts, cen, float(radius), int(k), int(threads)))


def index_points(values: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """values (batch, n, c), idx (batch, ...) -> (batch, ..., c); differentiable in values."""
    b = values.shape[0]
    flat = idx.reshape(b, -1)
    out = torch.gather(values, 1, flat.unsqueeze(-1).expand(-1, -1, values.shape[-1]))
    return out.reshape(*idx.shape, values.shape[-1])


# --- pure-PyTorch references (vectorised over the batch) -------------------------------------------

def farthest_point_sample_torch(xyz: torch.Tensor, m: int, start: torch.Tensor | None = None) -> torch.Tensor:
    b, n, _ = xyz.shape
    out = torch.zeros(b, m, dtype=torch.long)
    best = torch.full((b, n), float("inf"), dtype=xyz.dtype)
    cur = torch.zeros(b, dtype=torch.long) if start is None else torch.as_tensor(start, dtype=torch.long).clone()
    ar = torch.arange(b)
    for j in range(m):
        out[:, j] = cur
        c = xyz[ar, cur].unsqueeze(1)
        d = ((xyz - c) ** 2).sum(-1)
        best = torch.minimum(best, d)
        cur = best.argmax(-1)
    return out


def ball_query_torch(xyz: torch.Tensor, centers: torch.Tensor, radius: float, k: int) -> torch.Tensor:
    b, n, _ = xyz.shape
    d = ((centers.unsqueeze(2) - xyz.unsqueeze(1)) ** 2).sum(-1)
    idx = torch.arange(n).expand(b, centers.shape[1], n).clone()
    idx[d > radius * radius] = n
    idx = idx.sort(-1).values[..., :k]
    first = idx[..., :1].expand_as(idx)
    idx = torch.where(idx == n, first, idx)
    # An empty ball takes the nearest point, as the C++ kernel does.
    nearest = d.argmin(-1, keepdim=True).expand_as(idx)
    return torch.where(idx == n, nearest, idx)
