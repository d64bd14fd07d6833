"""Every model-based entry of the leaderboard (the aSSM variants, Koopman, TPWL) runs the
first 40 steps of each track it is entered on (settings from the closed-loop table)
without a failed subproblem or a divergence, its own inputs inside the input box (none
clipped by the robot), and tracking: below zero input's ISE over the same steps (the
tuned rows at most 0.7x it; the paper's weights barely move the arms in 40 steps)."""
import gymnasium as gym
import numpy as np
import pytest

import assm_gym  # noqa: F401
from controllers import ZeroInput, run_episode
from leaderboard.entries import ENTRIES, make_controller

STEPS = 40
CASES = [(name, env) for name, e in ENTRIES.items() if e.family in ("aSSM", "linear")
         for env in e.envs]


def _run(ctrl, env_id):
    env = gym.wrappers.TimeLimit(gym.make(env_id).unwrapped, max_episode_steps=STEPS)
    return run_episode(ctrl, env, seed=0)


@pytest.fixture(scope="module")
def zero_ise():
    cache = {}

    def get(env_id):
        if env_id not in cache:
            cache[env_id] = _run(ZeroInput(), env_id).metrics["ise"]
        return cache[env_id]
    return get


@pytest.mark.parametrize("name,env_id", CASES)
def test_entry_runs_its_track(name, env_id, zero_ise):
    ctrl = make_controller(name, env_id)
    own = []                                   # the controller's inputs, before the robot
    act = ctrl.act
    ctrl.act = lambda obs, info: own.append(np.array(act(obs, info))) or own[-1]
    r = _run(ctrl, env_id)
    assert ctrl.name == name
    assert not r.diverged and len(r.inputs) == STEPS
    assert r.metrics.get("solver_failures", 0) == 0     # the LQR has no solver
    spec = ctrl.spec
    own = np.array(own)
    assert (own >= spec.u_low).all() and (own <= spec.u_high).all()
    assert r.metrics["n_clipped"] == 0
    bound = 1.0 if name.endswith("-paper") else 0.7
    assert r.metrics["ise"] < bound * zero_ise(env_id), (r.metrics["ise"], zero_ise(env_id))
