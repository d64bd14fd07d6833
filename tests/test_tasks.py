"""Tracks against the paper's figures, and the Task contract."""
import pickle

import numpy as np
import pytest

from assm_gym.tasks import TASKS, Perlin1D, Spiral, make_task


@pytest.mark.parametrize("name", sorted(TASKS))
def test_task_contract(name):
    task = make_task(name)
    t = np.linspace(0, task.duration, 37)
    g = task(t)
    np.testing.assert_allclose(g, np.stack([task(s) for s in t]))   # vectorised
    np.testing.assert_array_equal(task(-1.0), task(0.0))              # clipped in time
    np.testing.assert_array_equal(task(task.duration + 5), task(task.duration))
    again = pickle.loads(pickle.dumps(task))
    np.testing.assert_array_equal(again(t), g)
    assert task.tube_radius > 0 and task.duration > 0 and repr(task)
    for s in task.obstacles:  # every obstacle cuts its track
        assert np.min(s.signed_distance(task.samples()[1])) < 0


def test_figure8():
    task = make_task("figure8")
    assert task.mean_speed == pytest.approx(37.72, rel=5e-3)
    assert task.duration == 10.0 and np.allclose(task(0.0), 0)


def test_pacman_lengths_and_speeds():
    p, q = make_task("pacman"), make_task("pacman_obstacles")
    assert p.mean_speed == pytest.approx(22.9, rel=1e-3) and p.length == pytest.approx(235.2, abs=0.5)
    assert q.mean_speed == pytest.approx(21.8, rel=1e-3) and q.length == pytest.approx(224.2, abs=0.5)
    assert p.duration == pytest.approx(10.27, abs=0.01) and q.duration == pytest.approx(10.28, abs=0.01)
    assert np.max(p.samples()[1][:, 2]) == pytest.approx(25.0)
    assert len(q.obstacles) == 5 and all(1 <= s.radius <= 5 for s in q.obstacles)
    assert np.allclose(p(0.0), 0) and np.allclose(p(p.duration), 0)
    # seeded placement: same seed same spheres, another seed other spheres
    assert make_task("pacman_obstacles", seed=0).obstacles == q.obstacles
    assert make_task("pacman_obstacles", seed=1).obstacles != q.obstacles


def test_trifolium():
    task = make_task("trifolium")
    assert task.length == pytest.approx(7.56, rel=2e-3)
    assert np.allclose(task(0.0), [0, 0, 1]) and task.tube_radius == 0.15


def test_spiral():
    task = make_task("spiral")
    t, g = task.samples()
    assert np.allclose(g[0], [0, 0, 3]) and g[-1, 2] == pytest.approx(2.3, abs=1e-6)
    assert task.length == pytest.approx(8.75, rel=2e-3)
    assert task.mean_speed == pytest.approx(1.033, rel=2e-3)
    assert np.allclose(np.linalg.norm(g, axis=1), 3.0)   # on the sphere
    assert np.all(np.diff(g[:, 2]) <= 1e-12)                # always downward
    assert 1.2 < Spiral().turns < 1.45
    speed = np.linalg.norm(np.diff(g, axis=0), axis=1) / np.diff(t)
    assert np.ptp(speed) / speed.mean() < 0.01              # constant speed


@pytest.mark.parametrize("name", ["spherical_random", "spherical_random_fast", "trunk_random"])
def test_spherical_random_stays_on_bowl(name):
    task = make_task(name, seed=3)
    _, g = task.samples()
    r2 = g[:, 0] ** 2 + g[:, 1] ** 2
    np.testing.assert_allclose(g[:, 2], task.R - np.sqrt(task.R ** 2 - r2), atol=1e-9)
    assert np.sqrt(r2).max() == pytest.approx(40.0, rel=1e-4) and g[:, 2].max() <= 20.0 * (1 + 1e-4)
    assert np.allclose(g[0], 0)
    assert task.R == 50.0


def test_fast_random_is_the_slow_track_twice_as_fast():
    slow, fast = make_task("spherical_random"), make_task("spherical_random_fast")
    assert slow.mean_speed == pytest.approx(50.16, rel=1e-6)
    assert fast.mean_speed == pytest.approx(100.32, rel=1e-6)
    t = np.linspace(0, fast.duration, 50)
    np.testing.assert_allclose(fast(t), slow(2 * t), atol=1e-9)


def test_pendulum_track_in_box_and_seeded():
    a, b = make_task("pendulum_track"), make_task("pendulum_track", seed=1)
    _, g = a.samples()
    assert np.abs(g).max() == pytest.approx(np.pi / 9) and np.allclose(g[0], 0)
    assert not np.allclose(a(10.0), b(10.0))
    np.testing.assert_array_equal(a(np.arange(30.0)), make_task("pendulum_track")(np.arange(30.0)))


def test_perlin_noise():
    p = Perlin1D(5, seed=1)
    np.testing.assert_allclose(p(np.arange(6) / 5), 0, atol=1e-15)  # zero on the lattice
    s = np.linspace(0, 1, 10001)
    v = p(s)
    assert np.abs(v).max() > 0.05
    assert np.abs(np.diff(v, 2)).max() < 1e-5                        # smooth
    np.testing.assert_array_equal(v, Perlin1D(5, seed=1)(s))
    assert not np.allclose(v, Perlin1D(5, seed=2)(s))
