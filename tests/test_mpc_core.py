"""The model-agnostic MPC core: settings, the refactor's equivalence, hard obstacles, robustness."""
import csv
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import assm_gym  # noqa: F401
from assm_gym.metrics import ise
from assm_gym.tasks import Figure8, PerlinBox, Task, make_task
from controllers import load_pretrained, run_episode
from controllers.assm_mpc import ASSMMPC, SSMPlanningModel, pretrained_mpc
from controllers.base import EpisodeSpec
from controllers.mpc import MPC, TABLE, ClosedLoop, MPCSettings, closed_loop, task_family
from controllers.mpc.qp import DirectQP

PENDULUM = "assm_gym/DoublePendulum-Track-v0"
REFERENCE = "tests/data/mpc_reference_inputs.npz"


@pytest.fixture(scope="module")
def pendulum():
    return load_pretrained("double_pendulum", "adiabatic", "qpr")


def _inputs(mpc, env_id, n, task=None):
    env = gym.make(env_id)
    obs, info = env.reset(seed=0, options={"task": task} if task is not None else None)
    mpc.reset(EpisodeSpec.from_env(env, False))
    us = []
    for _ in range(n):
        us.append(mpc.act(obs, info))
        obs, *_, info = env.step(us[-1])
    env.close()
    return np.array(us)


@dataclass(frozen=True)
class _Figure8AllAxes(Figure8):
    """The figure-8 scored in x, y and z, as the pre-refactor MPC tracked it."""

    scored_axes = None


# the trunk settings the monolithic MPC's PRESETS gave (before the sweep chose new ones)
OLD_TRUNK = dict(horizon=2, Qz=1.0, Ru=1e-5, input_cost="total", tip_offset=False)
# the pendulum's row the reference inputs were checked with (before the sweep per model)
OLD_PENDULUM = dict(horizon=10, Qz=10.0, Ru=1e-2, input_cost="target")


def test_core_reproduces_the_pre_refactor_mpc():
    """Inputs recorded from the monolithic aSSM MPC (commit 713bd47) on the same episodes."""
    ref = np.load(REFERENCE)
    cases = {
        "pend": (pretrained_mpc("double_pendulum", "adiabatic", "qpr", **OLD_PENDULUM),
                 PENDULUM, None),
        "pend_cvxpy": (pretrained_mpc("double_pendulum", "adiabatic", "qpr", backend="cvxpy",
                                      **OLD_PENDULUM), PENDULUM, None),
        "fig8": (pretrained_mpc("trunk_5d", "adiabatic", "midw", **OLD_TRUNK),
                 "assm_gym/Trunk-Figure8-v0", _Figure8AllAxes()),
        "pacobs": (pretrained_mpc("trunk_5d", "adiabatic", "midw", **{**OLD_TRUNK, "horizon": 5},
                                  obstacle_mode="soft", obstacle_margin=0.0,
                                  obstacle_offset=False),
                   "assm_gym/Trunk-PacmanObstacles-v0", None),
    }
    for key, (mpc, env_id, task) in cases.items():
        u = _inputs(mpc, env_id, len(ref[key]), task)
        # the trunk's shipped models were relearned on the trunk with its volume barrier
        # (the barrier never acts at the probing's tensions: the same data to rounding), so
        # its inputs agree to 1e-7 mN of 800 (measured 8.7e-9); the pendulum's are the same
        atol = 1e-7 if key in ("fig8", "pacobs") else 1e-9
        np.testing.assert_allclose(u, ref[key], rtol=0, atol=atol, err_msg=key)


def test_settings_group_and_flat_names():
    s = MPCSettings().replace(horizon=7, Ru=1e-4, first_iters=3, obstacle_mode="soft")
    assert (s.cost.horizon, s.cost.Ru, s.scp.first_iters, s.obstacles.obstacle_mode) == (7, 1e-4, 3, "soft")
    assert s.flat()["horizon"] == 7 and MPCSettings().cost.horizon == 2
    with pytest.raises(TypeError, match="unknown MPC setting 'horizn'"):
        MPCSettings().replace(horizn=3)
    with pytest.raises(TypeError, match="PlanningModel"):
        MPC(object())
    with pytest.raises(ValueError, match="obstacle_mode"):
        MPC(SSMPlanningModel(load_pretrained("double_pendulum", "zeroth")), obstacle_mode="x")
    # the table: the obstacles family falls back to free where a robot has no such row
    assert closed_loop("short_arm", "obstacles") is closed_loop("short_arm", "free")
    assert closed_loop("trunk", "obstacles").settings.cost.horizon == 5
    # families follow from the task: obstacles, else a subset of scored axes, else free
    assert task_family(Figure8()) == "planar" and closed_loop("trunk", "planar").recipe == "trunk_5d"
    assert task_family(make_task("pacman_obstacles", 0)) == "obstacles"
    assert task_family(make_task("trunk_random", 0)) == "free"
    assert closed_loop("long_arm", "planar") is closed_loop("long_arm", "free")
    with pytest.raises(ValueError, match="known"):
        closed_loop("octopus")


RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results"
SWEEPS = sorted(RESULTS.glob("mpc_sweep_*_summary.csv"))
SWEPT = ("horizon", "Ru", "input_cost", "obstacle_margin", "tip_offset")


def _swept_value(got, text: str):
    """A summary CSV's text as the type of the row's setting (bools are written True/False)."""
    if isinstance(got, bool):
        assert text in ("True", "False"), text
        return text == "True"
    return type(got)(text)


def test_every_model_has_its_own_row_and_none_borrows_another():
    """Every tuned row gives each MPC model of its robot settings of its own; a model the
    row lacks, or an unknown one, raises instead of falling back to the aSSM's."""
    for (robot, family, preset), row in TABLE.items():
        want = {"adiabatic", "first", "zeroth", "koopman"} | ({"tpwl"} if robot == "trunk"
                                                             else set())
        assert set(row) == want, (robot, family, preset)
        assert len({c.recipe for c in row.values()}) == 1   # one learned aSSM per row
        assert {c.interpolation for c in row.values()} <= {"qpr", "midw"}   # each variant its own
        for model, c in row.items():
            assert closed_loop(robot, family, preset, model) is c
    with pytest.raises(KeyError, match="tpwl model on short_arm"):
        closed_loop("short_arm", "free", "tuned", model="tpwl")
    with pytest.raises(ValueError, match="model must be one of"):
        closed_loop("trunk", model="assm-mpc")
    # the paper's Koopman Ru on the arms is the Koopman row's, not the aSSM's
    assert closed_loop("short_arm", preset="paper", model="koopman").settings.cost.Ru == 1.5
    assert closed_loop("short_arm", preset="paper").settings.cost.Ru == 0.8


@pytest.mark.parametrize("path", SWEEPS, ids=[p.stem for p in SWEEPS])
def test_tuned_rows_are_the_recorded_sweeps_choices(path):
    """Each model's tuned row holds the setting its committed sweep chose
    (benchmarks/mpc_sweep.py: the ``chosen`` record of ..._summary.csv)."""
    robot, family = path.stem[len("mpc_sweep_"):-len("_summary")].rsplit("_", 1)
    with open(path) as f:
        chosen = [r for r in csv.DictReader(f) if r["chosen"] == "True"]
    assert chosen
    for r in chosen:
        if family == "above":          # a check family: no row of its own
            continue
        flat = closed_loop(robot, family, "tuned", r["model"]).settings.flat()
        for key in SWEPT:
            if key in r:
                got = flat[key]
                assert got == _swept_value(got, r[key]), (robot, family, r["model"], key)


def test_pretrained_mpc_takes_the_variants_own_row(monkeypatch):
    """pretrained_mpc (the aSSM entries' factory) reads its variant's row (a marked row here)."""
    key = ("double_pendulum", "free", "tuned")
    row = dict(TABLE[key])
    row["first"] = ClosedLoop(row["first"].recipe, row["first"].interpolation,
                              row["first"].settings.replace(horizon=3, Ru=0.123))
    monkeypatch.setitem(TABLE, key, row)
    first = pretrained_mpc(robot="double_pendulum", variant="first").settings.cost
    adiabatic = pretrained_mpc(robot="double_pendulum").settings.cost
    assert (first.horizon, first.Ru) == (3, 0.123)
    assert (adiabatic.horizon, adiabatic.Ru) != (3, 0.123)


def test_every_ssm_variant_is_a_planning_model():
    for v in ("adiabatic", "first", "zeroth"):
        mpc = ASSMMPC(load_pretrained("trunk_5d", v, "midw"))
        assert mpc.name == {"adiabatic": "assm-mpc"}.get(v, f"assm-mpc-{v}")
        assert mpc.model.n_w == 3 and mpc.model.n_u == 8 and not mpc.privileged


