"""The one table of closed-loop settings: (robot, task family, preset, model) -> MPC settings.

Every MPC entry of the leaderboard, every benchmark, :func:`controllers.pretrained_mpc` and
the baselines on the core (``koopman_mpc``, ``tpwl_mpc``) take their settings from
:data:`TABLE` through :func:`closed_loop`. Task families: "free" (no workspace
constraints) and "obstacles" (spherical obstacles), as the paper distinguishes them (a
0.02 s horizon without constraints, 0.05 s with), and "planar" (a task that scores only
some workspace axes, ``Task.scored_axes``; the figure-8). A robot without a row for a
family uses its "free" row. Models (:data:`MODELS`, the planning models' ``variant``
labels): the aSSM ("adiabatic") and its "first" and "zeroth" orders, "koopman" (the
Koopman MPC) and "tpwl" (trunk only); each has its own settings in a row, and a model a
row lacks raises (no model borrows another's settings). Presets:

- "paper": the paper's settings (its closed-loop sections: trunk Qz = I, Ru = 1e-3 I for
  every model; short arm horizon 0.1 s, Qz = 10 I, Ru = 0.8 I, Koopman 1.5 I; long arm
  horizon 0.1 s, Qz = 100 I, Ru = 0.5 I, Koopman 0.01 I);
- "tuned": chosen by the recorded sweep on the robots' random-target tasks
  (``python benchmarks/mpc_sweep.py``), never on the evaluation tracks: the same protocol,
  the same grid and the same training seeds for every model, each model its own best
  setting.

``recipe`` and ``interpolation`` name the shipped aSSM model of the robot
(``controllers.load_pretrained``), the one its aSSM rows were swept with.
"""
from __future__ import annotations

from dataclasses import dataclass

from .controller import MPCSettings

FAMILIES = ("free", "planar", "obstacles")
PRESETS = ("tuned", "paper")
MODELS = ("adiabatic", "first", "zeroth", "koopman", "tpwl")
#: TPWL's QP solver in every row: the interior point. OSQP stalls on its 28-D subproblems
#: and finishes the others to 1e-3 only, which its closed loop turned into 2.5x the ISE
#: under a 1e-9 change of the start state (docs/mpc.md, "Rounding"); a property of the
#: model's subproblems, not a tuned setting
TPWL_SOLVER = "Clarabel"


@dataclass(frozen=True)
class ClosedLoop:
    """One model's settings for a (robot, family, preset), with the robot's shipped aSSM."""

    recipe: str
    interpolation: str
    settings: MPCSettings


def _s(**flat) -> MPCSettings:
    return MPCSettings().replace(**flat)


def _row(recipe: str, interpolation: str, **by_model: MPCSettings) -> dict[str, ClosedLoop]:
    return {m: ClosedLoop(recipe, interpolation, s) for m, s in by_model.items()}


def _paper(recipe: str, interpolation: str, s: MPCSettings, koopman_Ru=None,
           tpwl: bool = False) -> dict[str, ClosedLoop]:
    """The paper's settings: the same for every aSSM variant (and TPWL, with the total
    input, as it has no static map); Koopman with G Gamma as the input-cost centre and
    the paper's own Ru where it has one."""
    koop = s.replace(input_cost="target", Ru=s.cost.Ru if koopman_Ru is None else koopman_Ru)
    extra = {"tpwl": s.replace(input_cost="total", solver=TPWL_SOLVER)} if tpwl else {}
    return _row(recipe, interpolation, adiabatic=s, first=s, zeroth=s, koopman=koop, **extra)


# the trunk's rows come from the sweeps per model on the barrier trunk: free first, then
# planar and obstacles from each model's free row (benchmarks/mpc_sweep.py's docstring)
_ASSM_FREE = _s(horizon=2, Qz=1.0, Ru=1e-6, input_cost="total", tip_offset=True)
_ZEROTH_FREE = _s(horizon=5, Qz=1.0, Ru=1e-6, input_cost="target", tip_offset=True)
_KOOPMAN_FREE = _s(horizon=5, Qz=1.0, Ru=1e-5, input_cost="target")
_TPWL_FREE = _s(horizon=2, Qz=1.0, Ru=1e-4, input_cost="total", tip_offset=True,
                solver=TPWL_SOLVER)

