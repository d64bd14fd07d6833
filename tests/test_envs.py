"""One parametrised suite over every registered env id (dm_control style)."""
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import assm_gym

IDS = list(assm_gym.ENV_IDS)


def _actions(env, n, seed=0):
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    return [rng.uniform(low, high) for _ in range(n)]


def _rollout(env_id, seed, n=15):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in _actions(env, n):
        obs, *_ = env.step(a)
        out.append(obs)
    env.close()
    return np.array(out)


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_and_sb3_checkers(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env
    env = gym.make(env_id)
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=False)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_rollout_and_observation_layout(env_id):
    a, b = _rollout(env_id, 3), _rollout(env_id, 3)
    np.testing.assert_array_equal(a, b)
    env = gym.make(env_id)
    obs, info = env.reset(seed=0)
    w = env.unwrapped.robot.n_w
    assert obs.shape == env.observation_space.shape == (w * (2 + len(env.unwrapped.preview)),)
    np.testing.assert_allclose(obs[w:2 * w], info["target"], atol=1e-6)
    np.testing.assert_allclose(obs[:w], info["tip"], atol=1e-4)
    u = env.unwrapped
    assert u.preview == (1, 2, 5, 10, 20)                   # the documented default
    for _ in range(2):                                      # at the reset and after a step
        for k, off in enumerate(u.preview):                 # the target k control steps on
            np.testing.assert_allclose(obs[(2 + k) * w:(3 + k) * w],
                                       u.task(info["time"] + off * u.dt), atol=1e-6)
        obs, *_, info = env.step(env.action_space.sample() * 0.0)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_seed_changes_random_tasks_only(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    task0 = env.unwrapped.task
    env.reset(seed=1)
    task1 = env.unwrapped.task
    mid = 0.37 * min(task0.duration, task1.duration)
    differ = not np.allclose(task0(mid), task1(mid))
    assert differ == env.unwrapped.task_template.randomized
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_render_returns_rgb_frame(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    for a in _actions(env, 3):
        env.step(a)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.shape[0] > 100 and frame.shape[1] > 100
    assert frame.std() > 0  # something was drawn
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_vector_envs_in_subprocesses(env_id):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv
    pickle.loads(pickle.dumps(gym.make(env_id).unwrapped))
    venv = gym.make_vec(env_id, 2, vectorization_mode="async")
    venv.reset(seed=0)
    obs, rew, term, trunc, _ = venv.step(venv.action_space.sample())
    assert obs.shape[0] == 2 and np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
    venv.close()
    # SB3 starts fresh "forkserver" workers that have not imported assm_gym: the
    # "module:id" form makes gym.make import it (plain ids work from a user's script,
    # whose __main__ the forkserver preloads).
    sb3 = make_vec_env(f"assm_gym:{env_id}", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    sb3.reset()
    obs, rew, done, _ = sb3.step(np.stack([sb3.action_space.sample() for _ in range(2)]))
    assert obs.shape[0] == 2 and np.all(np.isfinite(obs))
    sb3.close()


@pytest.mark.parametrize("env_id", IDS)
def test_bad_actions(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    n_u = env.action_space.shape[0]
    with pytest.raises(ValueError, match="finite values"):
        env.step(np.full(n_u, np.nan))
    with pytest.raises(ValueError, match=str(n_u)):
        env.step(np.zeros(n_u + 1))
    too_big = env.action_space.high + 1.0
    *_, info = env.step(too_big)
    assert info["n_clipped"] == n_u and info["clipped_total"] == n_u
    env.close()


def test_unknown_options_and_keywords_are_listed():
    env = gym.make(IDS[0])
    with pytest.raises(ValueError, match="valid: \\['task', 'robot_seed'\\]"):
        env.reset(options={"tsk": "figure8"})
    with pytest.raises(KeyError, match="valid tasks"):
        env.reset(options={"task": "no-such-task"})
    with pytest.raises(TypeError, match="feedback_noise"):
        gym.make(IDS[0], feedback_nois=0.1)


def test_reset_task_option_sets_the_episode_task():
    from assm_gym.tasks import PerlinBox
    env = gym.make("assm_gym/DoublePendulum-Track-v0")
    task = PerlinBox(seed=7, period=5.0)
    env.reset(seed=0, options={"task": task})
    assert env.unwrapped.task is task and env.unwrapped.n_steps == 500
    env.reset(seed=0)
    assert env.unwrapped.task is env.unwrapped.task_template


def test_random_task_by_name_draws_per_seed_and_a_task_object_runs_as_given():
    env = gym.make("assm_gym/DoublePendulum-Track-v0")
    a, _ = env.reset(seed=0, options={"task": "pendulum_random"})
    b, _ = env.reset(seed=1, options={"task": "pendulum_random"})
    c, _ = env.reset(seed=0, options={"task": "pendulum_random"})
    assert not np.array_equal(a, b) and np.array_equal(a, c)
    from assm_gym.tasks import make_task
    task = make_task("pendulum_random")
    env.reset(seed=1, options={"task": task})
    assert env.unwrapped.task is task


@pytest.mark.parametrize("env_id", ["assm_gym/DoublePendulum-Track-v0", "assm_gym/ShortArm-Random-v0",
                                    "assm_gym/LongArm-Random-v0", "assm_gym/Trunk-Figure8-v0"])
def test_a_copied_or_pickled_env_steps_as_the_original(env_id):
    import copy
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    actions = _actions(env, 8)
    for a in actions[:3]:
        env.step(a)
    twins = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    for a in actions[3:]:
        obs = env.step(a)[0]
        for twin in twins:
            np.testing.assert_array_equal(twin.step(a)[0], obs)


def test_unwrapped_env_before_reset_says_so_and_does_not_move():
    from assm_gym.envs.tracking import TrackingEnv
    env = TrackingEnv("double_pendulum", "pendulum_track", render_mode="rgb_array")
    state = env.robot.state
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(2))
    with pytest.raises(gym.error.ResetNeeded):
        env.render()
    np.testing.assert_array_equal(env.robot.state, state)
    assert env.tube_radius == env.task.tube_radius


def test_preview_offsets_must_be_whole_steps():
    with pytest.raises(ValueError, match="whole control steps"):
        gym.make("assm_gym/DoublePendulum-Track-v0", preview=(1.5,))
    assert gym.make("assm_gym/DoublePendulum-Track-v0", preview=(2.0,)).unwrapped.preview == (2,)


def test_info_physical_follows_set_physical_and_the_constructor_checks_damping():
    env = gym.make("assm_gym/DoublePendulum-Track-v0")
    env.unwrapped.robot.set_physical(m1=2.0)
    assert env.reset(seed=0)[1]["physical"]["m1"] == 2.0
    with pytest.raises(ValueError, match="damping.*valid range"):
        gym.make("assm_gym/DoublePendulum-Track-v0", robot_kwargs={"damping": 50.0})


def test_episode_truncates_at_task_duration():
    from assm_gym.tasks import PerlinBox
    env = gym.make("assm_gym/DoublePendulum-Track-v0")
    env.reset(seed=0, options={"task": PerlinBox(period=0.5)})
    steps = 0
    while True:
        *_, term, trunc, info = env.step(np.zeros(2))
        steps += 1
        if term or trunc:
            break
    assert trunc and not term and steps == 50 and info["time"] == pytest.approx(0.5)


def test_diverging_simulation_terminates_with_flag():
    env = gym.make("assm_gym/DoublePendulum-Track-v0")
    obs0, _ = env.reset(seed=0)
    env.unwrapped.robot.state = np.array([0.0, 0.0, 5e3, 0.0])
    obs, rew, term, trunc, info = env.step(np.zeros(2))
    assert term and info["diverged"] and np.all(np.isfinite(obs))


def test_feedback_noise_is_bounded_and_only_observed():
    env = gym.make("assm_gym/DoublePendulum-Track-v0", feedback_noise=0.02)
    env.reset(seed=0)
    errs = []
    for _ in range(200):
        obs, *_, info = env.step(np.zeros(2))
        errs.append(np.linalg.norm(obs[:2] - info["tip"]))
    errs = np.array(errs)
    assert errs.max() <= 0.02 + 1e-6 and errs.mean() > 0.005
    assert env.unwrapped.tube_radius == pytest.approx(env.unwrapped.task.tube_radius + 0.02)


def test_info_observable_is_the_measurement_with_the_noisy_tip():
    env = gym.make("assm_gym/DoublePendulum-Track-v0", feedback_noise=0.01)
    env.reset(seed=0)
    obs, *_, info = env.step(np.array([1.0, 0.5]))
    y = info["observable"]
    assert y.shape == (4,)                                  # full phase space, as the paper
    np.testing.assert_allclose(y[:2], obs[:2], atol=1e-6)    # the noisy observed angles
    np.testing.assert_allclose(y[2:], env.unwrapped.robot.state[2:])


def test_applied_input_is_the_robots_clip_and_what_the_harness_logs():
    from controllers import Controller, run_episode
    from assm_gym.tasks import PerlinBox

    class Overdrive(Controller):
        name = "overdrive"

        def act(self, obs, info):
            return 3.0 * self.spec.u_high * np.array([1.0, -1.0])     # far outside the box

    env = gym.make("assm_gym/DoublePendulum-Track-v0")
    _, info = env.reset(seed=0)
    assert info["applied_input"] is None
    r = env.unwrapped.robot
    _, _, _, _, info = env.step(np.array([1e3, 0.1]))
    np.testing.assert_array_equal(info["applied_input"], [r.u_high[0], 0.1])
    assert info["n_clipped"] == 1
    res = run_episode(Overdrive(), env, options={"task": PerlinBox(period=0.2)})
    np.testing.assert_array_equal(res.inputs, np.tile([r.u_high[0], r.u_low[1]], (20, 1)))
    assert res.n_clipped == 40


def test_record_video_writes_the_episode(tmp_path):
    from assm_gym.tasks import PerlinBox
    env = gym.make("assm_gym/DoublePendulum-Track-v0", render_mode="rgb_array",
                   task=PerlinBox(period=0.3))
    env = gym.wrappers.RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda k: True,
                                   disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        *_, term, trunc, _ = env.step(np.zeros(2))
        done = term or trunc
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000
