"""PointNet++ classifier with single-scale grouping (SSG), on XYZ only.

Set abstraction 512 centres / r 0.2 / 32 samples / MLP [64, 64, 128]; 128 / 0.4 / 64 /
[128, 128, 256]; a global MLP [256, 512, 1024] with max pooling; head 1024 -> 512 -> 256 ->
classes with batch norm and dropout 0.4. Features are kept channels-last, so each shared MLP
layer is one matrix product over all grouped points.
"""
from __future__ import annotations

import torch
from torch import nn

from .fused import BNReLUMax
from .grouping import ball_query, farthest_point_sample, index_points

CLASSES = ("airplane", "bottle", "car", "person", "table")


class PooledMLP(nn.Module):
    """Per-point Linear -> BatchNorm -> ReLU layers on (..., k, C) tensors, then max over k.

    The last layer's norm, ReLU and pooling are fused (see fused.py); the result is the same.
    """

    def __init__(self, channels: list[int]):
        super().__init__()
        layers = []
        for cin, cout in zip(channels[:-2], channels[1:-1]):
            layers += [nn.Linear(cin, cout, bias=False), nn.BatchNorm1d(cout), nn.ReLU(inplace=True)]
        self.layers = nn.Sequential(*layers)
        self.last = nn.Linear(channels[-2], channels[-1], bias=False)
        self.pool = BNReLUMax(channels[-1])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shape = x.shape[:-2]
        groups = shape.numel()
        y = self.last(self.layers(x.reshape(-1, x.shape[-1])))
        return self.pool(y, groups).reshape(*shape, y.shape[-1])


class SetAbstraction(nn.Module):
    """Sample `centers` points by FPS, group `samples` neighbours within `radius`, MLP, max-pool."""

    def __init__(self, centers: int, radius: float, samples: int, in_channels: int, mlp: list[int]):
        super().__init__()
        self.centers, self.radius, self.samples = centers, radius, samples
        self.mlp = PooledMLP([in_channels + 3] + mlp)

    def forward(self, xyz: torch.Tensor, feats: torch.Tensor | None, start: torch.Tensor | None = None):
        with torch.no_grad():
            fps_idx = farthest_point_sample(xyz, self.centers, start)
            new_xyz = index_points(xyz, fps_idx)
            group_idx = ball_query(xyz, new_xyz, self.radius, self.samples)
        grouped = index_points(xyz, group_idx) - new_xyz.unsqueeze(2)
        if feats is not None:
            grouped = torch.cat([grouped, index_points(feats, group_idx)], dim=-1)
        return new_xyz, self.mlp(grouped)


class PointNet2SSG(nn.Module):
    def __init__(self, num_classes: int = len(CLASSES), dropout: float = 0.4, centers: tuple = (512, 128)):
        """centers: the FPS centres of the two set-abstraction levels (the paper: 512, 128; the
        single-view model on 512-point inputs: 256, 64). The weights do not depend on them."""
        super().__init__()
        centers = tuple(int(c) for c in centers)
        if len(centers) != 2 or not 1 <= centers[1] <= centers[0]:
            raise ValueError(f"centers must be two counts (c1 >= c2 >= 1), got {centers}")
        self.centers = centers
        self.sa1 = SetAbstraction(centers[0], 0.2, 32, 0, [64, 64, 128])
        self.sa2 = SetAbstraction(centers[1], 0.4, 64, 128, [128, 128, 256])
        self.sa3 = PooledMLP([256 + 3, 256, 512, 1024])
        self.head = nn.Sequential(
            nn.Linear(1024, 512, bias=False), nn.BatchNorm1d(512), nn.ReLU(inplace=True), nn.Dropout(dropout),
            nn.Linear(512, 256, bias=False), nn.BatchNorm1d(256), nn.ReLU(inplace=True), nn.Dropout(dropout),
            nn.Linear(256, num_classes),
        )

    def forward(self, xyz: torch.Tensor, fps_start: torch.Tensor | None = None) -> torch.Tensor:
        """xyz (batch, n, 3) float32 -> logits (batch, classes). fps_start: first FPS pick per cloud
        (default index 0, which makes inference deterministic)."""
        if xyz.dim() != 3 or xyz.shape[-1] != 3:
            raise ValueError(f"xyz must have shape (batch, n, 3), got {tuple(xyz.shape)}")
        if xyz.shape[1] < self.centers[0]:
            raise ValueError(f"each cloud needs at least {self.centers[0]} points, got {xyz.shape[1]}")
        xyz = xyz.float()
        l1_xyz, l1 = self.sa1(xyz, None, fps_start)
        l2_xyz, l2 = self.sa2(l1_xyz, l1)
        g = self.sa3(torch.cat([l2_xyz, l2], dim=-1))
        return self.head(g)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def network_of(ck: dict, path, n_classes: int):
    """The untrained network a weights file or checkpoint is for: its ``arch`` (PointNet++ SSG
    where it does not say, or PointNet with the column order it was trained on)."""
    arch = ck.get("arch", (ck.get("config") or {}).get("arch", "pointnet2_ssg"))
    if arch == "pointnet2_ssg":
        return PointNet2SSG(num_classes=n_classes, centers=_centers_of(ck, path))
    if arch == "pointnet":
        from .pointnet import PRETRAINED_UP_COLUMNS, PointNet

        # A training checkpoint says how it was started, not its column order: one started from
        # the shared network keeps that network's (y up), as export_weights writes it.
        started_from_shared = isinstance(ck.get("config"), dict) and bool(ck["config"].get("init_from"))
        cols = ck.get("input_columns", PRETRAINED_UP_COLUMNS if started_from_shared else (0, 1, 2))
        if not isinstance(cols, (list, tuple)) or sorted(cols) != [0, 1, 2]:
            raise ValueError(f"{path}: 'input_columns' must order the columns 0, 1, 2, got {cols!r}"[:300])
        return PointNet(n_classes=n_classes, input_columns=tuple(cols))
    raise ValueError(f"{path}: unknown network {arch!r} (pointnet2_ssg or pointnet)"[:300])


def _centers_of(ck: dict, path) -> tuple:
    c = ck.get("centers", (512, 128))
    if not isinstance(c, (list, tuple)) or len(c) != 2 or not all(isinstance(v, int) and v >= 1 for v in c) \
            or c[1] > c[0]:
        raise ValueError(f"{path}: 'centers' must be two counts c1 >= c2 >= 1, got {c!r}"[:300])
    return tuple(c)
