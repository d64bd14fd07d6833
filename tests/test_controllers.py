"""The Controller interface, the harness, and the quasi-static reference in closed loop."""
import gymnasium as gym
import numpy as np
import pytest

import assm_gym  # noqa: F401
from controllers import Controller, QuasiStaticPD, ZeroInput, run_episode

ENV = "assm_gym/DoublePendulum-Track-v0"


def test_quasi_static_pd_tracks_pendulum_track():
    qs = run_episode(QuasiStaticPD(), ENV, seed=0)
    zero = run_episode(ZeroInput(), ENV, seed=0)
    assert not qs.diverged and qs.metrics["completed"] == pytest.approx(1.0)
    # bound: 2e-3 rad^2 s over the 30 s track (rms error ~ 8 mrad), and 100x below rest
    assert qs.metrics["ise"] < 2e-3
    assert qs.metrics["ise"] < 0.01 * zero.metrics["ise"]
    assert qs.metrics["sync_tube_fraction"] == 1.0
    assert qs.privileged and not zero.privileged


def test_harness_record_and_timing():
    calls, seen, seen_tips = [], [], []

    class Slow(Controller):
        name = "slow"

        def act(self, obs, info):
            calls.append(info["time"])
            seen.append(info["observable"])
            seen_tips.append(info["observed_tip"])
            import time
            time.sleep(0.002)
            return np.zeros(self.spec.n_u)

    env = gym.make(ENV)
    env.reset(seed=0, options=None)
    from assm_gym.tasks import PerlinBox
    r = run_episode(Slow(), env, seed=0, options={"task": PerlinBox(period=0.3)})
    n = 30
    assert r.inputs.shape == (n, 2) and r.tips.shape == (n + 1, 2) and r.t.shape == (n + 1,)
    assert len(calls) == n and r.solve_ms.median >= 2.0
    # what the controller saw: the pendulum's whole phase space, its tip part the observed tip
    assert r.observables.shape == (n + 1, 4)
    np.testing.assert_array_equal(r.observables[:n], np.asarray(seen))
    np.testing.assert_array_equal(r.observed[:n], np.asarray(seen_tips))
    assert r.observed.shape == (n + 1, 2)
    np.testing.assert_allclose(r.targets, r.task(r.t))
    assert r.metrics["ise"] == pytest.approx(np.trapezoid(np.sum(r.targets ** 2, 1), r.t))


def test_privileged_spec_only_for_privileged_controllers():
    seen = {}

    class Peek(ZeroInput):
        def reset(self, spec):
            super().reset(spec)
            seen[self.privileged] = spec.robot

    class PeekPriv(Peek):
        privileged = True

    from assm_gym.tasks import PerlinBox
    for c in (Peek(), PeekPriv()):
        run_episode(c, ENV, seed=0, options={"task": PerlinBox(period=0.05)})
    from assm_gym.robots.double_pendulum import DoublePendulum
    assert seen[False] is None and isinstance(seen[True], DoublePendulum)


def test_quasi_static_refuses_unprivileged_spec():
    from controllers import EpisodeSpec
    env = gym.make(ENV)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="privileged"):
        QuasiStaticPD().reset(EpisodeSpec.from_env(env, privileged=False))


def test_same_seed_same_result_with_noise():
    kw = {"feedback_noise": 0.01}
    a = run_episode(QuasiStaticPD(), ENV, seed=4, env_kwargs=kw)
    b = run_episode(QuasiStaticPD(), ENV, seed=4, env_kwargs=kw)
    np.testing.assert_array_equal(a.tips, b.tips)
    c = run_episode(QuasiStaticPD(), ENV, seed=5, env_kwargs=kw)
    assert not np.array_equal(a.tips, c.tips)


def test_sb3_model_as_controller():
    from stable_baselines3 import PPO

    from assm_gym.tasks import PerlinBox
    from controllers import SB3Policy
    env = gym.make(ENV)
    model = PPO("MlpPolicy", env, seed=0, n_steps=64, batch_size=32, device="cpu")
    policy = SB3Policy(model, name="ppo")
    r = run_episode(policy, env, seed=0, options={"task": PerlinBox(period=0.2)})
    obs, _ = env.reset(seed=0, options={"task": PerlinBox(period=0.2)})
    expected = np.clip(model.predict(obs, deterministic=True)[0], -10, 10)
    np.testing.assert_allclose(r.inputs[0], expected, rtol=1e-6)
    assert r.inputs.shape == (20, 2) and np.all(np.abs(r.inputs) <= 10)
    wrong = PPO("MlpPolicy", gym.make("assm_gym/DoublePendulum-Track-v0", preview=(1,)),
                seed=0, n_steps=64, batch_size=32, device="cpu")
    with pytest.raises(ValueError, match="observes shape"):
        run_episode(SB3Policy(wrong), env, seed=0)
    short = PPO("MlpPolicy", gym.make("assm_gym/ShortArm-Random-v0"), seed=0, n_steps=64,
                batch_size=32, device="cpu")     # the arms observe alike, act with 6 and 8 inputs
    with pytest.raises(ValueError, match="acts with shape"):
        run_episode(SB3Policy(short), "assm_gym/LongArm-Random-v0", seed=0)
