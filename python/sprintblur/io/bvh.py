"""Biovision Hierarchy (BVH) motion capture: the skeleton's hierarchy, offsets and channels as the
file gives them, the motion's frames, and forward kinematics to joint positions.

A joint's channels are applied in the order the file lists them: position channels translate,
rotation channels rotate about the joint's own axes, left to right (``Zrotation Yrotation
Xrotation`` is R = Rz(z) Ry(y) Rx(x)). A joint's world rotation is its parent's times its own;
its world position is the parent's plus the parent's rotation of (offset + its position
channels). Angles in degrees, lengths in the file's units.

Everything is checked before use and a broken file is refused with a ValueError naming it: a
missing section, a token out of place, an unknown or repeated channel, unbalanced braces, a
frame count that the motion does not hold, a frame of the wrong width, a value that is not a
finite number or beyond any body (``MAX_ABS_VALUE``), sizes beyond the limits below.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Optional

import numpy as np

CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
MAX_BYTES = 256 << 20          # a BVH file larger than this is refused before it is read
MAX_JOINTS = 1024
MAX_DEPTH = 128                # nesting of joints
MAX_FRAMES = 2_000_000
MAX_ABS_VALUE = 1e6            # no offset, position or angle of a real capture comes near


@dataclass(frozen=True)
class Joint:
    name: str
    parent: int                  # index of the parent joint, -1 for the root
    offset: np.ndarray           # (3,) in the parent's frame
    channels: tuple              # channel names in the file's order
    end_site: Optional[np.ndarray] = None   # (3,) offset of the end site, if the joint has one


@dataclass(frozen=True)
class MotionClip:
    """A BVH file: ``joints`` (parents first), ``frames`` (F, channels) as the file gives them,
    ``frame_time`` (s)."""

    joints: tuple
    frames: np.ndarray
    frame_time: float
    path: str = ""

    @property
    def names(self) -> tuple:
        return tuple(j.name for j in self.joints)

    @property
    def n_frames(self) -> int:
        return int(self.frames.shape[0])

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise ValueError(f"{self.path or 'the clip'}: no joint {name!r} (joints: {', '.join(self.names)})") from None

    def channel_columns(self) -> list:
        """Per joint, the columns of ``frames`` holding its channels."""
        cols, at = [], 0
        for j in self.joints:
            cols.append(range(at, at + len(j.channels)))
            at += len(j.channels)
        return cols

    def forward_kinematics(self, frames=None):
        """World rotations (F, J, 3, 3) and joint positions (F, J, 3) of the given channel rows
        (default: every frame; rows may be interpolated values, one channel a column)."""
        values = self.frames if frames is None else np.atleast_2d(np.asarray(frames, dtype=np.float64))
        f = values.shape[0]
        rot = np.empty((f, len(self.joints), 3, 3))
        pos = np.empty((f, len(self.joints), 3))
        for j, (joint, cols) in enumerate(zip(self.joints, self.channel_columns())):
            local = np.broadcast_to(np.eye(3), (f, 3, 3)).copy()
            shift = np.broadcast_to(joint.offset, (f, 3)).copy()
            for name, c in zip(joint.channels, cols):
                axis = "XYZ".index(name[0])
                if name.endswith("position"):
                    shift[:, axis] += values[:, c]
                else:
                    local = local @ _axis_rotation(axis, np.radians(values[:, c]))
            if joint.parent < 0:
                rot[:, j], pos[:, j] = local, shift
            else:
                rot[:, j] = rot[:, joint.parent] @ local
                pos[:, j] = pos[:, joint.parent] + np.einsum("fij,fj->fi", rot[:, joint.parent], shift)
        return rot, pos

    def end_site_positions(self, rot, pos) -> dict:
        """World positions of the end sites (joint name -> (F, 3)) from ``forward_kinematics``."""
        return {j.name: pos[:, i] + np.einsum("fij,j->fi", rot[:, i], j.end_site)
                for i, j in enumerate(self.joints) if j.end_site is not None}


def _axis_rotation(axis: int, a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    i, k = [(1, 2), (2, 0), (0, 1)][axis]
    out[..., axis, axis] = 1.0
    out[..., i, i], out[..., i, k], out[..., k, i], out[..., k, k] = c, -s, s, c
    return out


def read_bvh(path) -> MotionClip:
    """The clip of a BVH file, or a ValueError naming the file and what is wrong."""
    path = os.fspath(path)
    try:
        size = os.path.getsize(path)
        if size > MAX_BYTES:
            raise ValueError(f"{size} bytes, more than a BVH file of {MAX_BYTES >> 20} MiB")
        with open(path, "rb") as f:
            text = f.read().decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not a BVH file (not text: {e.reason} at byte {e.start})") from None
    except OSError as e:
        raise ValueError(f"{path}: cannot read ({e.strerror or e})") from None
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None
    try:
        return _parse(text, path)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None


class _Tokens:
    def __init__(self, text):
        self.lines = text.splitlines()
        self.line = 0
        self.words: list = []

    def next(self, what: str) -> str:
        while not self.words:
            if self.line >= len(self.lines):
                raise ValueError(f"the file ends where {what} should be")
            self.words = self.lines[self.line].split()[::-1]
            self.line += 1
        return self.words.pop()

    def expect(self, word: str):
        got = self.next(repr(word))
        if got != word:
            raise ValueError(f"line {self.line}: expected {word!r}, found {got[:40]!r}")

    def number(self, what: str) -> float:
        word = self.next(what)
        try:
            v = float(word)
        except ValueError:
            raise ValueError(f"line {self.line}: {what} is {word[:40]!r}, not a number") from None
        if not np.isfinite(v) or abs(v) > MAX_ABS_VALUE:
            raise ValueError(f"line {self.line}: {what} is {word[:40]}, not a finite value within +-{MAX_ABS_VALUE:g}")
        return v


def _parse(text: str, path: str) -> MotionClip:
    tok = _Tokens(text)
    if tok.next("HIERARCHY") != "HIERARCHY":
        raise ValueError("not a BVH file (it does not start with HIERARCHY)")
    tok.expect("ROOT")
    joints: list = []
    # Iterative descent: (joint index, whether it has an end site yet) on a stack of open braces.
    stack: list = []
    pending = ("ROOT", -1)
    while True:
        if pending is not None:
            kind, parent = pending
            pending = None
            name = tok.next("a joint name")
            if name == "{":
                raise ValueError(f"line {tok.line}: a {kind} without a name")
            if any(j["name"] == name for j in joints):
                raise ValueError(f"line {tok.line}: joint {name!r} named twice")
            if len(joints) >= MAX_JOINTS:
                raise ValueError(f"more than {MAX_JOINTS} joints")
            if len(stack) >= MAX_DEPTH:
                raise ValueError(f"joints nested more than {MAX_DEPTH} deep")
            tok.expect("{")
            tok.expect("OFFSET")
            offset = np.array([tok.number(f"the OFFSET of {name!r}") for _ in range(3)])
            tok.expect("CHANNELS")
            n = tok.next(f"the channel count of {name!r}")
            if not n.isdigit() or not 0 < int(n) <= 6:
                raise ValueError(f"line {tok.line}: joint {name!r} has a channel count of {n[:20]!r} (1 to 6)")
            channels = tuple(tok.next(f"a channel of {name!r}") for _ in range(int(n)))
            for c in channels:
                if c not in CHANNELS:
                    raise ValueError(f"line {tok.line}: joint {name!r} has an unknown channel {c[:40]!r} "
                                     f"(known: {', '.join(CHANNELS)})")
            if len(set(channels)) != len(channels):
                raise ValueError(f"line {tok.line}: joint {name!r} names a channel twice: {' '.join(channels)}")
            joints.append({"name": name, "parent": parent, "offset": offset, "channels": channels, "end": None})
            stack.append(len(joints) - 1)
            continue
        word = tok.next("'}' or a JOINT")
        if word == "JOINT":
            pending = ("JOINT", stack[-1])
        elif word == "End":
            tok.expect("Site")
            tok.expect("{")
            tok.expect("OFFSET")
            j = joints[stack[-1]]
            if j["end"] is not None:
                raise ValueError(f"line {tok.line}: joint {j['name']!r} has two end sites")
            j["end"] = np.array([tok.number(f"the end site OFFSET of {j['name']!r}") for _ in range(3)])
            tok.expect("}")
        elif word == "}":
            stack.pop()
            if not stack:
                break
        else:
            raise ValueError(f"line {tok.line}: expected JOINT, End Site or '}}', found {word[:40]!r}")
    word = tok.next("MOTION")
    if word == "ROOT":
        raise ValueError(f"line {tok.line}: a second ROOT (one skeleton a file)")
    if word != "MOTION":
        raise ValueError(f"line {tok.line}: expected MOTION after the hierarchy, found {word[:40]!r}")
    tok.expect("Frames:")
    n = tok.next("the frame count")
    if not n.isdigit() or not 0 < int(n) <= MAX_FRAMES:
        raise ValueError(f"line {tok.line}: a frame count of {n[:20]!r} (1 to {MAX_FRAMES})")
    n_frames = int(n)
    tok.expect("Frame")
    tok.expect("Time:")
    dt = tok.number("the frame time")
    if not 1e-5 <= dt <= 1.0:
        raise ValueError(f"line {tok.line}: a frame time of {dt!r} s (1e-5 to 1 s)")
    width = sum(len(j["channels"]) for j in joints)
    if tok.words:
        raise ValueError(f"line {tok.line}: {tok.words[-1][:40]!r} after the frame time")
    rows = [ln for ln in tok.lines[tok.line:] if ln.strip()]
    if len(rows) < n_frames:
        raise ValueError(f"the motion holds {len(rows)} of the {n_frames} frames it announces (truncated?)")
    if len(rows) > n_frames:
        raise ValueError(f"the motion holds {len(rows)} frames, more than the {n_frames} it announces")
    frames = np.empty((n_frames, width))
    for i, ln in enumerate(rows):
        words = ln.split()
        if len(words) != width:
            raise ValueError(f"frame {i} has {len(words)} values; the hierarchy has {width} channels")
        try:
            frames[i] = [float(w) for w in words]
        except ValueError:
            bad = next(w for w in words if not _is_float(w))
            raise ValueError(f"frame {i}: {bad[:40]!r} is not a number") from None
    bad = ~np.isfinite(frames) | (np.abs(frames) > MAX_ABS_VALUE)
    if bad.any():
        i, c = np.argwhere(bad)[0]
        raise ValueError(f"frame {int(i)}, channel {int(c)}: {float(frames[i, c])!r} is not a finite value within "
                         f"+-{MAX_ABS_VALUE:g}")
    out = tuple(Joint(j["name"], j["parent"], j["offset"], j["channels"], j["end"]) for j in joints)
    return MotionClip(out, frames, float(dt), path)


def _is_float(word: str) -> bool:
    try:
        float(word)
        return True
    except ValueError:
        return False
