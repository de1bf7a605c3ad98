"""What the fitted skeleton reports: the 15 joint centres, their confidence, and the joint angles
a coach reads, at the frames' reference times or at any time of the run."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fit import Fit
from .model import F, SEG, pose

JOINT_NAMES = ("head", "neck", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist",
               "right_wrist", "pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle",
               "right_ankle")
# The segments whose points place each joint (a joint is as sure as the points beside it).
_SUPPORT = {"head": ("head",), "neck": ("trunk", "head"), "pelvis": ("trunk",)}
for _side, _t in (("left", "l"), ("right", "r")):
    _SUPPORT.update({f"{_side}_shoulder": ("trunk", f"upper_arm_{_t}"),
                     f"{_side}_elbow": (f"upper_arm_{_t}", f"forearm_{_t}"), f"{_side}_wrist": (f"forearm_{_t}",),
                     f"{_side}_hip": (f"thigh_{_t}",), f"{_side}_knee": (f"thigh_{_t}", f"shank_{_t}"),
                     f"{_side}_ankle": (f"shank_{_t}", f"foot_{_t}")})
SUPPORT_SCALE = 6.0     # inlier points on a joint's segments (a frame and its neighbours) for confidence 0.63
INLIER_M = 0.04

ANGLE_NAMES = ("hip_flexion_left", "hip_flexion_right", "knee_flexion_left", "knee_flexion_right",
               "ankle_dorsiflexion_left", "ankle_dorsiflexion_right", "shoulder_flexion_left",
               "shoulder_flexion_right", "elbow_flexion_left", "elbow_flexion_right", "trunk_lean",
               "thigh_velocity_left", "thigh_velocity_right", "shank_velocity_left", "shank_velocity_right")


def joints_of(fitted: Fit, t) -> np.ndarray:
    """(n, 15, 3) joint centres at times t."""
    tt = np.atleast_1d(np.asarray(t, dtype=np.float64))
    ps = fitted.pose(tt)
    out = np.stack([ps.joint[n] for n in JOINT_NAMES], axis=1)
    return out if fitted.heading is None else fitted.heading.unstraighten(out, tt)


def angles_of(fitted: Fit, t) -> dict:
    """Joint angles (degrees) and segment angular velocities (deg/s) at times t, in the running
    plane: flexion is forward swing of the distal segment relative to the proximal one (the knee:
    the shank folding back), the trunk's lean is forward from vertical."""
    t = np.atleast_1d(np.asarray(t, dtype=np.float64))
    v = np.degrees(fitted.values(t))
    w = np.degrees(fitted.values(t, derivative=True))
    out = {"trunk_lean": v[:, F["trunk"]]}
    for side, tag in (("left", "l"), ("right", "r")):
        th, sh, ft = v[:, F[f"thigh_{tag}"]], v[:, F[f"shank_{tag}"]], v[:, F[f"foot_{tag}"]]
        out[f"hip_flexion_{side}"] = th + v[:, F["trunk"]]
        out[f"knee_flexion_{side}"] = th - sh
        out[f"ankle_dorsiflexion_{side}"] = ft - sh - 90.0
        out[f"shoulder_flexion_{side}"] = v[:, F[f"upper_arm_{tag}"]] + v[:, F["trunk"]]
        out[f"elbow_flexion_{side}"] = v[:, F[f"forearm_{tag}"]] - v[:, F[f"upper_arm_{tag}"]]
        out[f"thigh_velocity_{side}"] = w[:, F[f"thigh_{tag}"]]
        out[f"shank_velocity_{side}"] = w[:, F[f"shank_{tag}"]]
    return {k: out[k] for k in ANGLE_NAMES}


def confidence_of(fitted: Fit, frame_of_sample, n_frames: int) -> np.ndarray:
    """(n_frames, 15) in [0, 1): how many of the fit's points near their surface each joint's
    segments held in the frame and its two neighbours."""
    seg, r = fitted.segment, fitted.residual
    ok = (seg >= 0) & (np.abs(np.nan_to_num(r, nan=np.inf)) < INLIER_M)
    counts = np.zeros((n_frames, len(SEG)))
    np.add.at(counts, (frame_of_sample[ok], seg[ok]), 1.0)
    near = counts.copy()
    near[1:] += counts[:-1]
    near[:-1] += counts[1:]
    out = np.empty((n_frames, len(JOINT_NAMES)))
    for j, name in enumerate(JOINT_NAMES):
        n = np.min([near[:, SEG[s]] for s in _SUPPORT[name]], axis=0)
        out[:, j] = 1.0 - np.exp(-n / SUPPORT_SCALE)
    return out


@dataclass
class Skeleton:
    """The runner's skeleton over a recording (track axes, metres, seconds, degrees)."""

    joint_names: tuple
    times: np.ndarray            # (T,) the frames' reference times
    positions: np.ndarray        # (T, 15, 3)
    confidence: np.ndarray       # (T, 15)
    angles: dict                 # name -> (T,) degrees (velocities: deg/s)
    stature: float               # the stature used (given or estimated)
    stature_given: bool
    sizes: dict                  # segment lengths found (m)
    fit: Fit

    def at(self, t) -> np.ndarray:
        """(15, 3) joint centres at time t (or (n, 15, 3) for n times) within the run."""
        tt = np.asarray(t, dtype=np.float64)
        flat = np.atleast_1d(tt)
        lo, hi = self.fit.knots.start, self.fit.knots.end
        if not np.isfinite(flat).all() or flat.min() < lo - 1e-9 or flat.max() > hi + 1e-9:
            raise ValueError(f"skeleton times must be within the run, {lo:.3f} to {hi:.3f} s")
        out = joints_of(self.fit, flat)
        return out[0] if tt.ndim == 0 else out

    def low_confidence_joints(self, below: float = 0.5) -> list:
        """The joints whose confidence over the run is on average below ``below`` (mostly unseen)."""
        return [n for n, c in zip(self.joint_names, self.confidence.mean(axis=0)) if c < below]

    def angles_at(self, t) -> dict:
        return angles_of(self.fit, t)


__all__ = ["JOINT_NAMES", "ANGLE_NAMES", "Skeleton", "joints_of", "angles_of", "confidence_of", "pose"]
