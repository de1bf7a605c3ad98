"""The simulated body moved by motion capture: each segment follows the rotation of its joint in a
BVH clip (``io.bvh``), retargeted to the simulated body's proportions, while the forward motion
comes from the sprint model or a measured sprint.

Retargeting. The clip's axes (y up, running along +z, +x to the runner's left: the CMU files)
become track axes by a fixed rotation C. A joint's world rotation relative to the clip's
reference frame (its first frame, a T-pose in the CMU files), G(t) = C W(t) W(ref)^T C^T,
turns the segment it drives; a segment whose rest direction differs from the reference pose's
bone (the arms: hanging in the body's rest pose, out to the side in a T-pose) is first turned
onto that bone (Q, the smallest rotation doing it), so R(t) = G(t) Q and the segment lies along
the clip's bone at every frame. Joint positions then follow from the body's own segment lengths,
so stature and build stay the simulated body's. The pelvis height is the clip's root height
scaled by the ratio of the leg lengths, shifted so that the lowest sole point of the loop touches
the track; the clip's sideways sway is kept (scaled, about its mean); its forward advance is
replaced by the sprint's.

Playback. The clip is cut to one stride (the lag at which its pelvis-relative pose repeats best),
the small mismatch at the seam spread over the stride, and played in a loop: by default at the
sprint kinematics' step frequency (the stride phase is half the step count), or at the clip's own
(``cadence="file"``). Between two frames each segment turns that share of the way from one frame's
rotation to the next's, about the axis of the rotation between them.

Foot contacts. Each foot's stance is the part of the loop where its lowest sole point is within
``CONTACT_M`` of its own lowest (touches less than ``MERGE_S`` apart joined). The sprint moves the
body on faster than the clip's stride sweeps the foot back, so over the stance the leg is bent by
two-link inverse kinematics (the body's segment lengths, the knee bending forward) to keep the ankle where it landed, and the bend is let go over the first ``RELEASE`` of the
swing. The contacts of the sprint truth are these stances, stride by stride.
"""
from __future__ import annotations

import numpy as np

from ..io.bvh import MotionClip, read_bvh
from .body import SEGMENT_INDEX, SEGMENTS
from .kinematics import SprintKinematics, _partial_rotation, _rot_z, chain_origins

CADENCES = ("sprint", "file")
CONTACT_M = 0.02
MERGE_S = 0.05         # two touches of one foot closer than this are one contact
RELEASE = 0.15         # share of the stride over which a planted leg's bend is let go after toe-off
# The clip's axes to track axes: track x = clip z (running), y = clip x (left), z = clip y (up).
_C = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
# For each segment, the clip's joint that turns it and the joint its bone runs to (the first name
# the clip has, of each list).
_DRIVERS = {
    "pelvis": (("Hips", "Hip", "hip", "Pelvis", "pelvis", "root"), None),
    "trunk": (("Spine1", "Chest", "chest", "Spine", "spine"), ("Neck1", "Neck", "neck")),
    "head": (("Head", "head"), None),
    "upper_arm_l": (("LeftArm", "LeftUpArm", "LeftShoulder", "lShldr"), ("LeftForeArm", "LeftLowArm", "lForeArm")),
    "forearm_l": (("LeftForeArm", "LeftLowArm", "lForeArm"), ("LeftHand", "lHand")),
    "hand_l": (("LeftHand", "lHand"), None),
    "upper_arm_r": (("RightArm", "RightUpArm", "RightShoulder", "rShldr"), ("RightForeArm", "RightLowArm", "rForeArm")),
    "forearm_r": (("RightForeArm", "RightLowArm", "rForeArm"), ("RightHand", "rHand")),
    "hand_r": (("RightHand", "rHand"), None),
    "thigh_l": (("LeftUpLeg", "LeftHip", "LeftThigh", "lThigh"), ("LeftLeg", "LeftKnee", "LeftShin", "lShin")),
    "shank_l": (("LeftLeg", "LeftKnee", "LeftShin", "lShin"), ("LeftFoot", "LeftAnkle", "lFoot")),
    "foot_l": (("LeftFoot", "LeftAnkle", "lFoot"), None),
    "thigh_r": (("RightUpLeg", "RightHip", "RightThigh", "rThigh"), ("RightLeg", "RightKnee", "RightShin", "rShin")),
    "shank_r": (("RightLeg", "RightKnee", "RightShin", "rShin"), ("RightFoot", "RightAnkle", "rFoot")),
    "foot_r": (("RightFoot", "RightAnkle", "rFoot"), None),
}
# The hand keeps the forearm's turn onto the reference bone (its own bone is a few centimetres).
_SAME_TURN_AS = {"hand_l": "forearm_l", "hand_r": "forearm_r"}
_ARMS = ("upper_arm_l", "forearm_l", "upper_arm_r", "forearm_r")


