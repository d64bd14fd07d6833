"""Metrics against closed forms."""
import numpy as np
import pytest

from assm_gym import metrics
from assm_gym.tasks import Sphere


def test_ise_of_constant_offset_is_d2_T():
    t = np.linspace(0, 7.0, 701)
    gamma = np.stack([np.sin(t), np.cos(t), t], axis=1)
    d = np.array([0.3, -0.4, 1.2])  # |d| = 1.3
    assert metrics.ise(t, gamma + d, gamma) == pytest.approx(1.3 ** 2 * 7.0, rel=1e-12)
    assert metrics.normalised_ise(1.69 * 7.0, 7.0, 2.0) == pytest.approx(1.69 / 4)
    assert metrics.relative_ise(3.0, 1.5) == 2.0


def test_ise_of_linear_ramp_is_exact_for_trapezoid_limit():
    t = np.linspace(0, 2.0, 20001)
    z = np.stack([t, 0 * t], axis=1)  # error grows linearly: ISE = T^3 / 3
    assert metrics.ise(t, z, np.zeros_like(z)) == pytest.approx(8 / 3, rel=1e-6)


def test_path_through_sphere_centre_has_max_violation_rho():
    rho, c = 2.5, np.array([1.0, 2.0, 3.0])
    s = np.linspace(-10, 10, 2001)  # samples every 0.01, one exactly at the centre
    path = c + np.outer(s, [1.0, 0, 0])
    sphere = Sphere(tuple(c), rho)
    assert metrics.max_violation(path, [sphere]) == pytest.approx(rho)
    inside = np.sum(np.abs(s) < rho)
    assert metrics.violation_ratio(path, [sphere]) == pytest.approx(inside / len(s))
    assert metrics.violation_ratio(path + [0, 10, 0], [sphere]) == 0.0
    assert metrics.max_violation(path, []) == 0.0


def test_tube_fraction_counts_distance_to_nearest_track_point():
    track = np.stack([np.linspace(0, 1, 1001), np.zeros(1001)], axis=1)
    z = np.array([[0.5, 0.05], [0.2, 0.15], [2.0, 0.0], [0.0, -0.09]])
    assert metrics.tube_fraction(z, track, 0.1) == 0.5


def test_nmte_closed_form():
    y_true = np.tile([3.0, 4.0], (50, 1))          # |y| = 5
    y_pred = y_true + [0.0, 0.25]                    # error 0.25 = 5%
    assert metrics.nmte(y_pred, y_true) == pytest.approx(5.0)
    assert metrics.mean_nmte([(y_pred, y_true), (y_true, y_true)]) == pytest.approx(2.5)
    with pytest.raises(ValueError):
        metrics.nmte(y_true, 0 * y_true)


def test_speed_slowness_and_timings():
    t = np.linspace(0, 4, 401)
    z = np.stack([3 * t, 4 * t], axis=1)
    assert metrics.mean_speed(t, z) == pytest.approx(5.0)
    assert metrics.slowness(2.5, 5.0) == 0.5
    s = metrics.timing_stats([0.001, 0.002, 0.003])
    assert s["solve_ms_median"] == pytest.approx(2.0) and s["solve_ms_mean"] == pytest.approx(2.0)


def test_time_tube_counts_the_current_target_path_tube_the_nearest_track_point():
    """A tip at rest on a circular track: the path tube counts every sample, the time tube
    only those while the target is near the tip."""
    from assm_gym.metrics import sync_tube_fraction, tube_fraction
    th = np.linspace(0, 2 * np.pi, 401)
    gamma = np.stack([np.cos(th), np.sin(th)], axis=-1)
    rest = np.tile([1.0, 0.0], (len(th), 1))
    assert tube_fraction(rest, gamma, 0.1) == 1.0
    near = np.linalg.norm(gamma - rest, axis=-1) <= 0.1
    assert sync_tube_fraction(rest, gamma, 0.1) == pytest.approx(near.mean()) and near.mean() < 0.05
    assert sync_tube_fraction(gamma, gamma, 0.0) == 1.0
