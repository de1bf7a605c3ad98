"""Sprint kinematics: the pose of every body segment at any time, vectorised over times.

Model (track axes: x running direction, y left, z up; origin on the start line, lane
centre, on the ground; t = 0 is the first movement out of the crouch):

- distance along the path ``s(t) = v_max (t - tau (1 - exp(-t / tau)))``, i.e. velocity
  ``v_max (1 - exp(-t / tau))``;
- step frequency ``f(t) = f_max (1 - a exp(-t / tau_f))`` rising from ``f_start``; the
  step count is its integral, the step length is ``v / f`` (about 2.2 m at top speed);
- ground contact time falls from ``contact_start`` to ``contact_end``; the rest of each
  step is flight;
- the pelvis rises out of the crouch and oscillates a few cm each step (lowest at
  mid-stance, highest in mid-flight);
- the stance leg is solved by two-link inverse kinematics so that the foot's contact point
  stays where it landed (no slip); the swing leg follows keyframe curves (knee drive,
  heel recovery) joined continuously to the stance solution at toe-off and touchdown;
- trunk lean decays from ``lean_start`` (crouch) to ``lean_end``; pelvis and shoulders
  counter-rotate; arms swing opposite to the legs with the elbows near 90 deg;
- lateral sway of the pelvis once a stride, and an optional sideways drift or a curve.

``pose(times)`` gives world rotations (M, S, 3, 3) and joint positions (M, S, 3).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .body import SEGMENT_INDEX, SEGMENTS, BodyModel



@dataclass(frozen=True)
class SprintParams:
    """Sprint kinematics parameters (SI units, angles in degrees)."""

    v_max: float = 10.0            # top speed (m/s)
    tau: float = 1.2               # velocity time constant (s)
    f_start: float = 3.2           # step frequency at t = 0 (steps/s)
    f_max: float = 4.5             # step frequency at top speed (steps/s)
    tau_f: float = 0.8             # step frequency time constant (s)
    contact_start: float = 0.20    # ground contact time of the first steps (s)
    contact_end: float = 0.10      # ground contact time at top speed (s)
    tau_contact: float = 1.2       # contact time constant (s)
    lean_start: float = 45.0       # trunk lean out of the crouch (deg forward)
    lean_end: float = 8.0          # trunk lean at top speed (deg)
    tau_lean: float = 1.0          # lean time constant (s)
    crouch_tau: float = 0.35       # how fast the extra crouch flexion fades (s)
    sway: float = 0.03             # lateral pelvis sway amplitude (m)
    bounce: float = 0.025          # vertical pelvis oscillation amplitude at top speed (m)
    trunk_rotation: float = 7.0    # pelvis / shoulder counter-rotation (deg)
    arm_swing: float = 55.0        # shoulder swing amplitude at top speed (deg)
    start_x: float = 0.0           # pelvis x at t = 0 (m)
    lane_y: float = 0.0            # lateral position of the path at x = 0 (m)
    drift: float = 0.0             # sideways drift (m lateral per m run)
    curve_radius: float = 0.0      # 0: straight; > 0 curves left, < 0 right (m)

    def __post_init__(self):
        for name in ("v_max", "tau", "f_start", "f_max", "tau_f", "contact_start", "contact_end",
                     "tau_contact", "tau_lean", "crouch_tau"):
            val = getattr(self, name)
            if not np.isfinite(val) or val <= 0:
                raise ValueError(f"SprintParams.{name} must be a positive number, got {val}")
        if self.f_start > self.f_max:
            raise ValueError("SprintParams.f_start must not exceed f_max")
        if self.contact_end * self.f_max >= 0.9 or self.contact_start * self.f_start >= 0.9:
            raise ValueError("contact time too long for the step frequency: no flight phase left")
        if self.curve_radius != 0 and abs(self.curve_radius) < 10:
            raise ValueError("curve_radius must be 0 (straight) or at least 10 m in magnitude")
        for name in ("sway", "bounce", "start_x", "lane_y", "drift", "lean_start", "lean_end",
                     "trunk_rotation", "arm_swing"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"SprintParams.{name} must be finite")

    def to_dict(self):
        return asdict(self)


def chain_origins(body, rot, root) -> np.ndarray:
    """(M, S, 3) origins of the body's anatomical segments: the root (pelvis) at ``root`` (M, 3),
    each child at its parent's origin plus the parent's rotation of its rest offset."""
    pos = np.empty(rot.shape[:1] + (len(SEGMENTS), 3))
    pos[:, 0] = root
    for s in range(1, len(SEGMENTS)):
        par = body.parent[s]
        pos[:, s] = pos[:, par] + rot[:, par] @ body.offset[s]
    return pos


def _rot_x(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def _rot_y(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def _ease(u):
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(u, 0.0, 1.0))


def _keyframes(psi, keys, vals):
    """Smooth (cosine-eased) interpolation through keyframes; keys (M, K) increasing from 0 to 1."""
    out = np.empty_like(psi)
    done = np.zeros(psi.shape, dtype=bool)
    for k in range(keys.shape[1] - 1):
        a, b = keys[:, k], keys[:, k + 1]
        m = (~done) & (psi < b)
        if k == keys.shape[1] - 2:
            m = ~done
        u = (psi - a) / np.maximum(b - a, 1e-9)
        out[m] = (vals[:, k] + (vals[:, k + 1] - vals[:, k]) * _ease(u))[m]
        done |= m
    return out


class SprintKinematics:
    """Continuous-time sprint motion of a ``BodyModel``."""

    def __init__(self, body: BodyModel, params: SprintParams | None = None, forward=None):
        self.body = body
        self.p = params if params is not None else SprintParams()
        # Forward motion: the sprint model of ``params``, or a measured sprint (``trace.ForwardTrace``).
        self.forward = forward
        self.top_speed = self.p.v_max if forward is None else forward.top_speed
        k = body.height / 1.75
        self.leg_length = 0.855 * k  # hip joint to ankle
        self.scale = k
        # Outline of the foot mesh in its sagittal plane (convex hull of x, z): the points
        # that can touch the ground at any pitch.
        from scipy.spatial import ConvexHull
        fv = body.vertices[SEGMENT_INDEX["foot_l"]]
        hull = ConvexHull(fv[:, [0, 2]])
        self._foot_outline = fv[hull.vertices]

    # ---- scalar time laws -------------------------------------------------------
    def distance(self, t):
        if self.forward is not None:
            return self.forward.distance(t)
        p = self.p
        t = np.maximum(t, 0.0)
        return p.v_max * (t - p.tau * (1.0 - np.exp(-t / p.tau)))

    def velocity(self, t):
        if self.forward is not None:
            return self.forward.velocity(t)
        return self.p.v_max * (1.0 - np.exp(-np.maximum(t, 0.0) / self.p.tau))

    def step_frequency(self, t):
        p = self.p
        a = 1.0 - p.f_start / p.f_max
        return p.f_max * (1.0 - a * np.exp(-np.maximum(t, 0.0) / p.tau_f))

    def step_count(self, t):
        p = self.p
        a = 1.0 - p.f_start / p.f_max
        t = np.maximum(t, 0.0)
        return p.f_max * (t - a * p.tau_f * (1.0 - np.exp(-t / p.tau_f)))

    def contact_time(self, t):
        p = self.p
        return p.contact_end + (p.contact_start - p.contact_end) * np.exp(-np.maximum(t, 0.0) / p.tau_contact)

    def lean(self, t):
        p = self.p
        return p.lean_end + (p.lean_start - p.lean_end) * np.exp(-np.maximum(t, 0.0) / p.tau_lean)

    def path(self, s):
        """Lateral position and heading of the path at distance s along it."""
        p = self.p
        if p.curve_radius != 0:
            r = p.curve_radius
            ang = s / r
            x = r * np.sin(ang)
            y = p.lane_y + r * (1.0 - np.cos(ang)) + p.drift * x
            heading = ang + np.arctan(p.drift)
        else:
            x = s
            y = p.lane_y + p.drift * s
            heading = np.full_like(s, np.arctan(p.drift))
        return x, y, heading

    # ---- gait curves --------------------------------------------------------------
    def hip_height(self, t):
        """Pelvis height: the crouch rising to running height, lowest at mid-stance,
        highest in mid-flight (amplitude ``osc``)."""
        p = self.p
        n, duty, _, _ = self._phases(t)
        sigma = np.mod(n, 1.0)
        base = self.scale * (0.875 - 0.20 * np.exp(-np.maximum(t, 0.0) / p.crouch_tau))
        osc = self.scale * p.bounce * (0.4 + 0.6 * self.velocity(t) / self.top_speed)
        return base - osc * np.cos(2.0 * np.pi * (sigma - duty))

    def foot_pitch(self, psi, duty):
        """World pitch of the foot (rad, positive toes down) over a stride phase."""
        m = len(psi)
        c = duty
        keys = np.stack([np.zeros(m), 0.5 * c, c, c + 0.30 * (1 - c), c + 0.75 * (1 - c), np.ones(m)], 1)
        vals = np.radians(np.array([14.0, 4.0, 58.0, 75.0, 22.0, 14.0]))
        return _keyframes(psi, keys, np.broadcast_to(vals, (m, 6)))

    def _touchdown_ahead(self, t):
        """Horizontal distance of the contact point ahead of the hip at touchdown."""
        p = self.p
        lean_excess = np.radians(self.lean(t) - p.lean_end)
        return 0.36 * self.velocity(t) * self.contact_time(t) - 0.35 * self.scale * np.sin(lean_excess)

    def _contact_offset(self, pitch):
        """Ankle position relative to the lowest sole point, for a foot pitched by ``pitch``."""
        c, s = np.cos(pitch), np.sin(pitch)
        sp = self._foot_outline
        xs = c[:, None] * sp[None, :, 0] + s[:, None] * sp[None, :, 2]
        zs = -s[:, None] * sp[None, :, 0] + c[:, None] * sp[None, :, 2]
        k = np.argmin(zs, axis=1)
        r = np.arange(len(pitch))
        return -xs[r, k], -zs[r, k]

    def _stance_ik(self, t, t_td, pitch):
        """Hip and knee flexion (rad) that keep the stance foot's contact point where it
        landed: a two-link leg solved in the sagittal plane of the path."""
        L1 = 0.43 * self.scale
        L2 = 0.425 * self.scale
        x_contact = self.distance(t_td) + self._touchdown_ahead(t_td)
        ax, az = self._contact_offset(pitch)
        dx = x_contact + ax - self.distance(t)
        dz = az - self.hip_height(t)
        d = np.hypot(dx, dz)
        d = np.clip(d, 0.35 * (L1 + L2), 0.9995 * (L1 + L2))  # out of reach: leg straight
        knee = np.pi - np.arccos(np.clip((L1 ** 2 + L2 ** 2 - d ** 2) / (2 * L1 * L2), -1, 1))
        beta = np.arccos(np.clip((L1 ** 2 + d ** 2 - L2 ** 2) / (2 * L1 * d), -1, 1))
        hip = np.arctan2(dx, -dz) + beta
        return hip, knee

    def _leg_angles(self, psi, t, n, duty):
        """Hip flexion (world, rad), knee flexion (rad), foot pitch (world, rad) of one leg."""
        p = self.p
        speed = self.velocity(t) / self.top_speed
        lean = np.radians(self.lean(t))
        c = duty
        pitch = self.foot_pitch(psi, c)
        n_td = np.round(n - 2.0 * psi)               # step count at this leg's last touchdown
        stance = psi < c
        hip = np.empty_like(psi)
        knee = np.empty_like(psi)
        if np.any(stance):
            ts = t[stance]
            t_td = self._invert_step_count(n_td[stance], ts)
            hip[stance], knee[stance] = self._stance_ik(ts, t_td, pitch[stance])
        sw = ~stance
        if np.any(sw):
            ts = t[sw]
            cs = c[sw]
            t_prev_td = self._invert_step_count(n_td[sw], ts)
            t_off = self._invert_step_count(n_td[sw] + 2.0 * cs, ts)
            t_on = self._invert_step_count(n_td[sw] + 2.0, ts)
            pitch_off = self.foot_pitch(np.full(len(ts), 1.0) * cs * (1 - 1e-9), cs)
            pitch_on = self.foot_pitch(np.zeros(len(ts)), cs)
            h_off, k_off = self._stance_ik(t_off, t_prev_td, pitch_off)
            h_on, k_on = self._stance_ik(t_on, t_on, pitch_on)
            u = (psi[sw] - cs) / np.maximum(1.0 - cs, 1e-6)
            m = len(ts)
            h_max = np.radians(52.0 + 18.0 * speed[sw]) + 0.4 * lean[sw]
            crouch = np.exp(-ts / p.crouch_tau)
            k_max = np.radians(80.0 + 45.0 * speed[sw] + 45.0 * crouch)
            keys = np.stack([np.zeros(m), np.full(m, 0.68), np.ones(m)], 1)
            hip[sw] = _keyframes(u, keys, np.stack([h_off, h_max, h_on], 1))
            keys = np.stack([np.zeros(m), np.full(m, 0.36), np.full(m, 0.84), np.ones(m)], 1)
            k_ext = np.minimum(np.radians(15.0), k_on)
            k_sw = _keyframes(u, keys, np.stack([k_off, k_max, k_ext, k_on], 1))
            # Ground clearance: where the keyframed swing would push the foot into the track
            # (low crouched hip, early steps), flex the knee just enough to lift it.
            h_sw = hip[sw]
            _, drop = self._contact_offset(pitch[sw])
            clearance = 0.03 * self.scale * np.sin(np.pi * np.clip(u, 0, 1))
            q = self.hip_height(ts) - 0.43 * self.scale * np.cos(h_sw) - drop - clearance
            need = h_sw + np.arccos(np.clip(q / (0.425 * self.scale), -1.0, 1.0))
            knee[sw] = np.maximum(k_sw, need)
        return hip, knee, pitch

    # ---- full pose ------------------------------------------------------------------
    def pose(self, times):
        """World rotations (M, S, 3, 3) and joint positions (M, S, 3) at ``times`` (s)."""
        t = np.atleast_1d(np.asarray(times, dtype=float))
        if not np.all(np.isfinite(t)):
            raise ValueError("pose times must be finite")
        rot, pos_rel = self._pose_relative(t)
        z_root = self.hip_height(t)
        s = self.distance(t)
        x, y, heading = self.path(s)
        n_left = np.cos(heading + np.pi / 2), np.sin(heading + np.pi / 2)
        stride_phase = self.step_count(t) / 2.0
        sway = self.p.sway * np.sin(2 * np.pi * stride_phase)
        root = np.stack([self.p.start_x + x + sway * n_left[0], y + sway * n_left[1], z_root], -1)
        hz = _rot_z(heading)
        rot = np.matmul(hz[:, None], rot)
        pos = np.matmul(pos_rel, np.swapaxes(hz, 1, 2)) + root[:, None, :]
        return rot, pos

    def _phases(self, t):
        n = self.step_count(t)
        f = self.step_frequency(t)
        duty = self.contact_time(t) * f / 2.0  # stance fraction of one leg's stride
        psi_l = np.mod(n / 2.0, 1.0)
        psi_r = np.mod(n / 2.0 + 0.5, 1.0)
        return n, duty, psi_l, psi_r

    def _pose_relative(self, t):
        """Rotations in the heading frame and joint positions relative to the pelvis origin."""
        p = self.p
        body = self.body
        m = len(t)
        S = len(SEGMENTS)   # the anatomical segments (a skinned body also has bands)
        n, duty, psi_l, psi_r = self._phases(t)
        hip_l, knee_l, foot_l = self._leg_angles(psi_l, t, n, duty)
        hip_r, knee_r, foot_r = self._leg_angles(psi_r, t, n, duty)
        speed = self.velocity(t) / self.top_speed
        lean = np.radians(self.lean(t))
        # Normalised leg swing (-1 back, +1 forward) drives arms and trunk rotation.
        span = np.radians(70.0)
        nl = np.clip(hip_l / span, -1.0, 1.0)
        nr = np.clip(hip_r / span, -1.0, 1.0)
        twist = np.radians(p.trunk_rotation) * 0.5 * (nl - nr)
        step_phase = np.mod(n, 1.0)
        rot = np.empty((m, S, 3, 3))
        I = SEGMENT_INDEX
        pelvis_pitch = 0.6 * lean + np.radians(1.5) * np.sin(2 * np.pi * step_phase)
        pelvis_roll = np.radians(3.0) * np.sin(2 * np.pi * n / 2.0)
        rot[:, I["pelvis"]] = _rot_z(-twist) @ _rot_y(pelvis_pitch) @ _rot_x(pelvis_roll)
        trunk_pitch = lean + np.radians(2.0) * np.sin(2 * np.pi * step_phase + 1.0)
        rot[:, I["trunk"]] = _rot_z(0.8 * twist) @ _rot_y(trunk_pitch)
        rot[:, I["head"]] = _rot_z(0.2 * twist) @ _rot_y(0.35 * lean)
        arm_amp = np.radians(p.arm_swing) * (0.6 + 0.4 * speed)
        for side, sgn, n_opp in (("l", 1.0, nr), ("r", -1.0, nl)):
            shoulder = np.radians(8.0) + arm_amp * n_opp
            elbow = np.radians(88.0) + np.radians(18.0) * n_opp
            wrist = np.radians(8.0) + np.radians(6.0) * n_opp
            r_up = rot[:, I["trunk"]] @ _rot_x(np.full(m, sgn * np.radians(9.0))) @ _rot_y(-shoulder)
            rot[:, I[f"upper_arm_{side}"]] = r_up
            rot[:, I[f"forearm_{side}"]] = r_up @ _rot_y(-elbow)
            rot[:, I[f"hand_{side}"]] = rot[:, I[f"forearm_{side}"]] @ _rot_y(-wrist)
        for side, hip, knee, foot in (("l", hip_l, knee_l, foot_l), ("r", hip_r, knee_r, foot_r)):
            rot[:, I[f"thigh_{side}"]] = _rot_z(-0.5 * twist) @ _rot_y(-hip)
            rot[:, I[f"shank_{side}"]] = _rot_z(-0.5 * twist) @ _rot_y(-(hip - knee))
            rot[:, I[f"foot_{side}"]] = _rot_z(-0.5 * twist) @ _rot_y(foot)
        return rot, chain_origins(body, rot, np.zeros((m, 3)))

    def _invert_step_count(self, target, t0):
        """Times at which the step count reaches ``target`` (Newton, monotone function)."""
        t = np.maximum(t0, 0.0).copy()
        for _ in range(30):
            f = self.step_count(t) - target
            d = np.maximum(self.step_frequency(t), 1e-6)
            t = np.maximum(t - f / d, 0.0)
            if np.max(np.abs(f)) < 1e-10:
                break
        return t

    # ---- truth for sprint analysis -------------------------------------------------
    def contacts(self, t_end: float, t_begin: float = 0.0):
        """Every foot contact whose touchdown lies in ``[t_begin, t_end]`` (sprint time).

        Contact k starts when the step count reaches k (even k: left foot, odd k: right) and
        ends at toe-off, when the leg's stride phase reaches its stance fraction, i.e. when
        ``step_count(t) - k = contact_time(t) * step_frequency(t)``. Returns a dict of arrays:
        index, foot (0 left, 1 right), touchdown, toe_off (s) and the contact point
        (x, y, z: the lowest sole point at mid-contact, track axes).
        """
        k0 = int(np.ceil(self.step_count(np.array([max(t_begin, 0.0)]))[0] - 1e-9))
        k1 = int(np.floor(self.step_count(np.array([max(t_end, 0.0)]))[0] + 1e-9))
        idx = np.arange(k0, k1 + 1, dtype=np.int64)
        if len(idx) == 0:
            empty = np.zeros(0)
            return {"index": idx, "foot": idx.astype(np.int8), "touchdown": empty, "toe_off": empty,
                    "position": np.zeros((0, 3))}
        kf = idx.astype(float)
        td = self._invert_step_count(kf, np.zeros(len(kf)))
        # Toe-off: bisection on a monotone function of t after touchdown.
        lo, hi = td.copy(), td + 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            g = self.step_count(mid) - kf - self.contact_time(mid) * self.step_frequency(mid)
            lo = np.where(g < 0, mid, lo)
            hi = np.where(g < 0, hi, mid)
        to = 0.5 * (lo + hi)
        foot = (idx % 2).astype(np.int8)
        rot, pos = self.pose(0.5 * (td + to))
        position = np.empty((len(idx), 3))
        for side, code in (("l", 0), ("r", 1)):
            s = SEGMENT_INDEX[f"foot_{side}"]
            m = foot == code
            if np.any(m):
                v = np.einsum("mij,vj->mvi", rot[m, s], self.body.vertices[s]) + pos[m, s][:, None, :]
                low = np.argmin(v[:, :, 2], axis=1)
                position[m] = v[np.arange(int(m.sum())), low]
        return {"index": idx, "foot": foot, "touchdown": td, "toe_off": to, "position": position}

    def reference_position(self, t):
        """The body reference (the pelvis's path point: hip-joint midpoint without the
        per-step sway and bounce), track axes (M, 3); its height is the running hip height."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        x, y, _ = self.path(self.distance(t))
        return np.stack([self.p.start_x + x, y, np.full_like(x, 0.875 * self.scale)], -1)

    # ---- convenience --------------------------------------------------------------
    def segment_velocity_bound(self, t):
        """A generous bound on any body point's speed at time t (m/s)."""
        return 2.5 * self.velocity(t) + 4.0


