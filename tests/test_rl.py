"""The RL baseline: training, saving, reloading, the shipped agents and their cards."""
from __future__ import annotations

import json
import shutil

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import assm_gym  # noqa: F401,E402
from baselines.rl import ROBOTS, Trainer, load_agent, make_rl_controller  # noqa: E402
from baselines.rl.agents import AGENTS_DIR  # noqa: E402
from baselines.rl.envs import make_training_venv  # noqa: E402
from controllers import SB3Policy, ZeroInput, run_episode  # noqa: E402
from controllers.base import EpisodeSpec  # noqa: E402

SHIPPED = sorted(p.stem for p in AGENTS_DIR.glob("*.zip"))
TINY = {"learning_starts": 300, "buffer_size": 5_000, "batch_size": 64,
        "policy_kwargs": {"net_arch": [32, 32]}}
SHORT = {"task_kwargs": {"period": 2.0}}


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """1,500 SAC steps on the pendulum's random tracks (2 s long), then resumed to 2,000."""
    run_dir = tmp_path_factory.mktemp("rl")
    kw = dict(seed=3, hyper=TINY, subprocess=False, eval_seeds=(10 ** 6,), env_kwargs=SHORT)
    model = Trainer("pendulum", run_dir, **kw).run(1_500, eval_every=1_000, checkpoint_every=1_000,
                                                   progress=False)
    first = model.num_timesteps
    # a checkpoint written before these keys existed (runs under way) resumes the same way
    state_path = run_dir / "checkpoint" / "state.json"
    state = json.loads(state_path.read_text())
    for key in ("hyper", "n_envs", "elapsed_s", "replay_refills", "continued_from"):
        del state[key]
    state_path.write_text(json.dumps(state))
    resumed = Trainer("pendulum", run_dir, **kw)
    model = resumed.run(2_000, resume=True, eval_every=1_000, checkpoint_every=1_000, progress=False)
    return run_dir, first, model, resumed


def _observations(env_id: str, n: int, seed: int = 0):
    env = gym.make(f"assm_gym/{env_id}")
    obs, _ = env.reset(seed=seed)
    spec = EpisodeSpec.from_env(env, False)
    rng = np.random.default_rng(seed)
    out = [obs]
    for _ in range(n - 1):
        obs, *_ = env.step(rng.uniform(env.unwrapped.robot.u_low, env.unwrapped.robot.u_high))
        out.append(obs)
    return spec, out


def test_tiny_training_saves_resumes_and_reloads(tiny_run):
    run_dir, first, model, trainer = tiny_run
    assert first == 1_500 and model.num_timesteps == 2_000
    assert [r["steps"] for r in trainer.history] == [0, 1_000, 1_500, 2_000]  # log kept across resume
    assert all(np.isfinite(r["ise"]) and r["ise"] > 0 for r in trainer.history)
    reloaded, card = load_agent(run_dir / "final.zip")
    assert card["steps"] == 2_000 and card["robot"] == "double_pendulum"
    assert card["observation"]["size"] == 2 * (4 + 5) and card["action"]["low"] == [-10.0, -10.0]
    spec, observations = _observations("DoublePendulum-Random-v0", 30)
    live, loaded = SB3Policy(model, card=card), SB3Policy(reloaded, card=card)
    live.reset(spec)
    loaded.reset(spec)
    a = np.array([live.act(o, {}) for o in observations])
    b = np.array([loaded.act(o, {}) for o in observations])
    np.testing.assert_array_equal(a, b)
    assert np.all(np.abs(a) <= 10) and np.ptp(a, axis=0).max() > 1e-3   # acts, not constant
    # the same seed gives the same agent
    again = SB3Policy(load_agent(run_dir / "final.zip")[0], card=card)
    again.reset(spec)
    np.testing.assert_array_equal(b, [again.act(o, {}) for o in observations])


def test_deployed_policy_sees_what_training_saw(tiny_run):
    """The Controller's features and normalisation equal the training wrappers' + VecNormalize."""
    from stable_baselines3.common.vec_env import VecNormalize
    run_dir, _, _, _ = tiny_run
    model, card = load_agent(run_dir / "final.zip")
    norm = card["obs_normalisation"]
    venv = VecNormalize(make_training_venv("DoublePendulum-Random-v0", 1, 11, 0.1, -100.0, 0.98,
                                           subprocess=False, env_kwargs=SHORT), training=False, norm_reward=False,
                        clip_obs=norm["clip_obs"], epsilon=norm["epsilon"])
    venv.obs_rms.mean, venv.obs_rms.var = np.array(norm["mean"]), np.array(norm["var"])
    policy = SB3Policy(model, card=card)
    env = gym.make("assm_gym/DoublePendulum-Random-v0", **SHORT)
    obs, _ = env.reset(seed=11)
    policy.reset(EpisodeSpec.from_env(env, False))
    x = venv.reset()
    for _ in range(20):
        np.testing.assert_allclose(policy.policy_input(obs), x[0], rtol=1e-5, atol=1e-5)
        a_norm = model.predict(x, deterministic=True)[0]
        u = env.unwrapped.robot.u_low + (a_norm[0] + 1) * 0.5 * 20.0
        obs, *_ = env.step(u)
        x, *_ = venv.step(a_norm)
    venv.close()


