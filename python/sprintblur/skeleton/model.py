"""The articulated body the skeleton is fitted with: a pelvis, a trunk sheet with the head on
it, and two-segment arms and three-segment legs swinging in the running plane.

Each limb segment's orientation is an *absolute* angle in the x-z plane (0 hangs straight down,
positive swings its distal end forward), so one segment's angle moves its children rigidly and
the joint angles are differences of neighbours. Each limb segment also carries a constant
lateral offset of its distal joint (the feet land nearer the midline than the hips). Sizes are
fractions of the stature from standard anthropometric tables (Winter's segment lengths),
refined per recording by the fit.

The surface is simple on purpose: capsules (tapered) for the limbs, a rounded sheet for the
trunk, a sphere for the head. A point's residual is its signed distance to its segment's
surface; its derivative with respect to anything that moves the segment rigidly is minus the
surface normal dotted with the motion of the point carried along. (The taper's own term, the
radius changing as the point's place along the axis moves, is left out of the Gauss-Newton
step: a few percent of it.)
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

# The time functions, in order: pelvis position, trunk lean (forward from vertical), then the
# absolute angles of the limb segments.
FUNCTIONS = ("pelvis_x", "pelvis_y", "pelvis_z", "trunk",
             "upper_arm_l", "forearm_l", "upper_arm_r", "forearm_r",
             "thigh_l", "shank_l", "foot_l", "thigh_r", "shank_r", "foot_r")
F = {name: i for i, name in enumerate(FUNCTIONS)}
ANGLE_FUNCTIONS = FUNCTIONS[3:]

# Surface pieces a point can belong to.
SEGMENTS = ("trunk", "head", "upper_arm_l", "forearm_l", "upper_arm_r", "forearm_r",
            "thigh_l", "shank_l", "foot_l", "thigh_r", "shank_r", "foot_r")
SEG = {name: i for i, name in enumerate(SEGMENTS)}
LIMB_SEGMENTS = SEGMENTS[2:]
# Per limb segment: (side +1 left / -1 right, chain of limb segments from the root to it).
_CHAIN = {
    "upper_arm_l": ("upper_arm_l",), "forearm_l": ("upper_arm_l", "forearm_l"),
    "upper_arm_r": ("upper_arm_r",), "forearm_r": ("upper_arm_r", "forearm_r"),
    "thigh_l": ("thigh_l",), "shank_l": ("thigh_l", "shank_l"), "foot_l": ("thigh_l", "shank_l", "foot_l"),
    "thigh_r": ("thigh_r",), "shank_r": ("thigh_r", "shank_r"), "foot_r": ("thigh_r", "shank_r", "foot_r"),
}
_SIDE = {s: (1.0 if s.endswith("_l") else -1.0) for s in LIMB_SEGMENTS}

# The global sizes the fit may refine (metres): shared left and right.
SIZE_NAMES = ("trunk", "upper_arm", "forearm", "thigh", "shank")
RADIUS_KINDS = ("trunk", "head", "upper_arm", "forearm", "thigh", "shank", "foot")
# Every shape parameter the fit refines: sizes, the limbs' lateral offsets, the radii's offsets
# and the trunk sheet's offset in front of the hip joints (seen from behind, a radius and the
# depth of an axis under the surface are one unknown; the sides of the limbs tell them apart).
PARAM_COUNT = len(SIZE_NAMES) + len(LIMB_SEGMENTS) + len(RADIUS_KINDS) + 1
_LAT0 = len(SIZE_NAMES)
_RAD0 = _LAT0 + len(LIMB_SEGMENTS)
_FWD = _RAD0 + len(RADIUS_KINDS)
# Anthropometric fractions of stature (Winter, Biomechanics and Motor Control of Human
# Movement, segment lengths): joint heights standing and widths.
_FRACTION = {
    "hip_height": 0.530, "knee_height": 0.285, "ankle_height": 0.039, "shoulder_height": 0.818,
    "elbow_height": 0.630, "wrist_height": 0.485, "c7_height": 0.842, "head_top": 1.0,
    "shoulder_width": 0.259, "hip_width": 0.191, "foot_length": 0.152, "hand_length": 0.108,
}


@dataclass
class Shape:
    """The sizes of one runner (metres)."""

    stature: float
    trunk: float            # hip midpoint to the base of the neck
    shoulder_drop: float    # base of the neck to the shoulder joints, along the trunk
    shoulder_half: float    # lateral offset of each shoulder joint
    hip_half: float         # lateral offset of each hip joint
    upper_arm: float
    forearm: float
    hand: float             # wrist to finger tips (the forearm's capsule goes on to there)
    thigh: float
    shank: float
    foot: float             # ankle to toes
    head_offset: float      # base of the neck to the head's centre, along the trunk
    pelvis_drop: float      # the trunk sheet goes this far below the hip joints ...
    buttock: float          # ... and its lower end this much further back: the buttocks lie well
                            # behind the hip joints (their centres about 0.14 m in front of the
                            # buttocks' surface in an adult of 1.75 m), the chest less so
    trunk_half_width: float
    radius: dict = field(default_factory=dict)   # segment -> (proximal, distal) radius
    calf_back: float = 0.0          # the thigh's and shank's surfaces centred this far behind the
                                    # line of their joints (hamstrings, calf: the muscle is behind the bone)
    heel: float = 0.0               # the foot's sole: from this far behind the ankle ...
    sole_drop: float = 0.0          # ... this far below its axis
    lateral: np.ndarray = field(default_factory=lambda: np.zeros(len(LIMB_SEGMENTS)))
    radius_offset: np.ndarray = field(default_factory=lambda: np.zeros(len(RADIUS_KINDS)))
    trunk_forward: float = 0.0

    @classmethod
    def from_stature(cls, stature: float) -> "Shape":
        h = float(stature)
        if not 1.0 <= h <= 2.3:
            raise ValueError(f"stature must be within 1.0..2.3 m, got {stature}")
        f = _FRACTION
        k = h / 1.75
        radius = {"trunk": (0.095 * k, 0.095 * k), "head": (0.095 * k, 0.095 * k),
                  "upper_arm": (0.045 * k, 0.037 * k), "forearm": (0.035 * k, 0.028 * k),
                  "thigh": (0.070 * k, 0.050 * k), "shank": (0.048 * k, 0.035 * k), "foot": (0.035 * k, 0.025 * k)}
        return cls(stature=h, trunk=(f["c7_height"] - f["hip_height"]) * h, shoulder_drop=0.03 * h,
                   shoulder_half=0.42 * f["shoulder_width"] * h, hip_half=0.27 * f["hip_width"] * h,
                   upper_arm=(f["shoulder_height"] - f["elbow_height"]) * h,
                   forearm=(f["elbow_height"] - f["wrist_height"]) * h, hand=0.8 * f["hand_length"] * h,
                   thigh=(f["hip_height"] - f["knee_height"]) * h, shank=(f["knee_height"] - f["ankle_height"]) * h,
                   foot=0.75 * f["foot_length"] * h, head_offset=0.09 * h, pelvis_drop=0.06 * h, buttock=0.025 * h,
                   trunk_half_width=0.045 * h, radius=radius, heel=0.2 * f["foot_length"] * h, calf_back=0.008 * h,
                   sole_drop=f["ankle_height"] * h - radius["foot"][0])

    def length(self, seg: str) -> float:
        return getattr(self, _KIND[seg])

    def sizes(self) -> np.ndarray:
        return np.array([getattr(self, n) for n in SIZE_NAMES])

    def with_sizes(self, values) -> "Shape":
        return replace(self, **{n: float(v) for n, v in zip(SIZE_NAMES, values)})

    def params(self) -> np.ndarray:
        return np.concatenate([self.sizes(), self.lateral, self.radius_offset, [self.trunk_forward]])

    def with_params(self, x) -> "Shape":
        x = np.asarray(x, dtype=np.float64)
        out = self.with_sizes(x[:_LAT0])
        out.lateral = x[_LAT0:_RAD0].copy()
        out.radius_offset = x[_RAD0:_FWD].copy()
        out.trunk_forward = float(x[_FWD])
        return out


_KIND = {s: s[:-2] for s in LIMB_SEGMENTS}


def direction(phi):
    """Unit vector (n, 3) of a limb segment at absolute angle phi (radians)."""
    return np.stack([np.sin(phi), np.zeros_like(phi), -np.cos(phi)], axis=-1)


def _turn(v):
    """d/dphi of a vector turned by phi about -y: (-v_z, 0, v_x)."""
    return np.stack([-v[..., 2], np.zeros(v.shape[:-1]), v[..., 0]], axis=-1)


@dataclass
class Pose:
    """Joint positions (n, 3) at n times, by name, and what the surface needs."""

    joint: dict
    trunk_dir: np.ndarray
    seg_start: dict       # segment -> (n, 3) proximal end of its surface's axis
    seg_end: dict         # segment -> (n, 3) distal end of its surface's axis
    pivot: dict = None    # limb segment -> (n, 3) the joint it turns about


def pose(shape: Shape, values) -> Pose:
    """Forward kinematics: the pose at n times from the function values (n, len(FUNCTIONS))."""
    v = np.asarray(values, dtype=np.float64)
    p = v[:, :3]
    th = v[:, F["trunk"]]
    up = np.stack([np.sin(th), np.zeros_like(th), np.cos(th)], axis=-1)
    ey = np.array([0.0, 1.0, 0.0])
    fwd = np.stack([np.cos(th), np.zeros_like(th), -np.sin(th)], axis=-1)
    j = {"pelvis": p, "neck": p + shape.trunk * up}
    j["head"] = j["neck"] + shape.head_offset * up
    sheet = shape.trunk_forward * fwd
    start, end = {"trunk": p - shape.pelvis_drop * up - shape.buttock * fwd + sheet}, {"trunk": j["neck"] + sheet}
    start["head"] = end["head"] = j["head"]
    lat = dict(zip(LIMB_SEGMENTS, shape.lateral))
    pivot = {}
    for side, tag in ((1.0, "l"), (-1.0, "r")):
        name = "left" if tag == "l" else "right"
        sh = p + (shape.trunk - shape.shoulder_drop) * up + side * shape.shoulder_half * ey
        el = sh + shape.upper_arm * direction(v[:, F[f"upper_arm_{tag}"]]) + lat[f"upper_arm_{tag}"] * ey
        d_fa = direction(v[:, F[f"forearm_{tag}"]])
        wr = el + shape.forearm * d_fa + lat[f"forearm_{tag}"] * ey
        hip = p + side * shape.hip_half * ey
        kn = hip + shape.thigh * direction(v[:, F[f"thigh_{tag}"]]) + lat[f"thigh_{tag}"] * ey
        an = kn + shape.shank * direction(v[:, F[f"shank_{tag}"]]) + lat[f"shank_{tag}"] * ey
        phi_f = v[:, F[f"foot_{tag}"]]
        d_f, sole = direction(phi_f), direction(phi_f - np.pi / 2) * shape.sole_drop
        toe = an + shape.foot * d_f + lat[f"foot_{tag}"] * ey
        j.update({f"{name}_shoulder": sh, f"{name}_elbow": el, f"{name}_wrist": wr, f"{name}_hip": hip,
                  f"{name}_knee": kn, f"{name}_ankle": an, f"{name}_toe": toe})
        back_th = -shape.calf_back * direction(v[:, F[f"thigh_{tag}"]] + np.pi / 2)
        back_sh = -shape.calf_back * direction(v[:, F[f"shank_{tag}"]] + np.pi / 2)
        start.update({f"upper_arm_{tag}": sh, f"forearm_{tag}": el, f"thigh_{tag}": hip + back_th,
                      f"shank_{tag}": kn + back_sh, f"foot_{tag}": an - shape.heel * d_f + sole})
        end.update({f"upper_arm_{tag}": el, f"forearm_{tag}": wr + shape.hand * d_fa, f"thigh_{tag}": kn + back_th,
                    f"shank_{tag}": an + back_sh, f"foot_{tag}": toe + sole})
        pivot.update({f"upper_arm_{tag}": sh, f"forearm_{tag}": el, f"thigh_{tag}": hip, f"shank_{tag}": kn,
                      f"foot_{tag}": an})
    return Pose(j, up, start, end, pivot)


def closest(shape: Shape, ps: Pose, seg: str, q):
    """Per point q (n, 3) on segment ``seg`` posed by ps (n rows): (signed distance to the
    surface, unit normal, fraction along the segment)."""
    a, b = ps.seg_start[seg], ps.seg_end[seg]
    if seg == "head":
        d = q - a
        s = np.zeros(len(q))
        c = a
    else:
        ab = b - a
        s = np.clip(np.einsum("ij,ij->i", q - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
        c = a + s[:, None] * ab
        if seg == "trunk":
            c = c.copy()
            c[:, 1] = a[:, 1] + np.clip(q[:, 1] - a[:, 1], -shape.trunk_half_width, shape.trunk_half_width)
        d = q - c
    kind = _KIND.get(seg, seg)
    r0, r1 = shape.radius[kind]
    off = shape.radius_offset[RADIUS_KINDS.index(kind)]
    r0, r1 = r0 + off, r1 + off
    dist = np.linalg.norm(d, axis=1)
    n = d / np.maximum(dist, 1e-9)[:, None]
    return dist - (r0 + s * (r1 - r0)), n, s


def distances(shape: Shape, ps: Pose, q, segments=SEGMENTS) -> np.ndarray:
    """(n, len(segments)) signed distance of every point to every segment's surface."""
    return np.stack([closest(shape, ps, s, q)[0] for s in segments], axis=1)