def segment_names():
    return list(SEGMENTS)


def _partial_rotation(rel, w):
    """exp(w log(rel)) for rotation matrices ``rel`` (..., B, 3, 3) and weights w (B,):
    the rotation about the same axis by w times the angle (Rodrigues' formula). Joint
    rotations stay well below 180 deg, where the axis is well defined."""
    tr = rel[..., 0, 0] + rel[..., 1, 1] + rel[..., 2, 2]
    theta = np.arccos(np.clip(0.5 * (tr - 1.0), -1.0, 1.0))
    axis = np.stack([rel[..., 2, 1] - rel[..., 1, 2], rel[..., 0, 2] - rel[..., 2, 0],
                     rel[..., 1, 0] - rel[..., 0, 1]], axis=-1)
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    axis = axis / np.maximum(norm, 1e-300)
    a = w * theta
    sa, ca = np.sin(a)[..., None, None], (1.0 - np.cos(a))[..., None, None]
    k = np.zeros(rel.shape)
    k[..., 0, 1], k[..., 0, 2] = -axis[..., 2], axis[..., 1]
    k[..., 1, 0], k[..., 1, 2] = axis[..., 2], -axis[..., 0]
    k[..., 2, 0], k[..., 2, 1] = -axis[..., 1], axis[..., 0]
    return np.eye(3) + sa * k + ca * np.matmul(k, k)


