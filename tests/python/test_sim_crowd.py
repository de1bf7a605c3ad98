"""Other people on the track: each cast at every beam's own time and labelled apart; the runner's
extraction follows the athlete of interest and never takes another person."""
import numpy as np
import pytest

from sprintblur.sim import SceneParams, SimConfig, simulate
from sprintblur.sim.crowd import PEOPLE, parse_people
from sprintblur.sim.simulator import LABELS, World


def test_scenes_by_name_and_the_default_keeps_its_key():
    assert parse_people("crowded") == PEOPLE and parse_people("walker+sprinter") == ("sprinter", "walker")
    assert parse_people("") == () and SimConfig(scene="coach").scene.people == ("coach",)
    assert "people" not in SceneParams().to_dict() and SimConfig().key() == SimConfig(scene="none").key()
    assert SimConfig(scene="crowded").key() != SimConfig().key()
    assert SimConfig.from_dict(SimConfig(scene="crowded").to_dict()) == SimConfig(scene="crowded")
    for bad, message in (("referee", "unknown person 'referee'"), ("coach+coach", "named twice")):
        with pytest.raises(ValueError, match=message):
            SimConfig(scene=bad)
    assert LABELS[:6] == ("runner", "ground", "background", "stray", "mixed", "ghost")


def test_each_person_moves_as_described():
    w = World(SimConfig(scene="crowded"))
    (_, sprinter, _), (_, coach, _), (_, walker, _) = w.others
    t = np.array([0.0, 0.3, 2.0, 5.0])
    _, p = sprinter.kin.pose(t)
    assert np.allclose(p[:2, 0, 0], p[0, 0, 0]) and p[3, 0, 0] > 30       # in the blocks 0.35 s longer
    assert np.all(np.abs(p[:, 0, 1] + 1.22) < 0.1)                          # the next lane, to the right
    _, p = coach.kin.pose(t)
    assert np.ptp(p[:, 0, :2], axis=0).max() < 0.03 and 1.5 < p[0, 0, 1] < 1.7   # standing beside the lane
    _, p = walker.kin.pose(np.array([0.0, 5.0]))
    assert p[0, 0, 1] > 6.0 and abs(p[1, 0, 1]) < 0.2 and abs(p[1, 0, 0] - 45.0) < 0.2   # crossing at 5 s


@pytest.mark.slow
@pytest.mark.parametrize("scene", ["sprinter", "coach", "walker", "crowded"])
def test_the_athlete_of_interest_is_found_and_nobody_else(default_rec, scene):
    import sprintblur
    from sprintblur.sprint import analyze_sprint

    rec = simulate(SimConfig(scene=scene), cache=True)
    others = np.isin(rec.labels, [LABELS.index(n) for n in ("other_sprinter", "coach", "walker")])
    for name in SimConfig(scene=scene).scene.people:
        label = {"sprinter": "other_sprinter"}.get(name, name)
        assert rec.label_mask(label).sum() > 1000, name                    # each is seen, labelled apart
    study = sprintblur.run_study(rec, methods=["proposed"], check_plausible=False)
    precision, recall = study.selection.scores
    assert precision >= 0.95 and recall >= 0.95
    held = [f for f in study.selection.frames if len(f.points)]
    worst = max(float(others[f.source_indices].mean()) for f in held)
    assert worst <= 0.01
    assert abs(analyze_sprint(rec).fit.mss - analyze_sprint(default_rec).fit.mss) <= 0.15


def test_a_track_starts_on_the_person_in_the_sensors_lane():
    from sprintblur.extraction import ExtractionConfig, RunnerFollower

    rng = np.random.default_rng(1)

    def person(y, n):
        return np.c_[rng.normal(5.0, 0.12, n), rng.normal(y, 0.1, n), rng.uniform(0.05, 1.75, n)]

    # A bigger person in the next lane and the athlete in the sensor's lane.
    pts = np.r_[person(-1.22, 3000), person(0.0, 1200)]
    chosen, centroid = RunnerFollower(ExtractionConfig()).frame(pts, 0.0)
    assert chosen.min() >= 3000 and abs(centroid[1]) < 0.05
    # Without the lane the larger person wins: the rule is what picks the athlete.
    chosen, centroid = RunnerFollower(ExtractionConfig(start_lane_half_width=50.0)).frame(pts, 0.0)
    assert chosen.max() < 3000
    # Nobody in the lane: the track starts on whoever is person-sized.
    chosen, centroid = RunnerFollower(ExtractionConfig()).frame(person(-1.22, 800), 0.0)
    assert chosen.size == 800