def test_a_failed_qp_gives_a_bounded_input_and_is_counted(pendulum, monkeypatch):
    mpc = MPC(SSMPlanningModel(pendulum), closed_loop("double_pendulum").settings)
    calls = {"n": 0}
    real = DirectQP.solve

    def flaky(self, q):
        calls["n"] += 1
        if calls["n"] % 3 == 0:
            raise ValueError("forced solver fault")
        if calls["n"] % 3 == 1:
            return None                                 # a solver that gave up
        return real(self, q)

    monkeypatch.setattr(DirectQP, "solve", flaky)
    r = run_episode(mpc, PENDULUM, seed=0, options={"task": PerlinBox(period=1.0)})
    assert r.metrics["solver_failures"] > 0
    assert r.metrics["solver_failures"] == mpc.stats["failed"]
    lo, hi = mpc.spec.u_low, mpc.spec.u_high
    assert np.all(np.isfinite(r.inputs)) and np.all(r.inputs >= lo) and np.all(r.inputs <= hi)


def test_a_plan_the_local_model_blows_up_along_is_replaced_not_failed(pendulum, monkeypatch):
    """A local model that diverges along the shifted plan (finite but absurd roll-out, as a
    polynomial model far from its data gives) plans from r0 held instead: no failed step."""
    mpc = MPC(SSMPlanningModel(pendulum), closed_loop("double_pendulum").settings)
    real = MPC._rollout
    monkeypatch.setattr(MPC, "_rollout", lambda self, loc, r0, U: 1e100 * real(self, loc, r0, U))
    r = run_episode(mpc, PENDULUM, seed=0, options={"task": PerlinBox(period=1.0)})
    assert r.metrics["solver_failures"] == 0 and not r.diverged
    lo, hi = mpc.spec.u_low, mpc.spec.u_high
    assert np.all(np.isfinite(r.inputs)) and np.all(r.inputs >= lo) and np.all(r.inputs <= hi)


def test_osqp_that_keeps_stalling_hands_the_episode_to_clarabel(pendulum, monkeypatch):
    """After STALL_SWITCH OSQP stalls in a row the episode's subproblems go to Clarabel
    alone (counted as fallbacks); the inputs are still solutions, not failures."""
    from controllers.mpc import qp
    mpc = MPC(SSMPlanningModel(pendulum), closed_loop("double_pendulum").settings)
    calls = {"osqp": 0}

    def stalled(self, *args):
        calls["osqp"] += 1
        return None

    monkeypatch.setattr(DirectQP, "_osqp", stalled)
    r = run_episode(mpc, PENDULUM, seed=0, options={"task": PerlinBox(period=1.0)})
    assert calls["osqp"] == qp.STALL_SWITCH
    assert mpc._qp.fallbacks == r.metrics["qp_solves"] > qp.STALL_SWITCH
    assert r.metrics["solver_failures"] == 0


def test_the_direct_backend_can_solve_by_the_interior_point_alone(pendulum):
    """solver="Clarabel" (TPWL's rows) solves the same subproblems as OSQP: the same inputs
    to the solvers' tolerances, none counted as a fallback; other solvers, and options
    Clarabel would ignore, are refused before any episode."""
    s = closed_loop("double_pendulum").settings
    osqp = MPC(SSMPlanningModel(pendulum), s, solver_opts={"eps_abs": 1e-8, "eps_rel": 1e-8})
    clar = MPC(SSMPlanningModel(pendulum), s, solver="Clarabel")
    u_o, u_c = _inputs(osqp, PENDULUM, 40), _inputs(clar, PENDULUM, 40)
    span = clar.spec.u_high - clar.spec.u_low
    assert np.max(np.abs(u_c - u_o) / span) < 1e-5
    assert clar._qp.interior_only and clar._qp.fallbacks == 0 and clar._qp.solver is None
    with pytest.raises(ValueError, match="OSQP.*Clarabel"):
        MPC(SSMPlanningModel(pendulum), s, solver="GUROBI")
    with pytest.raises(ValueError, match="ignored"):
        MPC(SSMPlanningModel(pendulum), s, solver="Clarabel", solver_opts={"max_iter": 5})