class SkinnedKinematics:
    """Poses of every piece of a ``SkinnedBody``: its segments as ``SprintKinematics`` poses
    them, and each joint band rotated about the joint by the parent's rotation carried the
    band's weight of the way to the child's (R_p exp(w log(R_p^T R_c))). Everything else
    (speed, contacts, reference track) is the segments' motion's."""

    def __init__(self, body, params: SprintParams | None = None, forward=None, segments=None):
        self.body = body
        self.segments = segments if segments is not None else SprintKinematics(body, params, forward)
        self.p = self.segments.p
        n = body.n_anatomical
        self._parent = body.piece_parent[n:].astype(np.int64)
        self._child = body.piece_child[n:].astype(np.int64)
        self._weight = body.piece_weight[n:].astype(np.float64)

    def __getattr__(self, name):   # distance, velocity, contacts, reference_position, ...
        return getattr(self.__dict__["segments"], name)

    def pose(self, times):
        """World rotations (M, P, 3, 3) and origins (M, P, 3) of all pieces at ``times``."""
        rot, pos = self.segments.pose(times)
        rp = rot[:, self._parent]                               # (M, B, 3, 3)
        rel = np.matmul(np.swapaxes(rp, -1, -2), rot[:, self._child])
        r_band = np.matmul(rp, _partial_rotation(rel, self._weight))
        p_band = pos[:, self._child]                            # the joint itself
        return np.concatenate([rot, r_band], axis=1), np.concatenate([pos, p_band], axis=1)

    def piece_pose(self, seg_rot, seg_pos, k, idx):
        """Rotation and origin of piece ``k`` for rows ``idx`` of segment poses (M, S, ...)."""
        n = self.body.n_anatomical
        if k < n:
            return seg_rot[idx, k], seg_pos[idx, k]
        b = k - n
        rp = seg_rot[idx, self._parent[b]]
        rel = np.matmul(np.swapaxes(rp, -1, -2), seg_rot[idx, self._child[b]])
        return np.matmul(rp, _partial_rotation(rel, self._weight[b])), seg_pos[idx, self._child[b]]

    def segment_velocity_bound(self, t):
        return self.segments.segment_velocity_bound(t)
