"""The simulator's frozen runner (SimConfig.pose_time): one pose and place for the whole run."""
import numpy as np
import pytest

from sprintblur.sim import default_recording, simulate
from sprintblur.sim.config import SimConfig


def test_moving_runner_keeps_its_key():
    assert "pose_time" not in SimConfig().to_dict()
    assert SimConfig().key() == SimConfig(pose_time=None).key()
    assert SimConfig(pose_time=1.5).key() != SimConfig().key()
    assert SimConfig.from_dict(SimConfig(pose_time=1.5).to_dict()) == SimConfig(pose_time=1.5)


@pytest.mark.slow
def test_default_recording_regenerates_bit_for_bit():
    # The cached default recording (under the unchanged key) and a fresh simulation agree.
    cached, fresh = default_recording(), default_recording(cache=False)
    for name in ("points", "times", "labels", "truth", "segment"):
        np.testing.assert_array_equal(getattr(fresh, name), getattr(cached, name), err_msg=name)


def test_frozen_runner_does_not_move():
    rec = simulate(n_frames=6, pose_time=1.5)
    # The true surface is the same in every frame, and every runner point's truth lies on it.
    for k in range(1, rec.n_frames):
        np.testing.assert_array_equal(rec.surfaces[k], rec.surfaces[0])
    np.testing.assert_array_equal(rec.velocity, 0.0)
    assert rec.contacts.shape == (0, 7)
    assert np.ptp(rec.reference_position, axis=0).max() == 0.0
    runner = rec.labels == 0
    c = [rec.truth[runner & rec.frame_mask(k)].mean(axis=0) for k in range(rec.n_frames)]
    # Sampled by a different part of the scan pattern each frame, but the body stands still.
    assert np.ptp(np.array(c), axis=0).max() < 0.1
    moving = simulate(n_frames=6, t_start=1.5 - 0.15)
    cm = [moving.truth[(moving.labels == 0) & moving.frame_mask(k)].mean(axis=0) for k in range(6)]
    assert np.ptp(np.array(cm)[:, 0]) > 1.0
    # Each point is within the sensor's noise of its truth: no motion blur at all.
    err = np.linalg.norm(rec.points_track()[runner] - rec.truth[runner], axis=1)
    assert np.median(err) < 0.05


@pytest.mark.parametrize("bad", [-0.1, 61.0, float("nan"), True, "1"])
def test_bad_pose_time_refused(bad):
    with pytest.raises(ValueError, match="pose_time"):
        SimConfig(pose_time=bad)
