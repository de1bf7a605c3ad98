"""ModelNet loader: `<root>/<class>/<split>/<class>_NNNN.{npy,off,txt}`.

- `.npy`: an (N, 3+) array of surface points (the five-class subset ships (1024, 3) float32).
- `.off`: a mesh; faces are fan-triangulated and 1,024 points drawn on the surface with
  probability proportional to triangle area (seeded, so a file always gives the same cloud).
- `.txt`: points one per row, comma- or space-separated, XYZ first (normals are ignored).
Every cloud is brought to `num_points` (farthest-point sampling when larger, repeated points
when smaller) and centred and scaled into the unit sphere.
The root is an argument or the environment variable SPRINTBLUR_MODELNET.
"""
from __future__ import annotations

import os
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import _core

CLASSES = ("airplane", "bottle", "car", "person", "table")
SPLITS = ("train", "test")
EXTENSIONS = (".npy", ".off", ".txt")
ENV_VAR = "SPRINTBLUR_MODELNET"


def data_root(root: str | os.PathLike | None = None) -> Path:
    """The data root: `root` if given, else $SPRINTBLUR_MODELNET; ValueError if neither exists."""
    if root is None:
        env = os.environ.get(ENV_VAR)
        if not env:
            raise ValueError(f"no ModelNet path given: pass one or set ${ENV_VAR}")
        root = env
    path = Path(root)
    if not path.is_dir():
        raise ValueError(f"ModelNet root {str(path)!r} is not a directory")
    return path


def normalize_unit_sphere(points: np.ndarray) -> np.ndarray:
    """Centre on the mean and scale so that the farthest point lies at radius 1."""
    pts = np.asarray(points, dtype=np.float32)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise ValueError(f"points must have shape (N, 3) with N >= 1, got {pts.shape}")
    if not np.isfinite(pts).all():
        raise ValueError("points contain NaN or inf")
    centred = pts - pts.mean(axis=0, dtype=np.float64).astype(np.float32)
    radius = float(np.sqrt((centred.astype(np.float64) ** 2).sum(axis=1).max()))
    return centred / np.float32(radius) if radius > 0 else centred


def resample(points: np.ndarray, num_points: int, rng: np.random.Generator | None = None) -> np.ndarray:
    """Exactly num_points points: farthest-point sampling when more, repeats (random) when fewer."""
    pts = np.ascontiguousarray(points, dtype=np.float32)
    n = len(pts)
    if n == 0:
        raise ValueError("cannot resample an empty cloud")
    if n == num_points:
        return pts
    if n > num_points:
        idx = _core.farthest_point_sample(pts[None], num_points)[0]
        return pts[idx]
    rng = rng if rng is not None else np.random.default_rng(0)
    extra = rng.integers(0, n, num_points - n)
    return np.concatenate([pts, pts[extra]], axis=0)


