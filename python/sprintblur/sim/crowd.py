"""Other people on the track, each cast at every beam's own time like the runner and labelled
apart (``simulator.LABELS``): ``SceneParams(people=...)`` or ``SimConfig(scene="crowded")``.

* ``sprinter``: a second sprinter in the next lane to the right (one lane, 1.22 m, over), 1.82 m
  tall and a little heavier, starting 0.35 s later and faster (v_max 10.4 m/s, tau 1.1 s), so the
  two run side by side, within a metre or two along the track, for the whole recording; the
  sprint gait of ``kinematics.SprintKinematics``;
* ``coach``: a person standing beside the lane near the start (x = 6 m, 1.6 m to the left, inside
  the sensor's view), facing the lane, swaying a degree back and forth;
* ``walker``: a person walking across the track behind the finish area (x = 45 m) from the left
  at 1.3 m/s, crossing the runner's lane 5 s into the run, with a walking gait of its own (legs
  and arms swinging, the pelvis rising and falling twice a stride).

None of them shares the runner's parameters; their bodies are the skinned model at their own
stature and build.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .body import SEGMENT_INDEX, SEGMENTS
from .kinematics import SprintKinematics, SprintParams, _rot_x, _rot_y, _rot_z, chain_origins

PEOPLE = ("sprinter", "coach", "walker")
LANE_WIDTH = 1.22


@dataclass(frozen=True)
class Person:
    name: str
    height: float
    build: float
    label: str                  # the truth label of its returns


PERSONS = {
    "sprinter": Person("sprinter", 1.82, 1.05, "other_sprinter"),
    "coach": Person("coach", 1.70, 1.15, "coach"),
    "walker": Person("walker", 1.66, 0.95, "walker"),
}


def parse_people(text) -> tuple:
    """'crowded' (all), 'none' / '' (nobody), or names joined by '+' or ',' -> a checked tuple."""
    if isinstance(text, str):
        t = text.strip().lower()
        if t in ("crowded", "all"):
            return PEOPLE
        if t in ("", "none", "default", "empty"):
            return ()
        names = [n.strip() for n in t.replace(",", "+").split("+") if n.strip()]
    else:
        names = list(text)
    for n in names:
        if n not in PEOPLE:
            raise ValueError(f"unknown person {n!r} on the track (one of {', '.join(PEOPLE)}, or 'crowded')")
    if len(set(names)) != len(names):
        raise ValueError(f"a person is named twice in {names}")
    return tuple(sorted(names, key=PEOPLE.index))


class Delayed:
    """A kinematics started ``delay`` seconds after the recording's sprint clock."""

    def __init__(self, kin, delay):
        self.kin, self.delay = kin, float(delay)

    def __getattr__(self, name):
        return getattr(self.__dict__["kin"], name)

    def pose(self, times):
        return self.kin.pose(np.asarray(times, dtype=np.float64) - self.delay)

    def segment_velocity_bound(self, t):
        return self.kin.segment_velocity_bound(np.asarray(t, dtype=np.float64) - self.delay)


class StandingKinematics:
    """A person standing upright at (x, y), turned to ``heading`` (rad), arms hanging, swaying."""

    p = None

    def __init__(self, body, x, y, heading):
        self.body, self.x, self.y, self.heading = body, x, y, heading

    def pose(self, times):
        t = np.atleast_1d(np.asarray(times, dtype=np.float64))
        m = len(t)
        lean = np.radians(1.0) * np.sin(2 * np.pi * 0.3 * t)           # slow postural sway
        hz = _rot_z(np.full(m, self.heading))
        rot = np.repeat((hz @ _rot_y(lean))[:, None], len(SEGMENTS), axis=1)
        pos = np.empty((m, len(SEGMENTS), 3))
        ankle = self.body.joint_rest[SEGMENT_INDEX["foot_l"]]
        for s in range(len(SEGMENTS)):
            rel = self.body.joint_rest[s] - np.array([0.0, 0.0, ankle[2]])
            pos[:, s] = np.einsum("mij,j->mi", rot[:, s], rel) + np.array([self.x, self.y, ankle[2]])
        return rot, pos

    def segment_velocity_bound(self, t):
        return np.full(np.shape(t), 1.0)


class WalkingKinematics:
    """A person walking from (x, y0) along ``heading`` at ``speed``: a gait of its own (hip
    +-22 deg, knee up to 60 deg in the swing, arms +-18 deg, 1.8 steps/s)."""

    p = None

    def __init__(self, body, x, y0, heading, speed=1.3, cadence=1.8):
        self.body, self.x, self.y0, self.heading, self.speed, self.cadence = body, x, y0, heading, speed, cadence

    def pose(self, times):
        t = np.atleast_1d(np.asarray(times, dtype=np.float64))
        m = len(t)
        phase = 2 * np.pi * (self.cadence / 2.0) * t                       # stride phase
        k = self.body.height / 1.75
        I = SEGMENT_INDEX
        rot = np.empty((m, len(SEGMENTS), 3, 3))
        rot[:, I["pelvis"]] = _rot_z(np.radians(4.0) * np.sin(phase))
        rot[:, I["trunk"]] = _rot_z(np.radians(-3.0) * np.sin(phase)) @ _rot_y(np.full(m, np.radians(3.0)))
        rot[:, I["head"]] = rot[:, I["trunk"]]
        for side, sgn in (("l", 1.0), ("r", -1.0)):
            ph = phase + (0.0 if side == "l" else np.pi)
            hip = np.radians(22.0) * np.sin(ph)                            # forward when positive
            knee = np.radians(30.0) * (1.0 + np.sin(ph - 1.2)) * (np.cos(ph) > -0.3)
            arm = -np.radians(18.0) * np.sin(ph)
            rot[:, I[f"thigh_{side}"]] = _rot_y(-hip)
            rot[:, I[f"shank_{side}"]] = _rot_y(-(hip - knee))
            rot[:, I[f"foot_{side}"]] = _rot_y(np.radians(5.0) * np.sin(ph - 0.6))
            up = rot[:, I["trunk"]] @ _rot_x(np.full(m, sgn * np.radians(5.0))) @ _rot_y(-arm)
            rot[:, I[f"upper_arm_{side}"]] = up
            rot[:, I[f"forearm_{side}"]] = up @ _rot_y(np.full(m, -np.radians(20.0)))
            rot[:, I[f"hand_{side}"]] = rot[:, I[f"forearm_{side}"]]
        rel = chain_origins(self.body, rot, np.zeros((m, 3)))
        hz = _rot_z(np.full(m, self.heading))
        height = (0.91 + 0.02 * np.cos(2 * phase)) * k
        root = np.stack([self.x + self.speed * t * np.cos(self.heading),
                         self.y0 + self.speed * t * np.sin(self.heading), height], axis=1)
        return np.matmul(hz[:, None], rot), np.matmul(rel, np.swapaxes(hz, 1, 2)) + root[:, None, :]

    def segment_velocity_bound(self, t):
        return np.full(np.shape(t), 4.0 * self.speed + 3.0)


def person_kinematics(name, body):
    """The kinematics of one of ``PEOPLE`` with its body."""
    if name == "sprinter":
        params = SprintParams(v_max=10.4, tau=1.1, f_max=4.6, lane_y=-LANE_WIDTH, sway=0.028, arm_swing=50.0)
        return Delayed(SprintKinematics(body, params), 0.35)
    if name == "coach":
        return StandingKinematics(body, 6.0, 1.6, -np.pi / 2)
    if name == "walker":
        return WalkingKinematics(body, 45.0, 6.5, -np.pi / 2)
    raise ValueError(f"unknown person {name!r}")