TABLE: dict[tuple[str, str, str], dict[str, ClosedLoop]] = {
    # benchmarks/results/mpc_sweep_double_pendulum_free_summary.csv: horizon 10 x Ru {1e-1 ..
    # 1e-6} x input cost {total, target} x tip offset {off, on}, seeds 101-105; median ISE
    # [m^2 s] (IQR / median, seeds that can be left out without changing the choice): aSSM
    # 0.0336 (0.48, 5/5), first 0.0355 (0.56, 5/5), zeroth 0.944 (0.03, 4/5), each without
    # the offset (with it 0.0345, 0.0366, 0.972), Koopman 8.7e-8 (5.1, 5/5). The
    # 2D SSM moves the tip along one mode shape within a horizon, so the learned static map
    # carries the rest ("target"); the linear model's best Ru is three decades lower
    ("double_pendulum", "free", "tuned"): _row(
        "double_pendulum", "qpr",
        adiabatic=_s(horizon=10, Qz=10.0, Ru=1e-2, input_cost="target"),
        first=_s(horizon=10, Qz=10.0, Ru=1e-2, input_cost="target"),
        zeroth=_s(horizon=10, Qz=10.0, Ru=1e-2, input_cost="target"),
        koopman=_s(horizon=10, Qz=10.0, Ru=1e-5, input_cost="target")),
    # the pendulum has no paper setting: the one row the earlier protocol chose for all models
    ("double_pendulum", "free", "paper"): _paper(
        "double_pendulum", "qpr", _s(horizon=10, Qz=10.0, Ru=1e-2, input_cost="target")),
    # benchmarks/results/mpc_sweep_trunk_free_summary.csv (the trunk with its volume
    # barrier): horizon {2, 5} x Ru {1e-3 .. 1e-8} x input cost {total, target} x tip offset
    # {off, on}, seeds 101-105; median ISE [mm^2 s] (IQR / median, seeds that can be left out
    # without changing the choice): aSSM 0.176 (0.21, 5/5), first 0.225 (0.48, 5/5), zeroth
    # 0.383 (0.52, 4/5), Koopman 4.31 (0.42, 5/5; the offset changes nothing: its state holds
    # the observed tip), TPWL 102 (0.94, 4/5). Without the tip offset (the sweep before):
    # aSSM 0.773, first 1.06, zeroth 1.36, TPWL 140
    ("trunk", "free", "tuned"): _row(
        "trunk_5d", "midw", adiabatic=_ASSM_FREE, first=_ASSM_FREE, zeroth=_ZEROTH_FREE,
        koopman=_KOOPMAN_FREE, tpwl=_TPWL_FREE),
    # benchmarks/results/mpc_sweep_trunk_planar_summary.csv: each model's free horizon and Ru,
    # the input cost and the tip offset chosen on planar training tracks (x-y scored, z = 0
    # below the bowl), seeds 101-105; median ISE [mm^2 s] (IQR / median, seeds that can be
    # left out): aSSM total, offset 0.0179 (0.45, 5/5; target 1.26x), first total, offset
    # 0.0192 (0.21; target 1.25x), zeroth target, offset 0.0162 (1.12), Koopman target 0.0295
    # (0.43, 5/5; total 3.3x), TPWL total, offset 93.0 (0.38, 1/5; without 1.03x): each
    # model's free row. Before the trunk's rows had the offset: aSSM 0.110, Koopman 0.029
    ("trunk", "planar", "tuned"): _row(
        "trunk_5d", "midw", adiabatic=_ASSM_FREE, first=_ASSM_FREE, zeroth=_ZEROTH_FREE,
        koopman=_KOOPMAN_FREE, tpwl=_TPWL_FREE),
    # each model's free row with the paper's 0.05 s horizon; the margin {0.1, 0.25, 0.5, 1} mm,
    # the input cost and the tip offset from
    # benchmarks/results/mpc_sweep_trunk_obstacles_summary.csv (the fewest seeds of 101-105
    # deeper than 0.05 mm into an obstacle, then the score). Only a 1 mm margin keeps every
    # aSSM variant's seeds out (0 of 5; 0.5 mm: 1-2 of 5 with the offset), at a median ISE of
    # 24.4 (aSSM), 24.0 (first), 24.3 (zeroth) mm^2 s, each with "target" and the offset
    # (without it: 27.9, 26.8, 28.3); Koopman violates on 4 of 5 seeds at every margin (1 mm,
    # total: 112); TPWL on none, its ISE the same at every margin to 2e-5 (5244 with the
    # offset, 5269 without)
    ("trunk", "obstacles", "tuned"): _row(
        "trunk_5d", "midw",
        adiabatic=_ASSM_FREE.replace(horizon=5, obstacle_margin=1.0, input_cost="target"),
        first=_ASSM_FREE.replace(horizon=5, obstacle_margin=1.0, input_cost="target"),
        zeroth=_ZEROTH_FREE.replace(obstacle_margin=1.0),
        koopman=_KOOPMAN_FREE.replace(obstacle_margin=1.0, input_cost="total"),
        tpwl=_TPWL_FREE.replace(horizon=5, obstacle_margin=0.25)),
    ("trunk", "free", "paper"): _paper("trunk_5d", "midw", _s(horizon=2, Qz=1.0, Ru=1e-3),
                                       tpwl=True),
    ("trunk", "obstacles", "paper"): _paper(
        "trunk_5d", "midw", _s(horizon=5, Qz=1.0, Ru=1e-3, obstacle_mode="soft"), tpwl=True),
    # benchmarks/results/mpc_sweep_short_arm_free_summary.csv (the aSSM and its first order
    # with their B from the static gains, control="static"): horizon {5, 10} x Ru {1e-3 ..
    # 1e-8} x input cost {total, target} x tip offset {off, on}, seeds 101-105; median ISE
    # [m^2 s] (IQR / median, seeds that can be left out without changing the choice): aSSM
    # 0.000442 (0.66, 4/5), first 0.00454 (0.23, 3/5), zeroth 0.000777 (0.09, 1/5), each with
    # the tip offset (without it: 0.000454, 0.00483, 0.0494), Koopman 0.00371 (0.45, 5/5)
    ("short_arm", "free", "tuned"): _row(
        "short_arm_4d", "qpr",
        adiabatic=_s(horizon=5, Qz=10.0, Ru=1e-7, input_cost="total", tip_offset=True),
        first=_s(horizon=10, Qz=10.0, Ru=1e-5, input_cost="target", tip_offset=True),
        zeroth=_s(horizon=10, Qz=10.0, Ru=1e-7, input_cost="target", tip_offset=True),
        koopman=_s(horizon=5, Qz=10.0, Ru=1e-5, input_cost="total")),
    ("short_arm", "free", "paper"): _paper("short_arm_4d", "qpr", _s(horizon=5, Qz=10.0, Ru=0.8),
                                           koopman_Ru=1.5),
    # benchmarks/results/mpc_sweep_long_arm_free_summary.csv (the models with their B from
    # the static gains, control="static"): horizon 5 (the paper's 0.1 s) x Ru {1e-2 .. 1e-8}
    # x input cost {total, target} x interpolation {qpr, midw} (aSSM, first order) x tip
    # offset {off, on}, seeds 101-105; median ISE [m^2 s] (IQR / median, seeds that can be
    # left out without changing the choice): aSSM 0.00312 with QPR and the tip offset (1.4,
    # 5/5; without it 0.273), first 0.00916 with QPR and the offset (0.44, 4/5; without it
    # 0.481), zeroth 9.97 without the offset (2.0, 3/5; with it 12.4), Koopman 0.0156 (2.3, 5/5)
    ("long_arm", "free", "tuned"): {
        "adiabatic": ClosedLoop("long_arm_4d", "qpr", _s(horizon=5, Qz=100.0, Ru=1e-4,
                                                         input_cost="total", tip_offset=True)),
        "first": ClosedLoop("long_arm_4d", "qpr", _s(horizon=5, Qz=100.0, Ru=1e-7,
                                                     input_cost="total", tip_offset=True)),
        **_row("long_arm_4d", "midw",
               zeroth=_s(horizon=5, Qz=100.0, Ru=1e-5, input_cost="target"),
               koopman=_s(horizon=5, Qz=100.0, Ru=1e-4, input_cost="target"))},
    ("long_arm", "free", "paper"): _paper("long_arm_4d", "qpr", _s(horizon=5, Qz=100.0, Ru=0.5),
                                          koopman_Ru=0.01),
}