def read_off(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3), triangles (T, 3)) of an OFF file; polygons are fan-triangulated."""
    with open(path, "r", encoding="ascii", errors="strict") as f:
        tokens_lines = [ln.split("#", 1)[0].strip() for ln in f]
    lines = [ln for ln in tokens_lines if ln]
    if not lines or not lines[0].upper().startswith("OFF"):
        raise ValueError(f"{path}: not an OFF file (no 'OFF' header)")
    head = lines[0][3:].split()  # some ModelNet files glue the counts to the header: "OFF490 518 0"
    rest = lines[1:]
    if not head:
        if not rest:
            raise ValueError(f"{path}: OFF file has no counts line")
        head, rest = rest[0].split(), rest[1:]
    try:
        nv, nf = int(head[0]), int(head[1])
    except (IndexError, ValueError):
        raise ValueError(f"{path}: bad OFF counts line {' '.join(head)!r}") from None
    if len(rest) < nv + nf:
        raise ValueError(f"{path}: OFF file declares {nv} vertices and {nf} faces but has {len(rest)} data lines")
    verts = np.array([[float(v) for v in ln.split()[:3]] for ln in rest[:nv]], dtype=np.float64).reshape(nv, 3)
    tris = []
    for ln in rest[nv:nv + nf]:
        vals = [int(v) for v in ln.split()]
        k, ids = vals[0], vals[1:1 + vals[0]]
        if k < 3 or len(ids) != k or min(ids) < 0 or max(ids) >= nv:
            raise ValueError(f"{path}: bad face {ln!r}")
        tris.extend((ids[0], ids[j], ids[j + 1]) for j in range(1, k - 1))
    return verts, np.array(tris, dtype=np.int64).reshape(-1, 3)


def sample_mesh(verts: np.ndarray, tris: np.ndarray, num_points: int, rng: np.random.Generator) -> np.ndarray:
    """num_points points uniform on the surface: triangles drawn by area, then uniform barycentrics."""
    a, b, c = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    total = area.sum()
    if not np.isfinite(total) or total <= 0:
        raise ValueError("mesh has no surface area")
    pick = rng.choice(len(tris), size=num_points, p=area / total)
    u, v = rng.random(num_points), rng.random(num_points)
    flip = u + v > 1  # reflect into the triangle
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    pts = a[pick] + u[:, None] * (b[pick] - a[pick]) + v[:, None] * (c[pick] - a[pick])
    return pts.astype(np.float32)


def load_points(path: str | os.PathLike, num_points: int = 1024) -> np.ndarray:
    """One shape as (num_points, 3) float32 in the unit sphere."""
    path = Path(path)
    # A seed from the file name, so a mesh gives the same cloud wherever it is read.
    rng = np.random.default_rng(zlib.crc32(path.name.encode()))
    ext = path.suffix.lower()
    if ext == ".npy":
        arr = np.load(path)
    elif ext == ".txt":
        with open(path, "r") as f:
            first = f.readline()
        arr = np.loadtxt(path, delimiter="," if "," in first else None, dtype=np.float64, ndmin=2)
    elif ext == ".off":
        verts, tris = read_off(path)
        arr = sample_mesh(verts, tris, num_points, rng)
    else:
        raise ValueError(f"{path}: unsupported extension {ext!r} (expected one of {EXTENSIONS})")
    arr = np.asarray(arr)
    if arr.ndim != 2 or arr.shape[1] < 3:
        raise ValueError(f"{path}: expected an (N, 3+) point array, got shape {arr.shape}")
    pts = arr[:, :3].astype(np.float32)
    if not np.isfinite(pts).all():
        raise ValueError(f"{path}: contains NaN or inf")
    return normalize_unit_sphere(resample(pts, num_points, rng))


@dataclass
class ShapeSet:
    points: np.ndarray   # (S, num_points, 3) float32
    labels: np.ndarray   # (S,) int64, indices into classes
    files: list
    classes: tuple

    def counts(self) -> dict:
        return {c: int((self.labels == i).sum()) for i, c in enumerate(self.classes)}


def list_classes(root=None) -> tuple:
    """The class names of a data folder: every sub-folder that holds a train/ and a test/ folder,
    sorted by name (the five-class folder gives CLASSES, the same order)."""
    base = data_root(root)
    names = tuple(sorted(d.name for d in base.iterdir()
                         if d.is_dir() and all((d / s).is_dir() for s in SPLITS)))
    if not names:
        raise ValueError(f"{str(base)!r} holds no class folders with train/ and test/ inside")
    return names


def list_files(root, split: str, classes=CLASSES) -> list[tuple[Path, int]]:
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    base = data_root(root)
    out = []
    for label, name in enumerate(classes):
        folder = base / name / split
        if not folder.is_dir():
            raise ValueError(f"class folder {str(folder)!r} is missing")
        files = sorted(p for p in folder.iterdir() if p.suffix.lower() in EXTENSIONS)
        # One file per shape: prefer .npy, then .txt, then .off when a shape has several.
        by_stem = {}
        for p in files:
            rank = EXTENSIONS.index(p.suffix.lower())
            if p.stem not in by_stem or rank < by_stem[p.stem][0]:
                by_stem[p.stem] = (rank, p)
        if not by_stem:
            raise ValueError(f"class folder {str(folder)!r} holds no {'/'.join(EXTENSIONS)} files")
        out.extend((by_stem[s][1], label) for s in sorted(by_stem))
    return out


def load_split(root=None, split: str = "train", classes=CLASSES, num_points: int = 1024,
               per_class: int = 0) -> ShapeSet:
    """All shapes of one split (or the first `per_class` of each class), in class order then
    file-name order. classes=None: every class folder of the root (`list_classes`)."""
    if num_points < 1:
        raise ValueError(f"num_points must be >= 1, got {num_points}")
    if per_class < 0:
        raise ValueError(f"per_class must be >= 0 (0 = all), got {per_class}")
    classes = tuple(classes) if classes is not None else list_classes(root)
    entries = list_files(root, split, classes)
    if per_class:
        kept, seen = [], {}
        for path, lab in entries:
            seen[lab] = seen.get(lab, 0) + 1
            if seen[lab] <= per_class:
                kept.append((path, lab))
        entries = kept
    points = np.stack([load_points(p, num_points) for p, _ in entries])
    labels = np.array([lab for _, lab in entries], dtype=np.int64)
    return ShapeSet(points, labels, [str(p) for p, _ in entries], classes)


def augment(batch: np.ndarray, rng: np.random.Generator, max_dropout: float = 0.875,
            scale=(0.8, 1.25), shift: float = 0.1) -> np.ndarray:
    """Training augmentation of a (B, N, 3) batch: random point dropout (dropped points replaced
    by the cloud's first point, so N stays fixed), per-shape scale and shift."""
    out = np.array(batch, dtype=np.float32, copy=True)
    b, n, _ = out.shape
    for i in range(b):
        ratio = rng.random() * max_dropout
        drop = np.flatnonzero(rng.random(n) <= ratio)
        if len(drop):
            out[i, drop] = out[i, 0]
    out *= rng.uniform(scale[0], scale[1], size=(b, 1, 1)).astype(np.float32)
    out += rng.uniform(-shift, shift, size=(b, 1, 3)).astype(np.float32)
    return out
