"""Training of the PointNet++ SSG classifier, as in the paper (section IV-A).

Adam (lr 0.001, weight decay 0.0001), batch 24, XYZ only, 1,024 points in the unit sphere,
augmentation (point dropout, scale 0.8-1.25, shift +-0.1), rate x0.7 every 20 epochs,
155 epochs by default. After every epoch the test split is scored, a line is appended to
`log.jsonl`, and `last.pt` (everything needed to resume) is written atomically; `best.pt`
keeps the weights of the best test accuracy. Calling `train` again on the same output
folder resumes after the last finished epoch; the data order and augmentation of an epoch
depend only on (seed, epoch), so an interrupted run continues as it would have.

The single-view instrument ("lidar40", `views="single"`) trains on LiDAR-like partial views drawn
afresh every step (`single_view.py`) and, with `val_fraction > 0`, carves a stratified validation
split (fixed seed) out of the training shapes: then the validation split is scored after every
epoch (single views with fixed seeds, and full surfaces), `best.pt` keeps the epoch of the best
validation single-view accuracy, and the test split is not looked at during training.
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from ..progress import Progress
from .checkpoint import atomic_save, classes_of, load_into, plain, safe_load, state_dict_of
from .data import CLASSES, ShapeSet, augment, list_classes, load_split
from .model import PointNet2SSG
from .views import full_batch, single_view, view_batch


@dataclass
class TrainConfig:
    data: str | None = None
    out: str = "runs/pointnet2_ssg"
    epochs: int = 155
    batch_size: int = 24
    lr: float = 1e-3
    weight_decay: float = 1e-4
    lr_step: int = 20
    lr_gamma: float = 0.7
    num_points: int = 1024
    seed: int = 0
    threads: int = 0
    max_steps_per_epoch: int = 0      # 0 = the whole split (a smaller number is for tests)
    stop_after_minutes: float = 0.0   # 0 = never; otherwise stop cleanly after the epoch that passes it
    precision: str = "fp32"           # "bf16": matrix products in bfloat16 (autocast); fast on CPUs with AMX
    classes: tuple | None = None      # None: every class folder of the data (the five-class folder: CLASSES)
    views: str = "full"               # "full": the paper's full surfaces; "single": LiDAR-like single views
    centers: tuple = (512, 128)       # FPS centres of the two set-abstraction levels
    source_points: int = 1024         # points read per shape (single views are drawn from these)
    val_fraction: float = 0.0         # > 0: stratified validation split from the training shapes, selection on it
    val_seed: int = 0
    schedule: str = "step"            # "step": x lr_gamma every lr_step epochs; "cosine": to lr/100 over `epochs`
    balance: float = 0.0              # class sampling weight count**-balance (0: every shape once per epoch)
    per_class: int = 0                # > 0: only the first shapes of each class (short runs, tests)
    arch: str = "pointnet2_ssg"       # "pointnet2_ssg" (model.PointNet2SSG) or "pointnet" (pointnet.PointNet)
    init_from: str | None = None      # "pointnet": start from the shared 40-class network (its state dict)

    def validate(self):
        for name in ("epochs", "batch_size", "lr_step", "num_points"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.batch_size < 2:
            raise ValueError("batch_size must be >= 2 (batch norm needs two samples)")
        if not (self.lr > 0 and self.weight_decay >= 0 and 0 < self.lr_gamma <= 1):
            raise ValueError("need lr > 0, weight_decay >= 0 and 0 < lr_gamma <= 1")
        if self.precision not in ("fp32", "bf16"):
            raise ValueError(f"precision must be 'fp32' or 'bf16', got {self.precision!r}")
        if not 0 <= self.threads <= 4096:
            raise ValueError(f"threads must be in 0..4096 (0 = torch's default), got {self.threads}")
        if not self.stop_after_minutes >= 0:
            raise ValueError(f"stop_after_minutes must be >= 0, got {self.stop_after_minutes}")
        if self.views not in ("full", "single"):
            raise ValueError(f"views must be 'full' or 'single', got {self.views!r}")
        if self.schedule not in ("step", "cosine"):
            raise ValueError(f"schedule must be 'step' or 'cosine', got {self.schedule!r}")
        if not 0 <= self.val_fraction < 1:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction}")
        if not 0 <= self.balance <= 1:
            raise ValueError(f"balance must be in [0, 1], got {self.balance}")
        if self.arch not in ("pointnet2_ssg", "pointnet"):
            raise ValueError(f"arch must be 'pointnet2_ssg' or 'pointnet', got {self.arch!r}")
        if self.init_from is not None and self.arch != "pointnet":
            raise ValueError("init_from is the shared PointNet: it needs arch='pointnet'")
        if self.arch == "pointnet":
            return
        c = tuple(self.centers)
        if len(c) != 2 or not 1 <= c[1] <= c[0]:
            raise ValueError(f"centers must be two counts c1 >= c2 >= 1, got {self.centers}")
        if self.num_points < c[0]:
            raise ValueError(f"num_points must be >= {c[0]} (the first layer samples {c[0]}), got {self.num_points}")
        if self.per_class < 0:
            raise ValueError(f"per_class must be >= 0, got {self.per_class}")
        if self.source_points < 4:
            raise ValueError(f"source_points must be >= 4, got {self.source_points}")


def build_model(config: TrainConfig, classes) -> torch.nn.Module:
    """The network a configuration trains: PointNet++ SSG, or PointNet, from the shared 40-class
    weights where ``init_from`` names them (their classes must be the data's forty)."""
    if config.arch == "pointnet2_ssg":
        return PointNet2SSG(num_classes=len(classes), centers=tuple(config.centers))
    from .pointnet import PointNet, load_pretrained

    if config.init_from is None:
        return PointNet(n_classes=len(classes))
    model = load_pretrained(config.init_from)
    if tuple(classes) != tuple(sorted(classes)) or model.n_classes != len(classes):
        raise ValueError(f"{config.init_from}: the shared network knows {model.n_classes} classes in name order; "
                         f"the data has {len(classes)}")
    return model.train()


@torch.no_grad()
def predict(model: torch.nn.Module, points: np.ndarray | torch.Tensor, batch_size: int = 48) -> np.ndarray:
    """Logits (S, classes) for (S, N, 3) clouds; eval mode, FPS starting at index 0."""
    model.eval()
    pts = torch.as_tensor(np.asarray(points, dtype=np.float32))
    if pts.dim() != 3 or pts.shape[-1] != 3:
        raise ValueError(f"points must have shape (S, N, 3), got {tuple(pts.shape)}")
    out = [model(pts[i:i + batch_size]) for i in range(0, len(pts), batch_size)]
    return torch.cat(out).numpy() if out else np.zeros((0, 0), np.float32)


def accuracy_report(pred: np.ndarray, labels: np.ndarray, classes) -> dict:
    per_class = {}
    for i, c in enumerate(classes):
        m = labels == i
        per_class[c] = float((pred[m] == i).mean()) if m.any() else float("nan")
    return {"overall": float((pred == labels).mean()), "class_mean": float(np.nanmean(list(per_class.values()))),
            "per_class": per_class, "n": int(len(labels))}


def evaluate_shapes(model, shapes, batch_size: int = 48) -> dict:
    logits = predict(model, shapes.points, batch_size)
    rep = accuracy_report(logits.argmax(1), shapes.labels, shapes.classes)
    rep["loss"] = float(F.cross_entropy(torch.from_numpy(logits), torch.from_numpy(shapes.labels)))
    return rep


def _rng_for(seed: int, epoch: int) -> np.random.Generator:
    return np.random.default_rng([seed, epoch])


def split_validation(shapes: ShapeSet, fraction: float, seed: int = 0) -> tuple[ShapeSet, ShapeSet]:
    """(train, validation): per class round(fraction * count) shapes (at least 1 where the class
    has 2 or more) drawn with a fixed seed, so every class is in both parts."""
    if not 0 < fraction < 1:
        raise ValueError(f"fraction must be in (0, 1), got {fraction}")
    rng = np.random.default_rng([seed, 0x7A1])
    val = []
    for c in range(len(shapes.classes)):
        idx = np.flatnonzero(shapes.labels == c)
        k = min(max(int(round(fraction * len(idx))), 1 if len(idx) > 1 else 0), len(idx) - 1) if len(idx) else 0
        val.extend(rng.choice(idx, k, replace=False).tolist())
    is_val = np.zeros(len(shapes.labels), bool)
    is_val[val] = True

    def part(m):
        return ShapeSet(shapes.points[m], shapes.labels[m], [f for f, v in zip(shapes.files, m) if v], shapes.classes)
    return part(~is_val), part(is_val)


def fixed_views(shapes: ShapeSet, num_points: int, seed: int = 0, views_per_shape: int = 1) -> ShapeSet:
    """Single views with a seed per (seed, shape, view): the same clouds on every call."""
    pts, labels, files = [], [], []
    for i, (s, lab) in enumerate(zip(shapes.points, shapes.labels)):
        for v in range(views_per_shape):
            rng = np.random.default_rng([seed, i, v, 0x51E])
            pts.append(full_batch(single_view(s, rng)[None], rng, num_points)[0])
            labels.append(lab)
            files.append(shapes.files[i])
    return ShapeSet(np.stack(pts).astype(np.float32), np.array(labels, np.int64), files, shapes.classes)


def fixed_full(shapes: ShapeSet, num_points: int, seed: int = 0) -> ShapeSet:
    """Full surfaces drawn down to num_points with a fixed seed (unchanged when already that size)."""
    if shapes.points.shape[1] == num_points:
        return shapes
    rng = np.random.default_rng([seed, 0xF11])
    return ShapeSet(full_batch(shapes.points, rng, num_points), shapes.labels, shapes.files, shapes.classes)


def train(config: TrainConfig, log=print) -> dict:
    """Train (or resume) into config.out; returns the final state summary."""
    config.validate()
    if config.threads > 0:
        torch.set_num_threads(config.threads)
    out = Path(config.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out} exists and is not a folder (the training output folder)")
    classes = tuple(config.classes) if config.classes else list_classes(config.data)
    config.classes = classes
    single = config.views == "single"
    read_points = config.source_points if single else config.num_points
    train_set = load_split(config.data, "train", classes, read_points, config.per_class)
    val_sets = {}
    if config.val_fraction > 0:
        train_set, val_set = split_validation(train_set, config.val_fraction, config.val_seed)
        val_sets = {"val_single": fixed_views(val_set, config.num_points, config.val_seed)} if single else {}
        val_sets["val_full"] = fixed_full(val_set, config.num_points, config.val_seed)
        select_key = "val_single" if single else "val_full"
        log(f"train {len(train_set.labels)} shapes, validation {len(val_set.labels)} shapes {val_set.counts()}")
    else:
        test_set = load_split(config.data, "test", classes, config.num_points, config.per_class)
        val_sets = {"test": test_set}
        select_key = "test"
        log(f"train {len(train_set.labels)} shapes {train_set.counts()}, test {len(test_set.labels)} shapes")
    out.mkdir(parents=True, exist_ok=True)   # only once the data is there: a failed start leaves nothing

    torch.manual_seed(config.seed)
    model = build_model(config, classes)
    opt = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    if config.schedule == "cosine":
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=config.epochs, eta_min=config.lr / 100)
    else:
        sched = torch.optim.lr_scheduler.StepLR(opt, step_size=config.lr_step, gamma=config.lr_gamma)
    counts = np.bincount(train_set.labels, minlength=len(classes)).astype(np.float64)
    weights = (np.maximum(counts, 1) ** -config.balance)[train_set.labels]
    weights /= weights.sum()
    start_epoch, history, best = 0, [], {"overall": -1.0, "epoch": -1}
    last = out / "last.pt"
    if last.exists():
        ck = safe_load(last, "checkpoint")
        try:
            load_into(model, state_dict_of(ck, last), last, "checkpoint's weights")
            opt.load_state_dict(ck["optimizer"])
            sched.load_state_dict(ck["scheduler"])
            torch.set_rng_state(ck["torch_rng"])
            start_epoch, history, best = int(ck["epoch"]) + 1, list(ck["history"]), dict(ck["best"])
        except (KeyError, TypeError, ValueError, RuntimeError) as e:
            if isinstance(e, ValueError) and str(e).startswith(str(last)):
                raise
            raise ValueError(f"{last}: not a resumable sprintblur checkpoint ({type(e).__name__}: "
                             f"{str(e).splitlines()[0][:200] if str(e) else ''}); move it away to start afresh") from None
        log(f"resumed from {last} after epoch {start_epoch}")
    t_start = time.time()
    for epoch in range(start_epoch, config.epochs):
        rng = _rng_for(config.seed, epoch)
        model.train()
        order = rng.permutation(len(train_set.labels)) if config.balance == 0 else \
            rng.choice(len(train_set.labels), len(train_set.labels), replace=True, p=weights)
        steps = len(order) // config.batch_size  # the last partial batch is dropped
        if config.max_steps_per_epoch:
            steps = min(steps, config.max_steps_per_epoch)
        t0 = time.time()
        loss_sum = correct = seen = 0
        bar = Progress(f"epoch {epoch + 1}/{config.epochs}", steps)
        for s in range(steps):
            bar.step()
            idx = order[s * config.batch_size:(s + 1) * config.batch_size]
            if single:
                x = torch.from_numpy(view_batch(train_set.points[idx], rng, config.num_points))
            else:
                x = torch.from_numpy(augment(train_set.points[idx], rng))
            y = torch.from_numpy(train_set.labels[idx])
            start = torch.from_numpy(rng.integers(0, config.num_points, len(idx)))
            opt.zero_grad(set_to_none=True)
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=config.precision == "bf16"):
                logits = model(x, start)
            loss = F.cross_entropy(logits.float(), y)
            loss.backward()
            opt.step()
            loss_sum += float(loss.detach()) * len(idx)
            correct += int((logits.argmax(1) == y).sum())
            seen += len(idx)
        train_time = time.time() - t0
        lr = opt.param_groups[0]["lr"]
        sched.step()
        scores = {key: evaluate_shapes(model, s) for key, s in val_sets.items()}
        rep = scores[select_key]
        entry = {"epoch": epoch + 1, "lr": lr, "train_loss": loss_sum / seen, "train_acc": correct / seen}
        for key, r in scores.items():
            entry.update({f"{key}_loss": r["loss"], f"{key}_acc": r["overall"], f"{key}_class_mean": r["class_mean"],
                          f"{key}_per_class": r["per_class"]})
        entry.update({"selected_on": select_key, "steps": steps, "train_seconds": train_time,
                      "seconds_per_step": train_time / steps, "epoch_seconds": time.time() - t0})
        history.append(entry)
        with open(out / "log.jsonl", "a") as f:
            f.write(json.dumps(entry) + "\n")
        if rep["overall"] > best["overall"]:
            best = {"overall": rep["overall"], "epoch": epoch + 1, "per_class": rep["per_class"]}
            atomic_save(plain({"model": model.state_dict(), "classes": list(classes), "epoch": epoch + 1,
                               select_key: rep, "selected_on": select_key, "config": asdict(config)}), out / "best.pt")
        # Plain types only, so that resuming can load with weights_only=True.
        atomic_save(plain({"model": model.state_dict(), "optimizer": opt.state_dict(),
                           "scheduler": sched.state_dict(), "torch_rng": torch.get_rng_state(), "epoch": epoch,
                           "history": history, "best": best, "config": asdict(config)}), last)
        per = " ".join(f"{c} {a:.3f}" for c, a in rep["per_class"].items()) if len(classes) <= 8 else \
            " ".join(f"{k} {r['overall']:.4f}" for k, r in scores.items())
        log(f"epoch {epoch + 1}/{config.epochs} lr {lr:.2e} loss {entry['train_loss']:.4f} "
            f"train acc {entry['train_acc']:.4f} {select_key} acc {rep['overall']:.4f} ({per}) "
            f"{entry['seconds_per_step']:.2f} s/step {entry['epoch_seconds']:.0f} s")
        if config.stop_after_minutes and (time.time() - t_start) / 60 >= config.stop_after_minutes:
            log(f"stopping after {config.stop_after_minutes} minutes; resume with the same command")
            break
    return {"epochs_done": len(history), "history": history, "best": best, "out": str(out)}