def task_family(task) -> str:
    """ "obstacles" for a task with obstacles, else "planar" for a task that scores only some
    workspace axes, else "free"."""
    if tuple(task.obstacles):
        return "obstacles"
    return "free" if getattr(task, "scored_axes", None) is None else "planar"


def env_family(env_id: str) -> tuple[str, str]:
    """(robot name, task family) of a registered env id (with or without "assm_gym/")."""
    from assm_gym.envs.registry import ENVS
    from assm_gym.tasks import make_task
    key = env_id.split("/")[-1]
    if key not in ENVS:
        raise ValueError(f"unknown env id {env_id!r}; known: {sorted(ENVS)}")
    robot, task, _ = ENVS[key]
    return robot, task_family(make_task(task))


def closed_loop(robot: str, family: str = "free", preset: str = "tuned",
                model: str = "adiabatic") -> ClosedLoop:
    """The settings of ``model`` (one of :data:`MODELS`) for ``robot``; a robot without a
    row for ``family`` uses its "free" one. Raises ValueError for an unknown robot, family,
    preset or model, and KeyError for a model the row has no settings for (no model falls
    back to another's)."""
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {PRESETS}, got {preset!r}")
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    for key in ((robot, family, preset), (robot, "free", preset)):
        if key in TABLE:
            row = TABLE[key]
            if model not in row:
                raise KeyError(f"no {preset} settings for the {model} model on {robot} "
                               f"({key[1]} row); it has: {sorted(row)}")
            return row[model]
    robots = sorted({r for r, _, _ in TABLE})
    raise ValueError(f"no closed-loop settings for robot {robot!r}; known: {robots}")
