"""BatchNorm -> ReLU -> max-pool over the group axis, done on the pooled tensor only.

The last layer of each set abstraction normalises, rectifies and then max-pools a tensor of
(batch * centres * samples) rows. Batch norm is a per-channel affine map a * y + b, and ReLU
is monotone, so pooling can go first: max_k relu(a y_k + b) = relu(a max_k y_k + b) when
a >= 0 and relu(a min_k y_k + b) when a < 0. The backward pass is the batch-norm gradient
written for an upstream gradient that is non-zero at one row per (batch, centre, channel),
so it needs two passes over the full tensor instead of the eight or so of the unfused layers.
The result equals BatchNorm1d -> ReLU -> max exactly (up to rounding), in training and eval.
"""
from __future__ import annotations

import torch
from torch import nn


class _BNReLUMax(torch.autograd.Function):
    @staticmethod
    def forward(ctx, y, gamma, beta, mean, var, eps, groups, training):
        # y: (rows, C) with rows = groups * k, the k samples of each group contiguous.
        rows, c = y.shape
        k = rows // groups
        rstd = torch.rsqrt(var + eps)
        a = gamma * rstd
        b = beta - a * mean
        z = y.view(groups, k, c)
        sel, idx = z.max(dim=1)
        neg = torch.nonzero(a < 0).flatten()
        if neg.numel():  # usually few channels have a negative scale: take their minimum only
            zmin, imin = z.index_select(2, neg).min(dim=1)
            sel[:, neg] = zmin
            idx[:, neg] = imin
        pre = a * sel + b
        out = pre.clamp_min(0)
        ctx.save_for_backward(y, sel, idx, pre > 0, gamma, mean, rstd)
        ctx.groups, ctx.training = groups, training
        return out

    @staticmethod
    def backward(ctx, gout):
        y, sel, idx, active, gamma, mean, rstd = ctx.saved_tensors
        rows, c = y.shape
        groups = ctx.groups
        k = rows // groups
        g = gout.to(y.dtype) * active                      # d loss / d (BN output) at the selected rows
        xhat_sel = (sel - mean) * rstd
        dgamma = (g * xhat_sel).sum(0)
        dbeta = g.sum(0)
        dxhat = g * gamma                      # sparse: one row per group and channel
        scattered = torch.zeros(groups, k, c, dtype=y.dtype)
        if ctx.training:
            s1 = dxhat.sum(0) / rows
            s2 = (dxhat * xhat_sel).sum(0) / rows
            # dense part: -rstd * (s1 + xhat * s2) with xhat = (y - mean) * rstd
            dense = (y - mean).mul_(-rstd * rstd * s2).sub_(rstd * s1)
            scattered = dense.view(groups, k, c)
        scattered.scatter_add_(1, idx.unsqueeze(1), (dxhat * rstd).unsqueeze(1))
        return scattered.view(rows, c), dgamma, dbeta, None, None, None, None, None


class BNReLUMax(nn.Module):
    """Drop-in for BatchNorm1d(C) -> ReLU -> max over k, on (groups * k, C) input -> (groups, C)."""

    def __init__(self, channels: int, eps: float = 1e-5, momentum: float = 0.1):
        super().__init__()
        self.bn = nn.BatchNorm1d(channels, eps=eps, momentum=momentum)

    def forward(self, y: torch.Tensor, groups: int) -> torch.Tensor:
        bn = self.bn
        if y.dtype in (torch.bfloat16, torch.float16):
            y = y.float()  # statistics and gradients in float32 under reduced-precision autocast
        if y.dim() != 2 or y.shape[0] % groups:
            raise ValueError(f"expected (groups * k, C) rows, got {tuple(y.shape)} for {groups} groups")
        if self.training:
            # Two passes: torch.var_mean over dim 0 is several times slower on CPU.
            yd = y.detach()
            mean = yd.mean(dim=0)
            var = (yd - mean).square_().mean(dim=0)
            with torch.no_grad():
                n = y.shape[0]
                bn.running_mean.mul_(1 - bn.momentum).add_(bn.momentum * mean)
                bn.running_var.mul_(1 - bn.momentum).add_(bn.momentum * var * n / max(n - 1, 1))
                bn.num_batches_tracked += 1
        else:
            mean, var = bn.running_mean, bn.running_var
        with torch.autocast("cpu", enabled=False):
            return _BNReLUMax.apply(y, bn.weight, bn.bias, mean, var, bn.eps, groups, self.training)
