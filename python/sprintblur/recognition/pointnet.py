"""PointNet (a classifier without the input and feature transforms), and the loading of the
trained 40-class network in the shared data (``pretrained/pointnet40``, MIT licence; its README
gives the layers and the input convention).

The network: a per-point MLP 3 -> 64 -> 64 -> 64 -> 128 -> 1024 (1x1 convolutions, each with
batch normalisation and ReLU), the maximum over the points, then 1024 -> 512 -> 256 (linear,
batch normalisation, ReLU, dropout) -> the class logits. The file's tensors are mapped onto this
module's by an explicit table (``PRETRAINED_NAMES``); every name and shape is checked before any
is used, and anything else is refused with a ValueError naming the file.

Input: (B, N, 3) z-up points centred and scaled into the unit sphere. The shared network was
trained with y up; the loaded network feeds the columns in its order (x, z, y,
``PRETRAINED_UP_COLUMNS``), so it takes the project's z-up clouds as they are.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import torch
from torch import nn

MLP_WIDTHS = (64, 64, 64, 128, 1024)
HEAD_WIDTHS = (512, 256)
PRETRAINED_UP_COLUMNS = (0, 2, 1)


class PointNet(nn.Module):
    """``input_columns``: the order the (x, y, z) columns of a z-up cloud are fed in (the shared
    network's y-up convention is ``PRETRAINED_UP_COLUMNS``)."""

    def __init__(self, n_classes: int = 40, dropout: float = 0.7, input_columns=(0, 1, 2)):
        super().__init__()
        if sorted(input_columns) != [0, 1, 2]:
            raise ValueError(f"input_columns must order the columns 0, 1, 2, got {input_columns}")
        self.input_columns = tuple(int(c) for c in input_columns)
        layers, width = [], 3
        for w in MLP_WIDTHS:
            layers.append(nn.ModuleDict({"conv": nn.Conv1d(width, w, 1), "norm": nn.BatchNorm1d(w)}))
            width = w
        self.point_mlp = nn.ModuleList(layers)
        head, width = [], MLP_WIDTHS[-1]
        for w in HEAD_WIDTHS:
            head.append(nn.ModuleDict({"fc": nn.Linear(width, w), "norm": nn.BatchNorm1d(w)}))
            width = w
        self.head = nn.ModuleList(head)
        self.dropout = nn.Dropout(dropout)
        self.classifier = nn.Linear(width, n_classes)
        self.n_classes = n_classes

    def features(self, points: torch.Tensor) -> torch.Tensor:
        """(B, 1024) global features of (B, N, 3) z-up points."""
        x = points[:, :, list(self.input_columns)].transpose(1, 2)
        for layer in self.point_mlp:
            x = torch.relu(layer["norm"](layer["conv"](x)))
        return x.max(dim=2).values

    def forward(self, points: torch.Tensor, start=None) -> torch.Tensor:
        """Class logits of (B, N, 3) z-up points (``start``, the PointNet++ sampling start, is not
        used: PointNet sees every point)."""
        x = self.features(points)
        for layer in self.head:
            x = self.dropout(torch.relu(layer["norm"](layer["fc"](x))))
        return self.classifier(x)


def _pretrained_names() -> dict:
    """The shared file's tensor names -> this module's."""
    table = {}
    for i in range(len(MLP_WIDTHS)):
        for part in ("weight", "bias"):
            table[f"feature_model.conv{i + 1}.{part}"] = f"point_mlp.{i}.conv.{part}"
        for part in ("weight", "bias", "running_mean", "running_var", "num_batches_tracked"):
            table[f"feature_model.bn{i + 1}.{part}"] = f"point_mlp.{i}.norm.{part}"
    for i in range(len(HEAD_WIDTHS)):
        for part in ("weight", "bias"):
            table[f"linear{i + 1}.{part}"] = f"head.{i}.fc.{part}"
        for part in ("weight", "bias", "running_mean", "running_var", "num_batches_tracked"):
            table[f"bn{i + 1}.{part}"] = f"head.{i}.norm.{part}"
    table["linear3.weight"], table["linear3.bias"] = "classifier.weight", "classifier.bias"
    return table


PRETRAINED_NAMES = _pretrained_names()
PRETRAINED_SHA256 = "4ab8d57bbea77e06bfebd64bc11343ed01621977fb0c5353e3bcd55e943710db"


def load_pretrained(path) -> PointNet:
    """The shared 40-class PointNet in eval mode, from its state dict (``weights_only=True``, on
    the CPU); a ValueError naming the file for anything that is not that network."""
    from .checkpoint import safe_load

    path = Path(path)
    state = safe_load(path, what="PointNet weights")
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f"{path}: not a state dict of tensors")
    missing = sorted(set(PRETRAINED_NAMES) - set(state))
    extra = sorted(set(state) - set(PRETRAINED_NAMES))
    if missing or extra:
        raise ValueError(f"{path}: not the 40-class PointNet (missing {missing[:3]}, unexpected {extra[:3]})")
    model = PointNet(n_classes=int(state["linear3.weight"].shape[0]), input_columns=PRETRAINED_UP_COLUMNS)
    ours = model.state_dict()
    mapped = {}
    for name, target in PRETRAINED_NAMES.items():
        t = state[name]
        if tuple(t.shape) != tuple(ours[target].shape) or t.dtype != ours[target].dtype:
            raise ValueError(f"{path}: {name} is {tuple(t.shape)} {t.dtype}, the network needs "
                             f"{tuple(ours[target].shape)} {ours[target].dtype}")
        if t.is_floating_point() and not torch.isfinite(t).all():
            raise ValueError(f"{path}: {name} holds NaN or inf")
        mapped[target] = t
    model.load_state_dict(mapped, strict=True)
    return model.eval()


def file_sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
