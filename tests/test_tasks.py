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


def _readme_custom_task() -> str:
    from pathlib import Path
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = text.split("<!-- custom-task")[1].split("<!-- /custom-task -->")[0]
    return block.split("```python\n")[1].split("```")[0]


def test_readme_custom_task_runs_and_names_itself():
    """The README's ten-line custom task, run as written, then scored by the harness."""
    import gymnasium as gym

    from controllers import ZeroInput, run_episode
    code = _readme_custom_task()
    assert len([l for l in code.splitlines() if l.strip()]) <= 15
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)
    env, Circle = ns["env"], ns["Circle"]
    assert env.unwrapped.task == Circle() and env.unwrapped.n_steps == 400
    np.testing.assert_allclose(env.unwrapped.task(2.0), [0.0, 40.0, 20.0], atol=1e-9)  # on the bowl
    res = run_episode(ZeroInput(), env, seed=0)
    assert res.task_name == "circle" and res.env_id == "assm_gym/Trunk-Figure8-v0"
    assert res.metrics["ise"] > 0 and len(res.inputs) == 400
    with pytest.raises(ValueError, match="written for trunk, not short_arm"):
        gym.make("assm_gym/ShortArm-Trifolium-v0", task=Circle())


def test_tasks_for_other_robots_or_units_are_refused():
    import gymnasium as gym

    import assm_gym  # noqa: F401
    from dataclasses import dataclass

    from assm_gym.tasks import Task, constant_speed_polyline, set_fields

    @dataclass(frozen=True)
    class Line(Task):                  # any robot, in mm, a polyline at constant speed
        name, units = "line", "mm"
        speed: float = 10.0

        def __post_init__(self):
            set_fields(self, duration=30.0 / self.speed)

        def _gamma(self, t):
            pts = np.array([[0.0, 0, 0], [20, 0, 0], [20, 10, 0]])
            return constant_speed_polyline(pts, t, self.duration)

    line = Line()
    assert line.duration == 3.0 and line.length == pytest.approx(30.0, abs=1e-3)  # corner cut
    np.testing.assert_allclose(line(2.5), [20.0, 5.0, 0.0])
    env = gym.make("assm_gym/Trunk-Figure8-v0", task=line)          # mm, 3-D: accepted
    assert env.unwrapped.task is line
    with pytest.raises(ValueError, match="mm.*short_arm's workspace is in m"):
        gym.make("assm_gym/ShortArm-Trifolium-v0", task=line)
    env = gym.make("assm_gym/DoublePendulum-Track-v0")
    with pytest.raises(ValueError, match="written for trunk"):
        env.reset(options={"task": make_task("figure8")})

    @dataclass(frozen=True)
    class Flat(Line):                  # mm, but 2-D targets: not the trunk's 3-D tip
        def _gamma(self, t):
            return super()._gamma(t)[..., :2]

    with pytest.raises(ValueError, match=r"shape \(2,\); trunk's tip has 3 coordinates"):
        gym.make("assm_gym/Trunk-Figure8-v0", task=Flat())
    env = gym.make("assm_gym/Trunk-Figure8-v0")
    with pytest.raises(ValueError, match=r"shape \(2,\); trunk's tip has 3 coordinates"):
        env.reset(options={"task": Flat()})
    for name in TASKS:                    # every shipped task fits the robot of its env
        task = make_task(name)
        assert task.units in ("mm", "m", "rad") and task.robot


def test_info_and_reward_see_the_track_the_tube_and_the_obstacles():
    """info's track_distance, in_tube, obstacle_distance and violation, and the reward
    -(e / tube)^2 - 10 inside an obstacle (docs/tasks.md), on a track of one's own whose
    obstacle holds the pendulum's rest tip."""
    import gymnasium as gym

    import assm_gym  # noqa: F401
    from dataclasses import dataclass

    from assm_gym.tasks import Sphere, Task, set_fields

    env = gym.make("assm_gym/DoublePendulum-Track-v0", feedback_noise=0.0)
    _, info = env.reset(seed=0)
    rest = info["tip"]

    @dataclass(frozen=True)
    class Drift(Task):                 # from the rest tip, 0.2 rad per s along the first angle
        name, units, robot = "drift", "rad", "double_pendulum"

        def __post_init__(self):
            set_fields(self, duration=2.0)

        def _gamma(self, t):
            return rest + np.multiply.outer(0.2 * np.asarray(t), np.eye(len(rest))[0])

        @property
        def obstacles(self):
            return (Sphere(tuple(rest), 0.05),)

    task = Drift()
    env = gym.make("assm_gym/DoublePendulum-Track-v0", task=task, feedback_noise=0.0)
    env.reset(seed=0)
    tube = env.unwrapped.tube_radius
    assert tube == pytest.approx(task.tube_radius) and tube == pytest.approx(0.02 * 0.4, rel=1e-3)
    _, reward, *_, info = env.step(np.zeros(env.action_space.shape))
    tip, target = info["tip"], info["target"]
    dist = np.linalg.norm(tip - np.asarray(rest))
    assert info["obstacle_distance"] == pytest.approx(dist - 0.05) and info["violation"]
    nearest = np.min(np.linalg.norm(task.samples()[1] - tip, axis=1))
    assert info["track_distance"] == pytest.approx(nearest, abs=1e-6)
    assert info["in_tube"] == (nearest <= tube)
    e = np.linalg.norm(tip - target)
    assert reward == pytest.approx(-(e / tube) ** 2 - 10.0)
    env.close()