def export_weights(checkpoint: str | os.PathLike, dest: str | os.PathLike) -> dict:
    """Write the inference part of a best.pt / last.pt checkpoint (weights, classes, epoch and
    test accuracy) to dest, atomically. Returns what was written, less the weights."""
    ck = safe_load(checkpoint, "checkpoint")
    state = state_dict_of(ck, checkpoint)
    cfg = ck.get("config", {})
    if not isinstance(cfg, dict):
        raise ValueError(f"{checkpoint}: the checkpoint's 'config' is not a dict")
    from .model import network_of
    from .pointnet import PRETRAINED_UP_COLUMNS

    classes = classes_of(ck, checkpoint, cfg.get("classes", CLASSES))
    centers = tuple(cfg.get("centers", (512, 128)))
    arch = str(cfg.get("arch", "pointnet2_ssg"))
    # A PointNet started from the shared network keeps its column order (y up).
    columns = list(PRETRAINED_UP_COLUMNS if cfg.get("init_from") else (0, 1, 2))
    net = {"arch": arch, "centers": list(centers), "input_columns": columns}
    load_into(network_of(net, checkpoint, len(classes)), state, checkpoint, "checkpoint's weights")
    key = "test"
    try:
        if "history" in ck:  # last.pt: the epoch counts from 0 there, the scores are in the history
            h = ck["history"][-1]
            epoch = h["epoch"]
            key = h.get("selected_on", "test")
            score = {"overall": h[f"{key}_acc"], "class_mean": h[f"{key}_class_mean"],
                     "per_class": h[f"{key}_per_class"]}
        else:
            key = ck.get("selected_on", "test")
            epoch, score = ck.get("epoch"), ck.get(key)
    except (KeyError, TypeError, IndexError) as e:
        raise ValueError(f"{checkpoint}: the checkpoint's history is damaged ({type(e).__name__}: {e})") from None
    meta = {**net, "classes": list(classes), "epoch": epoch, key: score,
            "num_points": int(cfg.get("num_points", 1024)),
            "views": str(cfg.get("views", "full")), "selected_on": key,
            "config": {k: v for k, v in cfg.items() if k not in ("data", "out")}}
    atomic_save(plain({"model": {k: v.detach().clone() for k, v in state.items()}, **meta}), dest)
    return meta
