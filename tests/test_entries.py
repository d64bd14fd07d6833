"""Every model-based entry of the leaderboard (the aSSM variants, Koopman, TPWL) runs the
first 40 steps of each track it is entered on (settings from the closed-loop table)
without a failed subproblem or a divergence, inside the input box."""
import gymnasium as gym
import pytest

import assm_gym  # noqa: F401
from controllers import run_episode
from leaderboard.entries import ENTRIES, make_controller

STEPS = 40
CASES = [(name, env) for name, e in ENTRIES.items() if e.family in ("aSSM", "linear")
         for env in e.envs]


@pytest.mark.parametrize("name,env_id", CASES)
def test_entry_runs_its_track(name, env_id):
    ctrl = make_controller(name, env_id)
    env = gym.wrappers.TimeLimit(gym.make(env_id).unwrapped, max_episode_steps=STEPS)
    r = run_episode(ctrl, env, seed=0)
    assert ctrl.name == name
    assert not r.diverged and len(r.inputs) == STEPS
    assert r.metrics.get("solver_failures", 0) == 0     # the LQR has no solver
    spec = ctrl.spec
    assert (r.inputs >= spec.u_low).all() and (r.inputs <= spec.u_high).all()