@pytest.mark.skipif(not SHIPPED, reason="no shipped agent")
@pytest.mark.parametrize("robot", SHIPPED)
def test_shipped_agent_acts_on_every_track(robot):
    """Every shipped zip (a robot's agent, or another of it such as short_arm_randomized)
    acts on every track of its card's robot, and tracks it: over the first 100 steps its
    ISE is below half zero input's (0.002-0.08 of it when shipped)."""
    path = AGENTS_DIR / f"{robot}.zip"
    robot = json.loads(path.with_suffix(".json").read_text())["robot"]
    for track in ROBOTS[robot][1]:
        policy = make_rl_controller(track, path=path)
        assert policy.card["robot"] == robot and policy.card["steps"] > 0
        spec, observations = _observations(track, 5)
        policy.reset(spec)
        actions = np.array([policy.act(o, {}) for o in observations])
        assert actions.shape == (5, spec.n_u) and np.all(np.isfinite(actions))
        assert np.all(actions >= spec.u_low) and np.all(actions <= spec.u_high)
        kw = {"env_kwargs": {"max_episode_steps": 100}, "seed": 0}
        ise = run_episode(make_rl_controller(track, path=path), track, **kw).metrics["ise"]
        assert ise < 0.5 * run_episode(ZeroInput(), track, **kw).metrics["ise"], track


@pytest.mark.parametrize("robot", SHIPPED)
def test_shipped_agent_budget_says_how_its_robots_were_drawn(robot):
    from baselines.rl import budget
    card = json.loads((AGENTS_DIR / f"{robot}.json").read_text())
    text = budget(card)
    assert text.startswith(f"{card['algorithm']} {card['steps']:,} steps")
    if card.get("randomize"):
        assert text.endswith(")") and "robots drawn per episode (" in text
        assert all(name in text for name in card["randomize"])
    else:
        assert "drawn" not in text


@pytest.mark.skipif(not SHIPPED, reason="no shipped agent")
def test_mismatched_agents_raise(tmp_path):
    robot = SHIPPED[0]
    other = next(t for r, (_, tracks) in ROBOTS.items() if r != robot for t in tracks)
    with pytest.raises(ValueError, match="trained on"):
        make_rl_controller(other, path=AGENTS_DIR / f"{robot}.zip")
    own = ROBOTS[robot][1][0]
    policy = make_rl_controller(own)
    with pytest.raises(ValueError, match="preview"):        # another observation layout
        run_episode(policy, f"assm_gym/{own}", env_kwargs={"preview": (1, 2)})
    with pytest.raises(ValueError, match="robot"):          # another robot, same sizes or not
        run_episode(policy, f"assm_gym/{other}")
    # a card that is not the zip's
    shutil.copy(AGENTS_DIR / f"{robot}.zip", tmp_path / "a.zip")
    card = json.loads((AGENTS_DIR / f"{robot}.json").read_text())
    card["weights_sha256"] = "0" * 64
    (tmp_path / "a.json").write_text(json.dumps(card))
    with pytest.raises(ValueError, match="SHA-256"):
        load_agent(tmp_path / "a.zip")
    with pytest.raises(FileNotFoundError):
        load_agent(tmp_path / "missing.zip")
    with pytest.raises(KeyError, match="no RL agent"):
        make_rl_controller("Cartpole-v1")


