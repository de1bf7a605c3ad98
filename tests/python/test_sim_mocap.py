"""The simulated body moved by real motion capture (the shared CMU files), retargeted to its own
proportions, with the sprint's forward motion."""
import numpy as np
import pytest

from conftest import shared_file
from sprintblur.io.bvh import read_bvh
from sprintblur.sim import SimConfig, simulate
from sprintblur.sim.body import SEGMENT_INDEX
from sprintblur.sim.mocap import _C, MocapKinematics
from sprintblur.sim.simulator import body_and_kinematics

FILES = ("09_03.bvh", "09_07.bvh")


def _kin(name, **kw):
    path = str(shared_file("mocap", name))
    body, kin = body_and_kinematics(SimConfig(motion=path, **kw))
    return body, kin, kin.segments, read_bvh(path)


@pytest.mark.parametrize("name", FILES)
def test_the_segments_follow_the_clips_bones_with_the_bodys_lengths(name):
    body, kin, seg, clip = _kin(name)
    assert 0.6 < seg.stride_s < 0.9                      # one stride of a ~170 steps/min run
    t = np.linspace(0.5, 5.0, 400)
    rot, pos = kin.pose(t)
    # The body's own segment lengths, whatever the clip's: hip-knee and knee-ankle stay fixed.
    for side in ("l", "r"):
        th, sh, ft = (SEGMENT_INDEX[f"{n}_{side}"] for n in ("thigh", "shank", "foot"))
        for a, b in ((th, sh), (sh, ft)):
            length = np.linalg.norm(pos[:, b] - pos[:, a], axis=1)
            np.testing.assert_allclose(length, np.linalg.norm(body.offset[b]), atol=1e-9)
    # Away from the planted stance, each arm segment lies along the clip's bone at that phase.
    phase = seg._warp(seg._phase(t), seg._duty(t))
    crot, cpos = clip.forward_kinematics(seg._loop)
    k = np.arange(len(seg._loop))
    r0, p0 = seg._pose_at_phase(k / len(seg._loop))
    for a, b, ours, child in (("LeftArm", "LeftForeArm", "upper_arm_l", "forearm_l"),
                              ("RightForeArm", "RightHand", "forearm_r", "hand_r")):
        bone = (cpos[:, clip.index(b)] - cpos[:, clip.index(a)]) @ _C.T
        mine = p0[:, SEGMENT_INDEX[child]] - p0[:, SEGMENT_INDEX[ours]]
        cos = np.einsum("mi,mi->m", bone, mine) / np.linalg.norm(bone, axis=1) / np.linalg.norm(mine, axis=1)
        assert cos.min() > 0.999, (ours, cos.min())
    assert np.isfinite(phase).all()


@pytest.mark.parametrize("name", FILES)
def test_contacts_alternate_and_the_planted_foot_holds(name):
    body, kin, seg, _ = _kin(name)
    c = seg.contacts(5.3, 0.0)
    assert 18 <= len(c["touchdown"]) <= 30
    assert (np.diff(c["foot"]) != 0).all()                # left, right, left, ...
    assert (c["toe_off"] > c["touchdown"]).all() and (np.diff(c["touchdown"]) > 0.1).all()
    late = c["touchdown"] > 2.0                           # at speed: no longer than the sprint's contact time
    ct = (c["toe_off"] - c["touchdown"])[late]
    assert np.all((ct > 0.03) & (ct < 0.105 + 0.01))
    for i in np.flatnonzero(late)[:4]:
        # The truth's contact is the posed foot's: its lowest sole point stays on the track
        # (within 2 cm of the lowest it has been) up to the toe-off, and has left it 5 ms later.
        # The ball of the foot holds its place meanwhile, while the body runs on.
        tt = np.append(np.linspace(c["touchdown"][i], c["toe_off"][i] - 1e-3, 15), c["toe_off"][i] + 0.005)
        rot, pos = kin.pose(tt)
        f = SEGMENT_INDEX["foot_l" if c["foot"][i] == 0 else "foot_r"]
        low = (np.einsum("mij,kj->mki", rot[:, f], body.sole_points) + pos[:, f][:, None])[..., 2].min(axis=1)
        assert np.all(low[:-1] <= np.minimum.accumulate(low[:-1]) + 0.02) and low[-1] > low.min() + 0.02
        ball = seg._ball(rot[:-1], pos[:-1], f)
        run = seg.distance(tt[-2]) - seg.distance(tt[0])
        assert abs(ball[-1, 0] - ball[0, 0]) < 0.25 * run
    # Every body point stays within the caster's speed bound (sampled every 0.5 ms).
    t = np.arange(0.5, 5.0, 0.0005)
    rot, pos = kin.pose(t)
    speed = np.linalg.norm(np.diff(pos[:, :15], axis=0), axis=2).max(axis=1) / 0.0005
    assert (speed < 0.8 * seg.segment_velocity_bound(t[1:])).all()


