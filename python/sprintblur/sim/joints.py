"""The body's joint centres in the truth: 15 joints, named and ordered as the skeleton tracker
reports them, from the segments' poses.

How each is defined (the segments of ``body.SEGMENTS``, each posed by its rotation about its
origin, the joint it hangs from):
- ``head``: the centre of the skull (the ellipsoid the head is lofted from), in the head's frame;
- ``neck``: the base of the neck (C7), the head segment's origin;
- ``left_/right_shoulder``, ``_elbow``, ``_wrist``: the origins of the upper arm, forearm and hand
  (the glenohumeral joint, the elbow, the wrist);
- ``pelvis``: the midpoint of the hip joints, the pelvis segment's origin;
- ``left_/right_hip``, ``_knee``, ``_ankle``: the origins of the thigh, shank and foot.
"""
from __future__ import annotations

import numpy as np

from .body import SEGMENT_INDEX

JOINT_NAMES = ("head", "neck", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist",
               "right_wrist", "pelvis", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle",
               "right_ankle")
# The segment whose origin each joint is, and the head's centre in its frame (1.75 m person).
_ORIGIN_OF = {"neck": "head", "left_shoulder": "upper_arm_l", "right_shoulder": "upper_arm_r",
              "left_elbow": "forearm_l", "right_elbow": "forearm_r", "left_wrist": "hand_l", "right_wrist": "hand_r",
              "pelvis": "pelvis", "left_hip": "thigh_l", "right_hip": "thigh_r", "left_knee": "shank_l",
              "right_knee": "shank_r", "left_ankle": "foot_l", "right_ankle": "foot_r"}
_HEAD_CENTRE = np.array([0.025, 0.0, 0.165])


def joint_positions(body, rot, pos) -> np.ndarray:
    """(M, 15, 3) joint centres from segment rotations (M, S, 3, 3) and origins (M, S, 3)."""
    out = np.empty(rot.shape[:1] + (len(JOINT_NAMES), 3))
    h = SEGMENT_INDEX["head"]
    out[:, 0] = pos[:, h] + rot[:, h] @ (_HEAD_CENTRE * body.height / 1.75)
    for i, name in enumerate(JOINT_NAMES[1:], start=1):
        out[:, i] = pos[:, SEGMENT_INDEX[_ORIGIN_OF[name]]]
    return out