def test_the_figure8_is_scored_and_planned_in_x_y():
    task = Figure8()
    assert task.scored_axes == (0, 1)
    from assm_gym.metrics import tracking_metrics
    t = np.linspace(0, task.duration, 101)
    g = task(t)
    lifted = g + np.array([0.0, 0.0, 7.0])           # 7 mm off in z only
    m = tracking_metrics(t, lifted, g, task, 2.0, 1.0)
    assert m["ise"] == 0.0 and m["tube_fraction"] == 1.0
    full = tracking_metrics(t, lifted, g, _Figure8AllAxes(), 2.0, 1.0)
    assert full["ise"] == pytest.approx(49.0 * task.duration)


@dataclass(frozen=True)
class _BowlCircle(Task):
    """A 30 mm circle on the trunk's bowl (sphere of radius 50 mm), one turn in 6 s [mm]."""

    name, robot, units = "bowl_circle", "trunk", "mm"
    duration: float = 4.0

    def _gamma(self, t):
        th = 2 * np.pi * t / 6.0
        x, y = 30.0 * np.cos(th), 30.0 * np.sin(th)
        return np.stack([x, y, 50.0 - np.sqrt(2500.0 - x ** 2 - y ** 2)], axis=-1)


def test_assm_beats_its_zeroth_order_on_the_bowl():
    """Off centre the aSSM's static map (input_cost "target") holds the tip where the zeroth
    order's origin model cannot (issue: item 6). Without the tip offset, which on the
    trunk's tuned rows cancels most of either model's static bias (docs/mpc.md, *The
    trunk's tip offset*), at the rows of before it: horizon 5, Ru 1e-5."""
    out = {}
    kw = dict(horizon=5, Ru=1e-5, input_cost="target", tip_offset=False)
    for v in ("adiabatic", "zeroth"):
        r = run_episode(pretrained_mpc(robot="trunk", variant=v, **kw), "assm_gym/Trunk-Random-v0",
                        seed=0, options={"task": _BowlCircle()})
        late = r.t >= 1.0
        out[v] = ise(r.t[late], r.tips[late], r.targets[late])
        assert not r.diverged and r.metrics["solver_failures"] == 0
    assert out["adiabatic"] < 0.7 * out["zeroth"]


def test_osqp_public_api_path_gives_the_same_inputs(monkeypatch):
    """The direct backend calls osqp 1.x's extension object where it has one; without it
    (another osqp) the public methods give the same inputs."""
    from controllers.mpc import qp
    fast = _inputs(pretrained_mpc("double_pendulum", "adiabatic", "qpr"), PENDULUM, 60)
    monkeypatch.setattr(qp, "_extension", lambda solver: None)
    public = _inputs(pretrained_mpc("double_pendulum", "adiabatic", "qpr"), PENDULUM, 60)
    np.testing.assert_allclose(public, fast, rtol=0, atol=1e-9)


class _BiasedLocal:
    """A local model whose tip output is shifted by a constant b (a chart and lift that
    miss the observed tip, as a reduced model does off its manifold)."""

    def __init__(self, loc, b):
        self.loc, self.b, self.u_s = loc, b, loc.u_s

    def rhs(self, r, u):
        return self.loc.rhs(r, u)

    def step(self, r, u, h):
        return self.loc.step(r, u, h)

    def linearise(self, r_ref, u_ref):
        lin = self.loc.linearise(r_ref, u_ref)
        lin.g = lin.g + self.b
        return lin


class _BiasedModel(SSMPlanningModel):
    def __init__(self, model, b):
        super().__init__(model)
        self.b = np.asarray(b, float)

    def localise(self, history, spec):
        loc, r0 = super().localise(history, spec)
        return _BiasedLocal(loc, self.b), r0


def test_tip_offset_removes_a_constant_tip_error_of_the_model(pendulum):
    """With ``tip_offset`` the cost sees z_model + (z_observed - z_model(r0)): a model whose
    tip is off by a constant tracks as the unbiased one; without it, it tracks the bias."""
    task = {"task": PerlinBox(period=10.0)}
    kw = dict(horizon=10, Qz=10.0, Ru=1e-2, input_cost="target")
    ise = {}
    for name, model, offset in (("plain", SSMPlanningModel(pendulum), True),
                                ("biased", _BiasedModel(pendulum, [0.15, -0.15]), True),
                                ("biased_no_offset", _BiasedModel(pendulum, [0.15, -0.15]), False)):
        r = run_episode(MPC(model, tip_offset=offset, **kw), PENDULUM, seed=0, options=task)
        ise[name] = r.metrics["ise"]
    # measured 0.0427, 0.0427 and 0.0635 rad^2 s
    assert ise["biased"] == pytest.approx(ise["plain"], rel=1e-6)
    assert ise["biased_no_offset"] > 1.3 * ise["plain"]