def test_evaluate_policy_on_a_registered_env(tiny_run):
    """SB3's evaluate_policy on the registered env gives the harness's return, same seed."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecNormalize
    run_dir, _, _, _ = tiny_run
    model, card = load_agent(run_dir / "final.zip")
    norm = card["obs_normalisation"]
    venv = VecNormalize(make_training_venv("DoublePendulum-Random-v0", 1, 5, 0.1, -100.0, 0.98,
                                           subprocess=False, env_kwargs=SHORT), training=False, norm_reward=False)
    venv.obs_rms.mean, venv.obs_rms.var = np.array(norm["mean"]), np.array(norm["var"])
    returns, lengths = evaluate_policy(model, venv, n_eval_episodes=1, deterministic=True,
                                       return_episode_rewards=True)
    venv.close()
    env = gym.wrappers.RecordEpisodeStatistics(gym.make("assm_gym/DoublePendulum-Random-v0", **SHORT))
    result = run_episode(SB3Policy(model, card=card), env, seed=5)
    assert lengths[0] == len(result.inputs) == 200
    # Monitor records the env's own reward (under the training wrappers): the harness's return
    np.testing.assert_allclose(returns[0], env.return_queue[-1], rtol=1e-4)
    assert returns[0] < 0


def test_training_wrappers():
    """[-1, 1] actions reach the input box; the reward is the env's, floored and scaled."""
    from baselines.rl.envs import wrap_for_training
    env = wrap_for_training(gym.make("assm_gym/DoublePendulum-Random-v0"), 0.1, -100.0, 0.98)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (18,) and np.all(obs[16:] == 0)       # no velocity at the first step
    floored = 0
    for _ in range(150):                                      # full torque flings the pendulum
        obs, r, term, trunc, info = env.step(np.ones(2, dtype=np.float32))
        raw = -(np.linalg.norm(info["tip"] - info["target"]) / env.unwrapped.tube_radius) ** 2
        assert r == pytest.approx(0.1 * max(raw, -100.0))
        floored += raw < -100
    assert floored > 0 and env.unwrapped.robot.u_high[0] == 10.0
    np.testing.assert_allclose(obs[2:4] - obs[:2], obs[14:16], atol=1e-5)   # the error feature
    assert np.linalg.norm(obs[16:]) > 1.0                     # a moving tip has a velocity
    with pytest.raises(ValueError):
        wrap_for_training(gym.make("assm_gym/DoublePendulum-Random-v0"), 0.1, 0.0, 0.98)


def test_training_under_drawn_robots_is_recorded_and_resumes_only_the_same_way(tmp_path):
    """assm-train --randomize: the training envs and the held-out evaluation draw their
    robots (relative half-widths), the card and the checkpoint record the spec, and a
    resume with another spec is refused; a bad spec fails before any training."""
    from baselines.rl.cli import main as cli_main
    from baselines.rl.envs import make_training_venv
    from baselines.rl.train import RunRefused
    spec = {"m1": 0.1, "damping": 0.3}
    kw = dict(seed=3, hyper=TINY, subprocess=False, eval_seeds=(10 ** 6,),
              env_kwargs={**SHORT, "randomize": spec})
    Trainer("pendulum", tmp_path, **kw).run(400, eval_every=400, checkpoint_every=400,
                                            progress=False)
    card = json.loads((tmp_path / "final.json").read_text())
    assert card["randomize"] == spec and card["env_kwargs"]["randomize"] == spec
    assert json.loads((tmp_path / "checkpoint" / "state.json").read_text())["randomize"] == spec
    venv = make_training_venv("DoublePendulum-Random-v0", 2, 0, 1.0, -10.0, 0.99, False,
                              {"randomize": spec})
    venv.reset()
    drawn = [p["m1"] for p in venv.get_attr("physical")]
    assert len(set(drawn)) == 2 and all(0.9 <= m <= 1.1 for m in drawn)
    other = dict(kw, env_kwargs={**SHORT, "randomize": {"m1": 0.2}})
    with pytest.raises(RunRefused, match="randomize"):
        Trainer("pendulum", tmp_path, **other).run(800, resume=True, eval_every=400,
                                                   checkpoint_every=400, progress=False)
    # without --randomize a resume keeps the run's own drawn robots
    kept = Trainer("pendulum", tmp_path, **dict(kw, env_kwargs=dict(SHORT)))
    kept._plan(True, None)
    assert kept.env_kwargs["randomize"] == spec
    # a range is a tuple when asked and a list in the checkpoint: the same spec
    state_file = tmp_path / "checkpoint" / "state.json"
    state = json.loads(state_file.read_text())
    state_file.write_text(json.dumps({**state, "randomize": {"m1": [0.95, 1.05]}}))
    ranged = dict(kw, env_kwargs={**SHORT, "randomize": {"m1": (0.95, 1.05)}})
    Trainer("pendulum", tmp_path, **ranged)._plan(True, None)
    for bad in ("m1", "mass=0.1", "m1=0.95"):
        with pytest.raises(SystemExit):
            cli_main(["pendulum", "--randomize", bad, "--run-dir", str(tmp_path / "x")])
