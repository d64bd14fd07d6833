"""Double pendulum physics against closed forms."""
import math

import numpy as np
import pytest
from helpers import step_jacobian

from assm_gym.robots import make_robot


def test_energy_conserved_without_damping():
    r = make_robot("double_pendulum", damping=0.0)
    r.state = np.array([0.6, -0.4, 0.0, 1.0])
    e0 = r.energy()
    drift = 0.0
    for _ in range(10000):  # 100 s
        r.step(np.zeros(2))
        drift = max(drift, abs(r.energy() - e0))
    assert drift / e0 < 1e-6


def test_damping_dissipates():
    r = make_robot("double_pendulum")
    r.state = np.array([0.3, 0.2, 0.0, 0.0])
    e0 = r.energy()
    for _ in range(500):
        r.step(np.zeros(2))
    assert r.energy() < 0.5 * e0


def test_linearised_frequencies_match_analytic():
    r = make_robot("double_pendulum", damping=0.0)
    J = step_jacobian(r)
    omega = np.sort(np.abs(np.angle(np.linalg.eigvals(J))) / r.dt)[::2]
    g = 9.8  # analytic: omega^2 = (g / l) (3 -/+ 6 / sqrt 7) for two uniform rods
    expected = np.sqrt(g * (3 + np.array([-1, 1]) * 6 / math.sqrt(7)))
    np.testing.assert_allclose(omega, expected, rtol=1e-4)


def test_damped_linearisation_is_stable_with_slow_pair():
    r = make_robot("double_pendulum")
    M, C, K = r.linearisation()
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    lam = np.linalg.eigvals(A)
    assert np.all(lam.real < 0)
    slow, fast = sorted(lam.real)[-1], sorted(lam.real)[0]
    assert fast < 5 * slow  # the fast pair decays much faster: a slow 2-D SSM exists


def test_static_solve_round_trips_and_is_static():
    r = make_robot("double_pendulum")
    for z in ([0.2, -0.3], [-np.pi / 9, np.pi / 9], [0.0, 0.0]):
        u = r.static_input(z)
        x = r.equilibrium(u)
        np.testing.assert_allclose(x[:2], z, atol=1e-12)
        np.testing.assert_allclose(r.static_tip(u), z, atol=1e-12)
        r.state = x
        for _ in range(100):
            r.step(u)
        np.testing.assert_allclose(r.state, x, atol=1e-10)
    with pytest.raises(ValueError):
        r.equilibrium([9.9, 9.9])  # beyond what gravity can balance


def test_generic_static_inverse_agrees_with_closed_form():
    from assm_gym.robots.base import Robot
    r = make_robot("double_pendulum")
    z = np.array([0.25, -0.1])
    np.testing.assert_allclose(Robot.static_input(r, z), r.static_input(z), atol=1e-7)


def test_bad_input_and_state():
    r = make_robot("double_pendulum")
    with pytest.raises(ValueError, match="shape"):
        r.step(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        r.step([np.inf, 0])
    assert r.step([100.0, -100.0]) == 2
    with pytest.raises(ValueError):
        r.state = np.array([np.nan, 0, 0, 0])


def test_determinism_bit_for_bit():
    def run():
        r = make_robot("double_pendulum")
        rng = np.random.default_rng(0)
        for _ in range(300):
            r.step(rng.uniform(-5, 5, 2))
        return r.state
    np.testing.assert_array_equal(run(), run())