def test_the_file_cadence_plays_the_clip_at_its_own_rate():
    _, kin, seg, _ = _kin("09_03.bvh", motion_cadence="file")
    a, b = kin.pose(np.array([2.0, 2.0 + seg.stride_s]))
    upper = [SEGMENT_INDEX[n] for n in ("pelvis", "trunk", "head", "upper_arm_l", "forearm_l", "upper_arm_r")]
    np.testing.assert_allclose(a[0, upper], a[1, upper], atol=1e-9)   # a stride later: the same upper body
    assert abs(b[1, 0, 0] - b[0, 0, 0] - (seg.distance(2.0 + seg.stride_s) - seg.distance(2.0))) < 1e-9


def test_a_clip_without_a_joint_the_body_needs_is_refused(tmp_path):
    text = ("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation "
            "Xrotation\n End Site\n {\n OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 3\nFrame Time: 0.01\n"
            + "0 0 0 0 0 0\n" * 3)
    p = tmp_path / "hips.bvh"
    p.write_text(text)
    body, _ = body_and_kinematics(SimConfig())
    with pytest.raises(ValueError, match=r"hips.bvh: no joint for the trunk \(looked for Spine1"):
        MocapKinematics(body, SimConfig().sprint, str(p))


def test_a_motion_run_has_its_own_key_and_the_default_keeps_its():
    path = str(shared_file("mocap", "09_07.bvh"))
    assert SimConfig(motion=path).key() != SimConfig().key()
    assert "motion_cadence" not in SimConfig().to_dict() and "motion_digest" in SimConfig(motion=path).to_dict()
    assert SimConfig.from_dict(SimConfig(motion=path).to_dict()) == SimConfig(motion=path)
    with pytest.raises(ValueError, match="motion_cadence"):
        SimConfig(motion=path, motion_cadence="double")


@pytest.mark.slow
@pytest.mark.parametrize("name", FILES)
def test_a_motion_run_is_seen_and_found_as_the_default_run(default_rec, name):
    import sprintblur

    rec = simulate(SimConfig(motion=str(shared_file("mocap", name))), cache=True)
    ratio = rec.runner_counts().mean() / default_rec.runner_counts().mean()
    assert abs(ratio - 1.0) <= 0.15
    study = sprintblur.run_study(rec, methods=["sor", "proposed"], check_plausible=False)
    precision, recall = study.selection.scores
    assert precision >= 0.95 and recall >= 0.95
    g = {m: study.geometry[m]["summary"]["all"]["mean_error"] for m in ("sor", "proposed")}
    assert g["proposed"] < 0.6 * g["sor"]
    # The truth is exact: each runner point lies on the body posed at its frame's reference time.
    assert np.isfinite(rec.truth[rec.labels == 0]).all()


def test_the_smallest_turns_take_each_vector_onto_the_other():
    from sprintblur.sim.mocap import _turns

    u = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.3, -0.2, 0.9]])
    d = np.array([[0.0, 0.99, -0.14], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [-0.3, 0.2, -0.9]])
    r = _turns(u, d)
    np.testing.assert_allclose(np.einsum("mij,mj->mi", r, u / np.linalg.norm(u, axis=1, keepdims=True)),
                               d / np.linalg.norm(d, axis=1, keepdims=True), atol=1e-12)
    np.testing.assert_allclose(r @ np.swapaxes(r, 1, 2), np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)


@pytest.mark.slow
def test_the_steps_of_a_motion_capture_run_keep_their_feet():
    # 09_07: the clip's feet land near the midline and its steps are uneven (0.18 s and 0.27 s
    # in turn), so many contacts' points lie on the other foot's side of the torso's line. Each
    # contact the analysis reports is a true one on its own foot; at most one is placed between
    # its neighbours, none is doubled (by the side alone: 26 steps for 23, four of them placed,
    # two on the wrong foot). Two touchdowns are still off by more than 0.06 s (docs/results.md).
    from sprintblur.sprint import analyze_sprint

    rec = simulate(SimConfig(motion=str(shared_file("mocap", "09_07.bvh"))), cache=True)
    a = analyze_sprint(rec)
    o = a.profile["time_origin"]
    steps = [s for s in a.profile["steps"] if s["touchdown"] + o > 0.05]
    tc = rec.contacts[rec.contacts[:, 2] > 0.05]
    assert sum(not s["detected"] for s in steps) <= 1
    matched = set()
    for s in steps:
        if not s["detected"]:
            continue
        j = int(np.argmin(np.abs(tc[:, 2] - (s["touchdown"] + o))))
        assert s["foot"] == ("left" if tc[j, 1] == 0 else "right"), s["touchdown"] + o
        if abs(tc[j, 2] - (s["touchdown"] + o)) < 0.06:
            matched.add(j)
    assert len(matched) >= len(tc) - 2 and len(steps) <= len(tc)
