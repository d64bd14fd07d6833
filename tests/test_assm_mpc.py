"""The aSSM MPC in closed loop on the double pendulum (fast: about 30 s on one core), and
its robustness to rounding on the first petal of the short arm's Trifolium."""
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import assm_gym  # noqa: F401
from assm_gym.tasks import PerlinBox, Sphere, set_fields
from assm_gym.tasks.tracks import Trifolium
from controllers import ZeroInput, load_pretrained, run_episode
from controllers.assm_mpc import ASSMMPC, SSMPlanningModel
from controllers.mpc import MPC, closed_loop

ENV = "assm_gym/DoublePendulum-Track-v0"
# the pendulum's 2D SSM moves the tip along one mode shape within a horizon; the learned
# static input at the target (input_cost="target") carries the other direction
SETTINGS = dict(horizon=10, Qz=10.0, Ru=1e-2, input_cost="target")


@pytest.fixture(scope="module")
def models():
    return {v: load_pretrained("double_pendulum", v, "qpr") for v in ("adiabatic", "zeroth")}


def test_tracks_pendulum_track_far_below_zero_input(models):
    mpc = ASSMMPC(models["adiabatic"], **SETTINGS)
    r = run_episode(mpc, ENV, seed=0)
    zero = run_episode(ZeroInput(), ENV, seed=0)
    assert not r.diverged and r.metrics["completed"] == pytest.approx(1.0)
    # measured 0.038 rad^2 s (3.1% of zero input's 1.22; privileged quasi-static PD 5.4e-4)
    assert r.metrics["ise"] < 0.05 * zero.metrics["ise"]
    assert mpc.stats["failed"] == 0
    assert r.controller == "assm-mpc"
    assert np.all(r.inputs >= -10) and np.all(r.inputs <= 10)


def test_assm_beats_zeroth_order_mpc(models):
    task = {"task": PerlinBox(period=10.0)}
    ise = {v: run_episode(ASSMMPC(m, **SETTINGS), ENV, seed=0, options=task).metrics["ise"]
           for v, m in models.items()}
    # the zeroth order has no static map (u_s = 0 everywhere): it lags the track
    assert ise["adiabatic"] < 0.5 * ise["zeroth"]


def test_same_seed_same_result(models):
    task = {"task": PerlinBox(period=1.0)}
    kw = {"feedback_noise": 0.002}
    a = run_episode(ASSMMPC(models["adiabatic"], **SETTINGS), ENV, seed=3, options=task, env_kwargs=kw)
    b = run_episode(ASSMMPC(models["adiabatic"], **SETTINGS), ENV, seed=3, options=task, env_kwargs=kw)
    np.testing.assert_array_equal(a.inputs, b.inputs)
    np.testing.assert_array_equal(a.tips, b.tips)


def test_paper_cost_runs_and_reuses_the_problem(models):
    """The paper's cost (||u||_Ru on the total input): one QP set up per episode, reused."""
    mpc = ASSMMPC(models["adiabatic"], horizon=2, Qz=1.0, Ru=1e-3)
    r = run_episode(mpc, ENV, seed=0, options={"task": PerlinBox(period=0.5)})
    assert not r.diverged and r.inputs.shape == (50, 2)
    qp = mpc._qp
    mpc.act(np.zeros(14, np.float32), {"observable": np.zeros(4), "time": 0.5})
    assert mpc._qp is qp and mpc.stats["failed"] == 0


def test_bad_input_raises(models):
    with pytest.raises(TypeError, match="SSMModel"):
        ASSMMPC("double_pendulum")
    with pytest.raises(ValueError, match="horizon"):
        ASSMMPC(models["adiabatic"], horizon=0)
    with pytest.raises(ValueError, match="input_cost"):
        ASSMMPC(models["adiabatic"], input_cost="nope")
    with pytest.raises(ValueError, match="Qz"):
        run_episode(ASSMMPC(models["adiabatic"], Qz=[1.0, 2.0, 3.0]), ENV, seed=0)
    with pytest.raises(ValueError, match="robot 'double_pendulum'"):
        run_episode(ASSMMPC(models["adiabatic"]), "assm_gym/ShortArm-Trifolium-v0", seed=0)
    with pytest.raises(ValueError, match="grid='tip'"):    # the trunk's QPR grid is reduced
        ASSMMPC(load_pretrained("trunk_5d", "adiabatic", "qpr"), input_cost="target")
    arm = load_pretrained("short_arm_4d", "adiabatic", "qpr")
    with pytest.raises(ValueError, match="robot 'short_arm'"):
        run_episode(ASSMMPC(arm), ENV, seed=0)


