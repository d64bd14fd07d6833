"""The one table of closed-loop settings: (robot, task family, preset) -> model and MPC settings.

Every MPC entry of the leaderboard, every benchmark and :func:`controllers.pretrained_mpc`
take their settings from :data:`TABLE` through :func:`closed_loop`. Task families:
"free" (no workspace constraints) and "obstacles" (spherical obstacles), as the paper
distinguishes them (a 0.02 s horizon without constraints, 0.05 s with), and "planar" (a
task that scores only some workspace axes, ``Task.scored_axes``; the figure-8). A robot
without a row for a family uses its "free" row. Presets:

- "paper": the paper's settings (its closed-loop sections: trunk Qz = I, Ru = 1e-3 I; short arm horizon
  0.1 s, Qz = 10 I, Ru = 0.8 I; long arm horizon 0.1 s, Qz = 100 I, Ru = 0.5 I);
- "tuned": chosen by the recorded sweep on the robots' random-target tasks
  (``python benchmarks/mpc_sweep.py``), never on the evaluation tracks; the same
  protocol and the same settings for every model variant of a robot.

``recipe`` and ``interpolation`` name the shipped aSSM model the row is for
(``controllers.load_pretrained``); a baseline on the MPC core takes the row's
:class:`~controllers.mpc.controller.MPCSettings` (its horizon and weights) unchanged.
"""
from __future__ import annotations

from dataclasses import dataclass

from .controller import MPCSettings

FAMILIES = ("free", "planar", "obstacles")
PRESETS = ("tuned", "paper")


@dataclass(frozen=True)
class ClosedLoop:
    """One row: the shipped aSSM model and the MPC settings for a (robot, family, preset)."""

    recipe: str
    interpolation: str
    settings: MPCSettings


def _s(**flat) -> MPCSettings:
    return MPCSettings().replace(**flat)


TABLE: dict[tuple[str, str, str], ClosedLoop] = {
    # the pendulum (no paper setting; "paper" repeats "tuned"): its 2D SSM moves the tip along
    # one mode shape within a horizon, so the learned static map carries the rest
    # (input_cost="target"); benchmarks/results/mpc_sweep_double_pendulum_free.csv: horizon
    # {5, 10} x Ru {1e-1, 1e-2, 1e-3} x input cost (score 1.00; total 9.33 at the same point)
    ("double_pendulum", "free", "tuned"): ClosedLoop(
        "double_pendulum", "qpr", _s(horizon=10, Qz=10.0, Ru=1e-2, input_cost="target")),
    ("double_pendulum", "free", "paper"): ClosedLoop(
        "double_pendulum", "qpr", _s(horizon=10, Qz=10.0, Ru=1e-2, input_cost="target")),
    # benchmarks/results/mpc_sweep_trunk_free.csv: the best setting of horizon {2, 5} x
    # Ru {1e-3 .. 1e-6} x input cost {total, target} (score 1.00; the paper's total cost
    # 1.57 at the same horizon and Ru): Ru penalises the deviation from the model's own
    # static input at each target (docs/mpc.md, "The static-height bias")
    ("trunk", "free", "tuned"): ClosedLoop(
        "trunk_5d", "midw", _s(horizon=5, Qz=1.0, Ru=1e-5, input_cost="target")),
    # benchmarks/results/mpc_sweep_trunk_planar.csv: the free row's horizon and Ru, the input
    # cost chosen on planar training tracks (x-y scored, z = 0 below the bowl): total 1.00,
    # target 1.17
    ("trunk", "planar", "tuned"): ClosedLoop(
        "trunk_5d", "midw", _s(horizon=5, Qz=1.0, Ru=1e-5, input_cost="total")),
    # the free row with the paper's 0.05 s horizon; the margin and the input cost from
    # benchmarks/results/mpc_sweep_trunk_obstacles.csv (the fewest runs deeper than 0.05 mm,
    # then the score: target 1.47, total 1.81 at 0.5 mm)
    ("trunk", "obstacles", "tuned"): ClosedLoop(
        "trunk_5d", "midw", _s(horizon=5, Qz=1.0, Ru=1e-5, input_cost="target",
                               obstacle_margin=0.5)),
    ("trunk", "free", "paper"): ClosedLoop("trunk_5d", "midw", _s(horizon=2, Qz=1.0, Ru=1e-3)),
    ("trunk", "obstacles", "paper"): ClosedLoop(
        "trunk_5d", "midw", _s(horizon=5, Qz=1.0, Ru=1e-3, obstacle_mode="soft")),
    # horizon and Ru: benchmarks/results/mpc_sweep_short_arm_free.csv (horizon {5, 10} x
    # Ru {1e-4 .. 1e-7}, with the earlier quadratic-R model and no tip offset). The input
    # cost on the linear-R model with the tip offset (issue 19), training seeds 101, 102:
    # total 0.0028 / 0.0016 m^2 s, target 0.042 / 0.0094 (the learned static map, the
    # centre of "target", misses the simulator's statics by 74% median, up to 10x:
    # benchmarks/model_vs_koopman.py)
    ("short_arm", "free", "tuned"): ClosedLoop(
        "short_arm_4d", "qpr", _s(horizon=10, Qz=10.0, Ru=1e-5, input_cost="total",
                                  tip_offset=True)),
    ("short_arm", "free", "paper"): ClosedLoop("short_arm_4d", "qpr", _s(horizon=5, Qz=10.0, Ru=0.8)),
    # benchmarks/results/mpc_sweep_long_arm_free.csv (horizon 5; Ru 1e-5 .. 1e-7 x input cost:
    # total 1.001, target 1.008 at Ru 1e-5)
    # the tip offset (issue 19): the aSSM's tip at r0 missed the observed one by 0.12 m along
    # its closed loop (benchmarks/model_vs_koopman.py); training seeds 101-103: median ISE
    # 3.3 -> 0.48 m^2 s (benchmarks/random_targets.py)
    ("long_arm", "free", "tuned"): ClosedLoop(
        "long_arm_4d", "qpr", _s(horizon=5, Qz=100.0, Ru=1e-5, tip_offset=True)),
    ("long_arm", "free", "paper"): ClosedLoop("long_arm_4d", "qpr", _s(horizon=5, Qz=100.0, Ru=0.5)),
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


def closed_loop(robot: str, family: str = "free", preset: str = "tuned") -> ClosedLoop:
    """The row for ``robot``; a robot without an "obstacles" row uses its "free" one."""
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {PRESETS}, got {preset!r}")
    for key in ((robot, family, preset), (robot, "free", preset)):
        if key in TABLE:
            return TABLE[key]
    robots = sorted({r for r, _, _ in TABLE})
    raise KeyError(f"no closed-loop settings for robot {robot!r}; known: {robots}")