def jacobian(shape: Shape, ps: Pose, values, q, seg_index):
    """Residuals r (n,), d r / d function values (n, len(FUNCTIONS)) and d r / d sizes and
    lateral offsets (n, len(SIZE_NAMES) + len(LIMB_SEGMENTS)) for points q assigned to
    segments seg_index, the pose ps evaluated at each point's own time."""
    n = len(q)
    r = np.zeros(n)
    normal = np.zeros((n, 3))
    frac = np.zeros(n)
    for k, seg in enumerate(SEGMENTS):
        m = seg_index == k
        if m.any():
            sub = Pose({}, ps.trunk_dir[m], {seg: ps.seg_start[seg][m]}, {seg: ps.seg_end[seg][m]})
            r[m], normal[m], frac[m] = closest(shape, sub, seg, q[m])
    g = np.zeros((n, len(FUNCTIONS)))
    gs = np.zeros((n, PARAM_COUNT))
    for k, seg in enumerate(SEGMENTS):        # a larger radius brings the surface nearer
        gs[seg_index == k, _RAD0 + RADIUS_KINDS.index(_KIND.get(seg, seg))] = -1.0
    g[:, :3] = -normal                             # every segment moves with the pelvis
    v = np.asarray(values)
    th = v[:, F["trunk"]]
    up = ps.trunk_dir
    up_d = np.stack([np.cos(th), np.zeros_like(th), -np.sin(th)], axis=-1)
    p = ps.joint["pelvis"]
    body = (seg_index == SEG["trunk"]) | (seg_index == SEG["head"])
    rel = q - p
    g[body, F["trunk"]] = -np.einsum("ij,ij->i", normal[body], -_turn(rel[body]))
    gs[body, SIZE_NAMES.index("trunk")] = -np.einsum("ij,ij->i", normal[body], up[body]) * np.where(
        seg_index[body] == SEG["head"], 1.0, frac[body])
    sheet = seg_index == SEG["trunk"]
    gs[sheet, _FWD] = -np.einsum("ij,ij->i", normal[sheet], up_d[sheet])
    for seg in LIMB_SEGMENTS:
        m = seg_index == SEG[seg]
        if not m.any():
            continue
        nm = normal[m]
        chain = _CHAIN[seg]
        if seg.startswith(("upper", "fore")):   # arms hang from the trunk
            g[m, F["trunk"]] = -np.einsum("ij,ij->i", nm, (shape.trunk - shape.shoulder_drop) * up_d[m])
            gs[m, SIZE_NAMES.index("trunk")] = -np.einsum("ij,ij->i", nm, up[m])
        for parent in chain[:-1]:                # a parent's turn carries its children along
            phi = v[m, F[parent]]
            d_dir = np.stack([np.cos(phi), np.zeros_like(phi), np.sin(phi)], axis=-1)
            g[m, F[parent]] = -np.einsum("ij,ij->i", nm, shape.length(parent) * d_dir)
            gs[m, SIZE_NAMES.index(_KIND[parent])] = -np.einsum("ij,ij->i", nm, direction(phi))
            gs[m, _LAT0 + LIMB_SEGMENTS.index(parent)] = -nm[:, 1]
        # The segment turns about its joint (its surface's axis can lie off it: the heel, the calf).
        a = ps.pivot[seg][m]
        g[m, F[seg]] = -np.einsum("ij,ij->i", nm, _turn(q[m] - a))
        s = frac[m]
        if _KIND[seg] in SIZE_NAMES:
            gs[m, SIZE_NAMES.index(_KIND[seg])] = -np.einsum("ij,ij->i", nm, direction(v[m, F[seg]])) * s
        gs[m, _LAT0 + LIMB_SEGMENTS.index(seg)] = -nm[:, 1] * s
    return r, g, gs