def test_direct_and_cvxpy_backends_agree(models):
    """The OSQP-direct assembly solves the very problem the cvxpy one states."""
    task = {"task": PerlinBox(period=0.5)}
    kw = dict(SETTINGS, Rdu=1e-2)
    a = run_episode(ASSMMPC(models["adiabatic"], backend="cvxpy", **kw), ENV, seed=0, options=task)
    b = run_episode(ASSMMPC(models["adiabatic"], backend="direct", **kw), ENV, seed=0, options=task)
    np.testing.assert_allclose(a.inputs, b.inputs, atol=1e-6)
    with pytest.raises(ValueError, match=r"one of \('OSQP', 'Clarabel'\)"):
        ASSMMPC(models["adiabatic"], solver="CLARABEL")      # cvxpy's name, not the direct one
    c = run_episode(ASSMMPC(models["adiabatic"], backend="cvxpy", solver="CLARABEL", **kw), ENV,
                    seed=0, options=task)
    np.testing.assert_allclose(c.inputs, b.inputs, atol=1e-4)


@dataclass(frozen=True)
class _BoxWithSphere(PerlinBox):
    """The pendulum track with a sphere of 0.03 rad sitting on it at 60% of the episode."""

    @property
    def obstacles(self):
        return (Sphere(tuple(float(x) for x in self(0.6 * self.duration)), 0.03),)


def test_soft_obstacles_keep_the_tip_mostly_out(models):
    task = {"task": _BoxWithSphere(period=3.0)}
    free, avoid = (run_episode(ASSMMPC(models["adiabatic"], obstacles=flag, obstacle_mode="soft",
                                       **SETTINGS), ENV, seed=0, options=task).metrics
                   for flag in (False, True))
    # measured: violation ratio 0.033 -> 0.013, max violation 17.4 -> 5.5 mrad
    assert free["max_violation"] > 0.01
    assert avoid["max_violation"] < 0.5 * free["max_violation"]
    assert avoid["violation_ratio"] < 0.6 * free["violation_ratio"]


def test_hard_obstacles_keep_the_tip_out(models):
    task = {"task": _BoxWithSphere(period=3.0)}
    kw = dict(closed_loop("double_pendulum").settings.flat())
    run = {mode: run_episode(MPC(SSMPlanningModel(models["adiabatic"]), **{**kw, **extra}), ENV,
                             seed=0, options=task).metrics
           for mode, extra in {"free": {"obstacles": False},
                               "hard": {"obstacle_mode": "hard", "obstacle_margin": 0.005}}.items()}
    assert run["free"]["max_violation"] > 0.01            # the unconstrained tip goes through
    assert run["hard"]["max_violation"] < 0.1 * run["free"]["max_violation"]
    assert run["hard"]["solver_failures"] == 0


@dataclass(frozen=True)
class _ShortTrifolium(Trifolium):
    """The first 3 s of the short arm's Trifolium (its first petal)."""

    def __post_init__(self):
        set_fields(self, duration=3.0)


@pytest.mark.parametrize("entry", ["assm-mpc", "assm-mpc-zeroth", "koopman-mpc"])
def test_rounding_moves_no_ise_by_two_percent(entry):
    """Issue 19, item 4: every observation scaled by (1 - 1e-12) moves the ISE by < 2% (the
    seven tracks: ``python benchmarks/mpc_rounding.py --tracks all``)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from mpc_rounding import ise_change
    a, b = ise_change(entry, "assm_gym/ShortArm-Trifolium-v0",
                      options={"task": _ShortTrifolium()})
    assert np.isfinite(a) and a > 0
    assert abs(b - a) <= 0.02 * a
