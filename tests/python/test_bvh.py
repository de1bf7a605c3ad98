"""The BVH reader: forward kinematics against poses worked out by hand, the shared motion capture
files, and broken files refused with a ValueError naming the file."""
import numpy as np
import pytest

from conftest import shared_file
from sprintblur.io.bvh import read_bvh

SMALL = """HIERARCHY
ROOT base
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT arm
  {
    OFFSET 0 1 0
    CHANNELS 2 Zrotation Xrotation
    End Site
    {
      OFFSET 0 0 1
    }
  }
  JOINT leg
  {
    OFFSET 0 -1 0
    CHANNELS 2 Xrotation Zrotation
    End Site
    {
      OFFSET 0 0 1
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.01
0 0 0 0 0 0 0 0 0 0
1 2 3 90 0 0 0 90 90 90
"""


def _write(tmp_path, text, name="clip.bvh"):
    p = tmp_path / name
    p.write_bytes(text.encode() if isinstance(text, str) else text)
    return p


def test_forward_kinematics_equals_poses_worked_out_by_hand(tmp_path):
    clip = read_bvh(_write(tmp_path, SMALL))
    assert clip.names == ("base", "arm", "leg") and clip.n_frames == 2 and clip.frame_time == 0.01
    assert [j.parent for j in clip.joints] == [-1, 0, 0]
    rot, pos = clip.forward_kinematics()
    ends = clip.end_site_positions(rot, pos)
    # Frame 0: the rest pose, offsets as given.
    np.testing.assert_allclose(pos[0], [[0, 0, 0], [0, 1, 0], [0, -1, 0]], atol=1e-12)
    np.testing.assert_allclose(ends["arm"][0], [0, 1, 1], atol=1e-12)
    # Frame 1: the root moved to (1, 2, 3) and turned 90 deg about z: (0, 1, 0) -> (-1, 0, 0).
    np.testing.assert_allclose(pos[1, 0], [1, 2, 3], atol=1e-12)
    np.testing.assert_allclose(pos[1, 1], [0, 2, 3], atol=1e-12)
    np.testing.assert_allclose(pos[1, 2], [2, 2, 3], atol=1e-12)
    # arm: Rz(90) Rz(0) Rx(90) (0, 0, 1): Rx(90) takes it to (0, -1, 0), Rz(90) to (1, 0, 0).
    np.testing.assert_allclose(ends["arm"][1], [1, 2, 3], atol=1e-12)
    # leg, channels in the other order: Rz(90) Rx(90) Rz(90) (0, 0, 1) = Rz(90) (0, -1, 0) = (1, 0, 0)...
    # ... whereas Rz Rz Rx would give (0, 0, 1) -> (0, -1, 0) -> (1, 0, 0) -> (0, 1, 0): the order counts.
    np.testing.assert_allclose(ends["leg"][1], pos[1, 2] + [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(rot[1, 2] @ rot[1, 2].T, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("name, frames", [("09_03.bvh", 129), ("09_07.bvh", 139)])
def test_the_shared_motion_capture_files(name, frames):
    clip = read_bvh(shared_file("mocap", name))
    assert clip.n_frames == frames and abs(clip.frame_time - 1 / 120) < 1e-6
    assert len(clip.joints) == 31 and clip.frames.shape == (frames, 96)
    rot, pos = clip.forward_kinematics()
    hip, knee, ankle = (clip.index(n) for n in ("LeftUpLeg", "LeftLeg", "LeftFoot"))
    leg = np.linalg.norm(pos[:, knee] - pos[:, hip], axis=1) + np.linalg.norm(pos[:, ankle] - pos[:, knee], axis=1)
    np.testing.assert_allclose(leg, 15.26, atol=0.01)      # rigid bones: the same in every frame
    travel = pos[-1, 0] - pos[1, 0]
    assert travel[2] > 50 and abs(travel[0]) < 5            # the runner goes along +z, y up
    assert np.ptp(pos[1:, 0, 1]) < 3 and pos[1:, 0, 1].min() > 10


_GOOD_TAIL = "MOTION\nFrames: 1\nFrame Time: 0.01\n0 0 0 0 0 0\n"
_ROOT = "HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n"
BROKEN = {
    "empty": ("", "ends where"),
    "binary": (b"\xff\xfe\x00\x01" * 10, "not text"),
    "no hierarchy": ("MOTION\nFrames: 1\n", "does not start with HIERARCHY"),
    "root without name": ("HIERARCHY\nROOT {\n", "without a name"),
    "short offset": ("HIERARCHY\nROOT a\n{\n OFFSET 0 0\n CHANNELS 6", "OFFSET of 'a' is 'CHANNELS'"),
    "offset not a number": ("HIERARCHY\nROOT a\n{\n OFFSET 0 x 0\n", "'x', not a number"),
    "unknown channel": (_ROOT.replace("Xrotation\n", "Wrotation\n") + "}\n" + _GOOD_TAIL, "unknown channel 'Wrotation'"),
    "channel count 7": (_ROOT.replace("CHANNELS 6", "CHANNELS 7"), "channel count of '7'"),
    "fewer channels than counted": (_ROOT.replace("Yrotation Xrotation", "Yrotation") + " JOINT b\n", "unknown channel 'JOINT'"),
    "repeated channel": (_ROOT.replace("Yrotation", "Zrotation") + "}\n" + _GOOD_TAIL, "names a channel twice"),
    "unbalanced braces": (_ROOT + " JOINT b\n {\n OFFSET 0 1 0\n CHANNELS 1 Zrotation\n }\n", "ends where"),
    "joint named twice": (_ROOT + " JOINT a\n {\n", "named twice"),
    "no motion": (_ROOT + "}\n", "ends where MOTION"),
    "second root": (_ROOT + "}\nROOT b\n", "a second ROOT"),
    "frame count not a number": (_ROOT + "}\nMOTION\nFrames: many\n", "frame count of 'many'"),
    "no frames": (_ROOT + "}\nMOTION\nFrames: 0\nFrame Time: 0.01\n", "frame count of '0'"),
    "frame time zero": (_ROOT + "}\nMOTION\nFrames: 1\nFrame Time: 0\n0 0 0 0 0 0\n", "frame time of 0.0"),
    "truncated motion": (_ROOT + "}\nMOTION\nFrames: 3\nFrame Time: 0.01\n0 0 0 0 0 0\n", "holds 1 of the 3 frames"),
    "more frames than announced": (_ROOT + "}\n" + _GOOD_TAIL + "0 0 0 0 0 0\n", "more than the 1"),
    "short frame": (_ROOT + "}\nMOTION\nFrames: 1\nFrame Time: 0.01\n0 0 0 0 0\n", "has 5 values; the hierarchy has 6"),
    "value not a number": (_ROOT + "}\nMOTION\nFrames: 1\nFrame Time: 0.01\n0 0 0 0 abc 0\n", "'abc' is not a number"),
    "NaN value": (_ROOT + "}\nMOTION\nFrames: 1\nFrame Time: 0.01\n0 0 0 0 nan 0\n", "channel 4: nan"),
    "absurd value": (_ROOT + "}\nMOTION\nFrames: 1\nFrame Time: 0.01\n0 0 1e9 0 0 0\n", "channel 2"),
    "two end sites": (_ROOT + " End Site\n {\n OFFSET 0 0 1\n }\n End Site\n {\n OFFSET 0 0 1\n }\n}\n" + _GOOD_TAIL,
                      "two end sites"),
}


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_a_broken_file_is_refused_naming_it(tmp_path, case):
    text, message = BROKEN[case]
    path = _write(tmp_path, text, "broken.bvh")
    with pytest.raises(ValueError) as e:
        read_bvh(path)
    assert str(path) in str(e.value) and message in str(e.value), str(e.value)


def test_a_missing_file_and_a_folder_are_refused(tmp_path):
    for path in (tmp_path / "none.bvh", tmp_path):
        with pytest.raises(ValueError, match="cannot read"):
            read_bvh(path)