class _NoisyChart(SSMPlanningModel):
    """A chart whose r0 is off by a fresh random error every step (seeded): the estimate a
    reduced model gives from a delay vector off its manifold."""

    def __init__(self, model, scale, seed=0):
        super().__init__(model)
        self.scale, self.rng = scale, np.random.default_rng(seed)

    def localise(self, history, spec):
        loc, r0 = super().localise(history, spec)
        return loc, r0 + self.scale * self.rng.standard_normal(r0.shape)


@pytest.mark.parametrize("observer", ["ekf", "mhe"])
def test_an_observer_recovers_r0_from_the_tip_when_the_chart_is_noisy(pendulum, observer):
    """``observer`` "ekf" / "mhe" estimate r0 from the model and the observed tips, not
    the chart alone: with a chart off by 1 rad of noise per step the MPC tracks much
    better with either than with the chart, and as well as with the clean chart
    (measured: clean 0.040, noisy chart 0.50, EKF 0.039, MHE 0.040 rad^2 s)."""
    task = {"task": PerlinBox(period=10.0)}
    kw = dict(horizon=10, Qz=10.0, Ru=1e-2, input_cost="target")
    clean = run_episode(MPC(SSMPlanningModel(pendulum), **kw), PENDULUM, seed=0,
                        options=task).metrics["ise"]
    noisy = run_episode(MPC(_NoisyChart(pendulum, 1.0), **kw), PENDULUM, seed=0,
                        options=task).metrics["ise"]
    mpc = MPC(_NoisyChart(pendulum, 1.0), observer=observer, **kw)
    est = run_episode(mpc, PENDULUM, seed=0, options=task).metrics["ise"]
    assert noisy > 3 * clean
    assert est < 0.3 * noisy and est < 1.2 * clean
    assert mpc.stats.get("observer_restarts", 0) == 0


def test_an_unknown_observer_is_refused():
    model = SSMPlanningModel(load_pretrained("double_pendulum", "adiabatic", "qpr"))
    with pytest.raises(ValueError, match="observer must be one of"):
        MPC(model, observer="kalman")
    with pytest.raises(ValueError, match="observer_q"):
        MPC(model, observer="ekf", observer_q=0.0)


def test_an_infeasible_hard_obstacle_is_softened_and_the_tip_leaves_it():
    """docs/mpc.md: a subproblem whose hard obstacle rows are infeasible (the tip starts
    inside the sphere) is solved once more with the penalised slack and counted in
    ``obstacle_softened``; no subproblem fails, and the tip leaves the sphere for its
    surface, where the target (inside it) pulls it."""
    from assm_gym.tasks import Sphere, set_fields
    from baselines.koopman import load_koopman

    center, radius = (0.03, 0.0), 0.05            # the rest tip (0, 0) is 0.02 rad inside

    @dataclass(frozen=True)
    class HoldInside(Task):
        name, units, robot = "hold-inside", "rad", "double_pendulum"

        def __post_init__(self):
            set_fields(self, duration=2.0)

        def _gamma(self, t):
            return np.zeros(np.shape(t) + (2,))

        @property
        def obstacles(self):
            return (Sphere(center, radius),)

        @property
        def tube_radius(self):
            return 0.01

    settings = closed_loop("double_pendulum", "free", model="koopman").settings.replace(
        obstacles=True, obstacle_mode="hard")
    env = gym.make("assm_gym/DoublePendulum-Track-v0", task=HoldInside(), feedback_noise=0.0)
    r = run_episode(MPC(load_koopman("double_pendulum"), settings), env, seed=0)
    d = np.linalg.norm(r.tips - np.array(center), axis=1) - radius
    assert d[0] == pytest.approx(-0.02)
    assert r.metrics["obstacle_softened"] > 0 and r.metrics["solver_failures"] == 0
    assert np.all(d[10:] > -0.003) and np.all(np.abs(d[-20:]) < 1e-3)   # out within 0.1 s