def _find(clip: MotionClip, names, what):
    for n in names:
        if n in clip.names:
            return clip.names.index(n)
    raise ValueError(f"{clip.path or 'the motion'}: no joint for the {what.replace('_', ' ')} "
                     f"(looked for {', '.join(names)})")


def _stride_lag(rel, frame_time):
    """The lag (frames) at which a pelvis-relative pose sequence (F, J, 3) repeats best, between
    0.35 s and the clip's length less a tenth."""
    f = rel.shape[0]
    lo, hi = int(round(0.35 / frame_time)), int(f * 0.9)
    if hi <= lo:
        raise ValueError(f"the motion lasts {f * frame_time:.2f} s: too short for a stride (0.4 s at least)")
    flat = rel.reshape(f, -1)
    cost = [np.mean((flat[: f - lag] - flat[lag:]) ** 2) for lag in range(lo, hi)]
    return lo + int(np.argmin(cost))


class MocapKinematics(SprintKinematics):
    """A body posed by a BVH clip (see the module's note); everything else (forward motion, step
    frequency, the path) as ``SprintKinematics``."""

    def __init__(self, body, params, clip, forward=None, cadence: str = "sprint"):
        super().__init__(body, params, forward)
        if cadence not in CADENCES:
            raise ValueError(f"cadence must be one of {CADENCES}, got {cadence!r}")
        clip = clip if isinstance(clip, MotionClip) else read_bvh(clip)
        if clip.n_frames < 3:
            raise ValueError(f"{clip.path}: {clip.n_frames} frames, too few for a motion")
        self.clip, self.cadence = clip, cadence
        drive, bone = [], []
        for name in SEGMENTS:
            joints, child = _DRIVERS[name]
            drive.append(_find(clip, joints, name))
            bone.append(_find(clip, child, name + " end") if child is not None else -1)
        self._drive = np.array(drive)
        values = np.array(clip.frames, dtype=np.float64)
        cols = clip.channel_columns()
        for joint, c in zip(clip.joints, cols):        # angles unwrapped along time
            for name, k in zip(joint.channels, c):
                if name.endswith("rotation"):
                    values[:, k] = np.degrees(np.unwrap(np.radians(values[:, k])))
        ref_rot, ref_pos = clip.forward_kinematics(values[:1])
        rot, pos = clip.forward_kinematics(values)
        root = drive[0]
        rel = np.einsum("fij,fkj->fki", np.swapaxes(rot[:, root], 1, 2), pos - pos[:, root:root + 1])
        start = 1 if values.shape[0] > 3 else 0           # frame 0: the reference pose
        lag = _stride_lag(rel[start:], clip.frame_time)
        loop = values[start:start + lag + 1].copy()
        seam = loop[0] - loop[-1]                         # spread over the stride
        loop += np.linspace(0.0, 1.0, lag + 1)[:, None] * seam[None, :]
        self._loop = loop[:-1]
        self.stride_s = lag * clip.frame_time
        # The segments' turns onto the reference bones, and each frame's rotations in track axes.
        turn = np.tile(np.eye(3), (len(SEGMENTS), 1, 1))
        for s, name in enumerate(SEGMENTS):
            if name in _ARMS and bone[s] >= 0:
                d = _C @ (ref_pos[0, bone[s]] - ref_pos[0, drive[s]])
                u = body.joint_rest[SEGMENT_INDEX[_child_of(name)]] - body.joint_rest[s]
                turn[s] = _turns(u[None], d[None])[0]
        for name, other in _SAME_TURN_AS.items():
            turn[SEGMENT_INDEX[name]] = turn[SEGMENT_INDEX[other]]
        self._turn = turn
        self._ref_inv = np.swapaxes(ref_rot[0, self._drive], 1, 2)         # W(ref)^T, (S, 3, 3)
        # Lengths: the clip's leg (hip to knee to ankle) against the body's.
        lh, lk, la = (_find(clip, _DRIVERS[n][0], n) for n in ("thigh_l", "shank_l", "foot_l"))
        clip_leg = float(np.linalg.norm(ref_pos[0, lk] - ref_pos[0, lh]) + np.linalg.norm(ref_pos[0, la] - ref_pos[0, lk]))
        jr = body.joint_rest
        body_leg = float(np.linalg.norm(jr[SEGMENT_INDEX["shank_l"]] - jr[SEGMENT_INDEX["thigh_l"]])
                         + np.linalg.norm(jr[SEGMENT_INDEX["foot_l"]] - jr[SEGMENT_INDEX["shank_l"]]))
        self.length_scale = body_leg / clip_leg
        loop_rot, loop_pos = clip.forward_kinematics(self._loop)
        track_root = loop_pos[:, root] @ _C.T * self.length_scale
        self._lateral = track_root[:, 1] - track_root[:, 1].mean()
        self._height = track_root[:, 2]
        self._loop_rot = self._rotations_of(self._loop)
        # Ground: the lowest sole point over the loop on the track.
        self._ground = 0.0
        phases = np.arange(len(self._loop)) / len(self._loop)
        rot_l, pos_l = self._pose_at_phase(phases)
        soles = self._sole_heights(rot_l, pos_l)
        self._ground = -float(soles.min())
        gap = int(round(MERGE_S / clip.frame_time))
        # Each foot's stance where its sole is within CONTACT_M of its own lowest (a capture's two
        # feet rarely reach the same height).
        self._stance = [_stance_phases(soles[:, f] - soles[:, f].min(), len(self._loop), gap) for f in (0, 1)]
        # The stride warp: each stance played over the sprint's contact time. It needs both
        # stances apart (no double support, as in running); else the clip plays as it is.
        self._knots, self._clip_stances = None, [(td, np.mod(to - td, 1.0)) if td is not None else (None, 0.0)
                                                 for td, to in self._stance]
        if all(td is not None for td, _ in self._stance):
            order = sorted(range(2), key=lambda f: self._stance[f][0])
            first = self._stance[order[0]][0]
            gap = np.mod(self._stance[order[1]][0] - first, 1.0)
            la, lb = (self._clip_stances[f][1] for f in order)
            if la < gap and lb < 1.0 - gap:
                self._knots = (first, gap)
                self._warp_lengths = (la, lb)
                self._max_duty = 0.9 * min(gap, 1.0 - gap)
        # Bound on any body point's speed: the loop's fastest joint relative to the pelvis, at the
        # fastest playback, plus the forward speed.
        rate = (params.f_max / 2.0) * self.stride_s if cadence == "sprint" else 1.0
        step = np.diff(np.concatenate([pos_l, pos_l[:1]]), axis=0)
        self._limb_speed = float(np.linalg.norm(step, axis=2).max() / (self.stride_s / len(self._loop)) * max(rate, 1.0))

    # ---- the clip at a stride phase ------------------------------------------------------
    def _phase(self, t):
        t = np.maximum(np.asarray(t, dtype=np.float64), 0.0)
        if self.cadence == "sprint":
            return np.mod(self.step_count(t) / 2.0, 1.0)
        return np.mod(t / self.stride_s, 1.0)

    def _rotations_of(self, values):
        """Segment rotations (M, S, 3, 3), track axes, of channel rows: G Q."""
        rot_c, _ = self.clip.forward_kinematics(values)
        g = np.einsum("ij,msjk,skl,nl->msin", _C, rot_c[:, self._drive], self._ref_inv, _C)
        return g @ self._turn[None]

    def _pose_at_phase(self, phase):
        """Rotations (M, S, 3, 3) and joint positions relative to the ground below the pelvis
        (heading frame, no forward advance) at stride phases: between two frames of the loop, each
        segment turned that share of the way from one frame's rotation to the next's."""
        n = len(self._loop)
        u = np.asarray(phase, dtype=np.float64) * n
        i0 = np.floor(u).astype(np.int64) % n
        i1 = (i0 + 1) % n
        w = u - np.floor(u)
        r0, r1 = self._loop_rot[i0], self._loop_rot[i1]
        rot = r0 @ _partial_rotation(np.swapaxes(r0, -1, -2) @ r1, w[:, None])
        height = (1 - w) * self._height[i0] + w * self._height[i1] + self._ground
        lateral = (1 - w) * self._lateral[i0] + w * self._lateral[i1]
        return rot, chain_origins(self.body, rot, np.stack([np.zeros_like(height), lateral, height], axis=1))

    def _sole_heights(self, rot, pos):
        """(M, 2): the lowest sole point's height of the left and right foot."""
        out = []
        for side in ("l", "r"):
            s = SEGMENT_INDEX[f"foot_{side}"]
            z = np.einsum("mj,pj->mp", rot[:, s, 2], self.body.sole_points) + pos[:, s, 2:3]
            out.append(z.min(axis=1))
        return np.stack(out, axis=1)

    # ---- what the simulator asks of a kinematics -----------------------------------------
    def pose(self, times):
        t = np.atleast_1d(np.asarray(times, dtype=float))
        if not np.all(np.isfinite(t)):
            raise ValueError("pose times must be finite")
        phase = self._phase(t)
        rot, pos = self._pose_at_phase(self._warp(phase, self._duty(t)))
        for foot in (0, 1):
            self._plant(foot, t, phase, rot, pos)
        x, y, heading = self.path(self.distance(t))
        hz = _rot_z(heading)
        root = np.stack([self.p.start_x + x, y, np.zeros_like(x)], -1)
        return np.matmul(hz[:, None], rot), np.matmul(pos, np.swapaxes(hz, 1, 2)) + root[:, None, :]

    # ---- the stance foot planted ---------------------------------------------------------
    def _duty(self, t):
        """Each stance's share of the stride: the sprint's contact time (``SprintParams``) at
        the sprint cadence, the clip's own at its own."""
        if self._knots is None or self.cadence == "file":
            return np.full(np.shape(t), np.nan)
        t = np.maximum(np.asarray(t, dtype=np.float64), 0.0)
        duty = self.contact_time(t) * self.step_frequency(t) / 2.0
        return np.minimum(duty, self._max_duty)

    def _warp(self, phase, duty):
        """Clip phase of a stride phase: each foot's stance played over ``duty`` of the stride, the
        swings over the rest, touchdowns where the clip has them (NaN duty: no warp)."""
        if self._knots is None:
            return phase
        first, gap = self._knots
        out = np.array(phase, dtype=np.float64)
        ok = np.isfinite(duty)
        if not ok.any():
            return out
        q = np.mod(out[ok] - first, 1.0)
        d = duty[ok]
        la, lb = self._warp_lengths
        real = np.stack([np.zeros_like(q), d, np.full_like(q, gap), gap + d, np.ones_like(q)], 1)
        clip = np.array([0.0, la, gap, gap + lb, 1.0])
        seg = np.clip((q[:, None] >= real[:, 1:4]).sum(axis=1), 0, 3)
        r0, r1 = real[np.arange(q.size), seg], real[np.arange(q.size), seg + 1]
        u = (q - r0) / np.maximum(r1 - r0, 1e-12)
        out[ok] = np.mod(first + clip[seg] + u * (clip[seg + 1] - clip[seg]), 1.0)
        return out

    def _stance_length(self, foot, t):
        duty = self._duty(t)
        return np.where(np.isfinite(duty), duty, self._clip_stances[foot][1])

    def _time_of_phase(self, t, phase, target):
        """The latest time up to t at which the stride phase was ``target``."""
        back = np.mod(phase - target, 1.0)
        if self.cadence == "file":
            return t - back * self.stride_s
        return self._invert_step_count(self.step_count(t) - 2.0 * back, np.maximum(t - back * self.stride_s, 0.0))

    def _ball(self, rot, pos, ft):
        """(M, 3): the ball of the foot (the sole point a sprinter pivots on), relative to the pelvis."""
        return np.einsum("mij,j->mi", rot[:, ft], self.body.sole_points[1]) + pos[:, ft]

    def _plant(self, foot, t, phase, rot, pos):
        """In place: the stance leg of ``foot`` bent so that its sole stays where it landed (the
        sprint moves the body on faster than the clip's stride sweeps the foot back), and the
        bend let go over the first ``RELEASE`` of the swing."""
        if self._stance[foot][0] is None:
            return
        td = self._stance[foot][0]
        side = "l" if foot == 0 else "r"
        th, sh, ft = (SEGMENT_INDEX[f"{n}_{side}"] for n in ("thigh", "shank", "foot"))
        t_td = self._time_of_phase(t, phase, td)
        length = self._stance_length(foot, t_td)
        since = np.mod(phase - td, 1.0)
        stance = since <= length
        release = ~stance & (since - length < RELEASE)
        # Where the ball of the foot touches down, ahead of the pelvis and above the track (the
        # same at every stride).
        r_td, p_td = self._pose_at_phase(np.array([td]))
        ahead, down = self._ball(r_td, p_td, ft)[0, [0, 2]]

        def bent(idx, r, p, at):
            """Thigh and shank rotations of pose (r, p) at times ``at`` with the ball planted: the
            ankle where the foot, turned as the clip turns it, puts it about the planted ball."""
            ball = self._ball(r, p, ft)
            target = p[:, ft] - ball
            target[:, 0] += ahead + self.distance(t_td[idx]) - self.distance(at)
            target[:, 1] += ball[:, 1]
            target[:, 2] += down
            return self._leg_ik(r, p, th, sh, ft, target)

        idx = np.flatnonzero(stance)
        if idx.size:
            rot[idx, th], rot[idx, sh] = bent(idx, rot[idx], pos[idx], t[idx])
        idx = np.flatnonzero(release)
        if idx.size:
            # The bend at toe-off, let go as the swing goes on.
            ph_to = np.mod(td + length[idx], 1.0)
            t_to = self._time_of_phase(t[idx], phase[idx], ph_to)
            r_to, p_to = self._pose_at_phase(self._warp(ph_to, self._duty(t_to)))
            new_th, new_sh = bent(idx, r_to, p_to, t_to)
            left = 1.0 - (since[idx] - length[idx]) / RELEASE
            for seg, new in ((th, new_th), (sh, new_sh)):
                fix = new @ np.swapaxes(r_to[:, seg], -1, -2)
                rot[idx, seg] = _partial_rotation(fix, left) @ rot[idx, seg]
        moved = stance | release
        if moved.any():
            body = self.body
            pos[moved, sh] = pos[moved, th] + rot[moved, th] @ body.offset[sh]
            pos[moved, ft] = pos[moved, sh] + rot[moved, sh] @ body.offset[ft]

    def _leg_ik(self, rot, pos, th, sh, ft, target):
        """Thigh and shank rotations putting the ankle at ``target`` (relative to the pelvis, heading
        frame) with the body's segment lengths, the knee bending forward."""
        # (in the plane the clip bends it in)
        body = self.body
        l1, l2 = float(np.linalg.norm(body.offset[sh])), float(np.linalg.norm(body.offset[ft]))
        hip, knee = pos[:, th], pos[:, sh]
        v = target - hip
        d = np.linalg.norm(v, axis=1)
        u = v / np.maximum(d, 1e-9)[:, None]
        # Out of reach: the leg straightens smoothly towards full length (a hard stop at full
        # length would whip the knee back as the leg locks).
        reach, soft = 0.9995 * (l1 + l2), 0.95 * (l1 + l2)
        d = np.where(d > soft, soft + (reach - soft) * np.tanh((d - soft) / (reach - soft)), d)
        d = np.maximum(d, 0.35 * (l1 + l2))
        # The knee bends in the plane the clip bends it in, but always at least 2 cm forward: a
        # clip's near-straight (or, by noise, hyperextended) stance leg has no plane to give.
        side = knee - hip
        side -= np.einsum("mi,mi->m", side, u)[:, None] * u
        fwd = np.broadcast_to(np.array([1.0, 0.0, 0.0]), u.shape) - u[:, :1] * u
        fwd /= np.maximum(np.linalg.norm(fwd, axis=1), 1e-9)[:, None]
        a = np.einsum("mi,mi->m", side, fwd)
        side += (np.maximum(a, 0.02) - a)[:, None] * fwd
        n = side / np.maximum(np.linalg.norm(side, axis=1), 1e-9)[:, None]
        a = np.arccos(np.clip((l1 ** 2 + d ** 2 - l2 ** 2) / (2 * l1 * d), -1.0, 1.0))
        k_new = hip + l1 * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * n)
        a_new = hip + d[:, None] * u
        return [_turns(knee - hip, k_new - hip) @ rot[:, th], _turns(pos[:, ft] - knee, a_new - k_new) @ rot[:, sh]]

    def hip_height(self, t):
        _, pos = self.pose(t)
        return pos[:, 0, 2]

    def segment_velocity_bound(self, t):
        return 2.0 * (self.velocity(t) + self._limb_speed) + 4.0   # the planted legs bend faster than the clip's

    def contacts(self, t_end: float, t_begin: float = 0.0):
        """Foot contacts (as ``SprintKinematics.contacts``): each foot's stance phase of the loop, at
        every stride whose touchdown lies in ``[t_begin, t_end]``; the contact point is the lowest
        sole point at mid-contact. Index counts the contacts from the first one after ``t_begin``."""
        rows = []
        for foot in (0, 1):
            td = self._stance[foot][0]
            if td is None:
                continue
            if self.cadence == "file":
                k = np.arange(np.floor(max(t_begin, 0.0) / self.stride_s - td), np.ceil(t_end / self.stride_s) + 1)
                t_td = (k + td) * self.stride_s
                t_to = t_td + self._stance_length(foot, t_td) * self.stride_s
            else:
                s0 = self.step_count(np.array([max(t_begin, 0.0)]))[0] / 2.0
                s1 = self.step_count(np.array([t_end]))[0] / 2.0
                k = np.arange(np.floor(s0 - td), np.ceil(s1) + 1)
                t_td = self._invert_step_count(2.0 * (k + td), np.zeros(k.size))
                t_to = self._invert_step_count(2.0 * (k + td + self._stance_length(foot, t_td)), t_td)
            keep = (t_td >= max(t_begin, 0.0)) & (t_td <= t_end) & (2.0 * (k + td) > 0)
            for a, b in zip(t_td[keep], t_to[keep]):
                rows.append((a, b, foot))
        rows.sort()
        if not rows:
            empty = np.zeros(0)
            return {"index": np.zeros(0, np.int64), "foot": np.zeros(0, np.int8), "touchdown": empty,
                    "toe_off": empty, "position": np.zeros((0, 3))}
        td = np.array([r[0] for r in rows])
        foot = np.array([r[2] for r in rows], np.int8)
        to = self._lift_off(td, np.array([r[1] for r in rows]), foot)
        rot, pos = self.pose(0.5 * (td + to))
        position = np.empty((len(rows), 3))
        for i, f in enumerate(foot):
            s = SEGMENT_INDEX["foot_l" if f == 0 else "foot_r"]
            v = self.body.vertices[s] @ rot[i, s].T + pos[i, s]
            position[i] = v[np.argmin(v[:, 2])]
        return {"index": np.arange(len(rows), dtype=np.int64), "foot": foot, "touchdown": td, "toe_off": to,
                "position": position}

    def _lift_off(self, td, to, foot, step_s: float = 0.0005):
        """Each contact's toe-off as the posed body has it: the first moment of the stance at
        which the foot's lowest sole point is ``CONTACT_M`` above the lowest it has been since touchdown. A
        clip's stance played at sprint speed can outrun the leg: late in it the planted leg is at
        full reach and the foot leaves the track before the stance's phase ends."""
        out = to.copy()
        for i in range(len(td)):
            ts = np.arange(td[i], to[i] + step_s / 2, step_s)
            low = self._sole_heights(*self.pose(ts))[:, foot[i]]
            up = np.flatnonzero(low > np.minimum.accumulate(low) + CONTACT_M)
            if up.size:
                out[i] = ts[up[0]]
        return out

    def reference_position(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        x, y, _ = self.path(self.distance(t))
        return np.stack([self.p.start_x + x, y, np.full_like(x, float(np.mean(self._height) + self._ground))], -1)


def _turns(u, d):
    """The smallest rotations (M, 3, 3) taking vectors u (M, 3) onto d (M, 3); opposite ones are
    half a turn about an axis perpendicular to u."""
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    axis = np.cross(u, d)
    s = np.linalg.norm(axis, axis=1)
    c = np.einsum("mi,mi->m", u, d)
    k = axis / np.maximum(s, 1e-300)[:, None]
    K = np.zeros(u.shape + (3,))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 0] = -k[:, 2], k[:, 1], k[:, 2]
    K[:, 1, 2], K[:, 2, 0], K[:, 2, 1] = -k[:, 0], -k[:, 1], k[:, 0]
    out = np.eye(3) + s[:, None, None] * K + (1.0 - c)[:, None, None] * (K @ K)
    flip = (s < 1e-12) & (c < 0)
    if flip.any():
        p = np.cross(u[flip], np.eye(3)[np.argmin(np.abs(u[flip]), axis=1)])
        p /= np.linalg.norm(p, axis=1, keepdims=True)
        out[flip] = 2.0 * np.einsum("mi,mj->mij", p, p) - np.eye(3)
    return out


def _stance_phases(sole, n, gap):
    """(touchdown, toe-off) phases of a foot's main contact in a loop of ``n`` frames, from its
    lowest sole point's height over the loop; (None, None) where it never touches."""
    low = sole <= CONTACT_M
    if not low.any() or low.all():
        return None, None
    # The longest cyclic run of low frames (touches less than MERGE_S apart joined).
    start = int(np.argmin(low))                       # a frame off the ground: cut the cycle there
    seq = np.roll(low, -start)
    edge = np.diff(np.r_[0, seq.astype(np.int8), 0])
    runs = []
    for a, b in zip(np.flatnonzero(edge == 1), np.flatnonzero(edge == -1) - 1):
        if runs and a - runs[-1][1] <= gap:           # a sole rocking about the threshold
            runs[-1][1] = b
        else:
            runs.append([a, b])
    a, b = max(runs, key=lambda r: r[1] - r[0])
    return ((a + start) % n) / n, ((b + start) % n) / n


def _child_of(name):
    return {"upper_arm_l": "forearm_l", "forearm_l": "hand_l", "upper_arm_r": "forearm_r",
            "forearm_r": "hand_r"}[name]
