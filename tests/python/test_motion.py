import numpy as np
import pytest

from sprintblur.motion import centroid_track, fit_displacement_curve, frame_displacement, radius_per_frame
from sprintblur.sprint_model import distance as sprint_distance


def sprint_track(v_max=10.0, tau=1.2, t_start=0.1, n=106, d=0.05, noise=0.0, seed=0):
    t_ref = (np.arange(n) + 0.5) * d
    x = sprint_distance(t_ref, v_max, tau, t_start)
    rng = np.random.default_rng(seed)
    c = np.stack([x, 0.02 * np.sin(t_ref * 9), 1.0 + 0.02 * np.cos(t_ref * 28)], axis=1)
    return t_ref, c + rng.normal(0, noise, c.shape)


def test_sprint_distance_is_the_integral_of_the_velocity():
    t = np.linspace(0, 5, 50001)
    v = 10 * -np.expm1(-(t - 0.2).clip(0) / 1.1)
    x = np.concatenate([[0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    np.testing.assert_allclose(sprint_distance(t, 10, 1.1, 0.2), x, atol=1e-6)


def test_sprint_curve_recovers_known_parameters():
    t_ref, c = sprint_track()
    disp = frame_displacement(c, t_ref)
    curve = fit_displacement_curve(disp.t, disp.x, "sprint", 0.05)
    # The samples are centroid differences across one frame, exactly the model's quantity.
    assert curve.params["v_max"] == pytest.approx(10.0, rel=1e-6)
    assert curve.params["tau"] == pytest.approx(1.2, rel=1e-6)
    assert curve.params["t_start"] == pytest.approx(0.1, abs=1e-6)
    exact = sprint_distance(5.025, 10.0, 1.2, 0.1) - sprint_distance(4.975, 10.0, 1.2, 0.1)
    assert curve(5.0) == pytest.approx(exact, rel=1e-6)


def test_sprint_curve_with_noise_is_close():
    t_ref, c = sprint_track(noise=0.01, seed=1)
    disp = frame_displacement(c, t_ref)
    curve = fit_displacement_curve(disp.t, disp.x, "sprint", 0.05)
    assert curve.params["v_max"] == pytest.approx(10.0, rel=0.05)
    assert curve.rms_residual < 0.03


def test_polynomial_curve_is_exact_on_a_polynomial():
    t = np.linspace(0, 5, 60)
    d = 0.02 + 0.03 * t - 0.002 * t ** 2
    curve = fit_displacement_curve(t, d, "polynomial", poly_degree=2)
    np.testing.assert_allclose(curve(t), d, atol=1e-12)
    assert curve(100.0) == pytest.approx(curve(5.0))  # held at the end of the fitted range
    assert curve.rms_residual < 1e-12


def test_displacement_components_and_gaps():
    c = np.array([[0, 0, 0], [0.3, 0.4, 0], [np.nan, np.nan, np.nan], [0.6, 0.4, 0.0]])
    disp = frame_displacement(c, [0.025, 0.075, 0.125, 0.175])
    np.testing.assert_allclose(disp.t, [0.05, 0.125])
    np.testing.assert_allclose(disp.x, [0.3, 0.3])
    np.testing.assert_allclose(disp.norm, [0.5, 0.3])
    assert centroid_track([np.zeros((0, 3)), np.ones((2, 3))])[0].tolist() == [None] * 3 or \
        np.isnan(centroid_track([np.zeros((0, 3)), np.ones((2, 3))])[0]).all()


def test_radius_floor_and_scale():
    t = np.linspace(0, 5, 40)
    curve = fit_displacement_curve(t, 0.1 * t, "polynomial", poly_degree=1)
    r = radius_per_frame(curve, [0.0, 1.0, 2.0], r_scale=2.0, r_min=0.05)
    np.testing.assert_allclose(r, [0.05, 0.2, 0.4], atol=1e-12)


def test_errors():
    with pytest.raises(ValueError, match="two frames"):
        frame_displacement([[0, 0, 0]], [0.0])
    with pytest.raises(ValueError, match="polynomial"):
        fit_displacement_curve([0.0, 1.0], [1.0, 2.0], "polynomial", poly_degree=3)
    with pytest.raises(ValueError, match="form"):
        fit_displacement_curve([0.0, 1.0, 2.0], [1.0, 2.0, 3.0], "spline")
