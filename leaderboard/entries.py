"""The table of leaderboard entries, the paper's feedback noise per env, ``--quick`` and
the generalisation grid.

An :class:`Entry` is one competitor: a name, a factory ``factory(env_id) -> Controller``
(called inside the worker, so the controller itself need not pickle), the env ids it
runs on, whether it reads the simulator, its training budget and a family label.
Adding a built-in competitor is one line in :data:`ENTRIES`; your own controller, agent
or model joins from outside the package (:mod:`leaderboard.external`, docs/leaderboard.md).

The generalisation grid runs every entry on its robots' random-target envs
(``*-Random-v0``, :data:`RANDOM_ENVS`) over :data:`GENERALISATION_SEEDS`: an entry runs
on a robot's random env where it runs on a track of that robot of the same task family
(:func:`controllers.mpc.env_family`; so the 4D aSSM, a planar-only entry, does not run
on the trunk's 3-D random tracks).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Callable

from assm_gym.envs.registry import ENVS
from baselines.koopman import MODELS as KOOPMAN_MODELS
from baselines.koopman import koopman_lqr, koopman_mpc
from baselines.tpwl import MODELS as TPWL_MODELS
from baselines.tpwl import tpwl_mpc
from controllers import Controller, QuasiStaticPD, ZeroInput, pretrained_mpc
from controllers.mpc import closed_loop, env_family
from controllers.ssm.pretrained import pretrained_path

PENDULUM = ("assm_gym/DoublePendulum-Track-v0",)
ARMS = ("assm_gym/ShortArm-Trifolium-v0", "assm_gym/LongArm-Spiral-v0")
TRUNK = ("assm_gym/Trunk-Figure8-v0", "assm_gym/Trunk-SphericalRandom-v0",
         "assm_gym/Trunk-SphericalRandomFast-v0", "assm_gym/Trunk-Pacman-v0",
         "assm_gym/Trunk-PacmanObstacles-v0")
TRACKS = PENDULUM + ARMS + TRUNK

# the references of the relative ISE: the aSSM (the paper's convention) and zero input
REFERENCE = "assm-mpc"
ZERO = "zero-input"

# env id -> the paper's feedback-noise bound [workspace units]; the env widens the tube
# by the bound (short arm: 1 cm, tube 15 -> 16 cm; long arm: 10 mm, tube 17.5 -> 18.5 cm;
# the paper ran no noise on the trunk or the pendulum)
NOISE: dict[str, float] = {"assm_gym/ShortArm-Trifolium-v0": 0.01,
                           "assm_gym/LongArm-Spiral-v0": 0.01}


@dataclass(frozen=True)
class Entry:
    """One competitor of the leaderboard.

    Attributes:
        name: the row label (``controller`` column).
        factory: ``factory(env_id) -> Controller``, a fresh controller per episode.
        envs: the env ids it runs on.
        privileged: whether it reads the simulator (marked in the tables).
        budget: its training budget in words (``None``: nothing trained), or a function
            of the env id (an agent trained per robot).
        family: a group label (``"aSSM"``, ``"baseline"``, ``"linear"``, ``"RL"``).
        models: ``models(env_id) -> paths`` of the files it loads, hashed into the cache
            key; ``None`` hashes every shipped model file.
        quick: whether ``--quick`` runs it (False for an entry too slow for minutes).
        source: for an external entry (:mod:`leaderboard.external`), a hash of what decides
            its results (its source files or package version, its settings, its model
            files), part of the cache key; "" for the built-in entries, whose code the
            code version covers.
        origin: where an external entry comes from (import path, zip or model file).
        kind: "" (built-in), "entry", "entry-point", "python", "agent" or "model".
    """

    name: str
    factory: Callable[[str], Controller]
    envs: tuple[str, ...]
    privileged: bool = False
    budget: str | Callable[[str], str] | None = None
    family: str = "baseline"
    models: Callable[[str], list[Path]] | None = None
    quick: bool = True
    source: str = ""
    origin: str = ""
    kind: str = ""

    def runs_on(self, env_id: str) -> bool:
        """Whether the entry runs on ``env_id``: one of its tracks or one of its robots'
        random-target envs (:func:`generalisation_envs`)."""
        return env_id in self.envs or env_id in generalisation_envs([self])

    def budget_for(self, env_id: str) -> str:
        """The training budget in words for ``env_id`` ("" if nothing was trained)."""
        b = self.budget(env_id) if callable(self.budget) else self.budget
        return b or ""


_PROBING = "probing preset (<= 15 min, 2 cores)"  # controllers/ssm/probing.py PRESETS


def _row(env_id: str):
    """The closed-loop table's row for an env: (robot, family, ClosedLoop)."""
    robot, family = env_family(env_id)
    return robot, family, closed_loop(robot, family)


def _assm_mpc(variant: str, recipe: str | None = None, preset: str = "tuned"):
    """Factory of the aSSM MPC entry of one model variant, settings from the table."""
    def factory(env_id: str) -> Controller:
        robot, family, _ = _row(env_id)
        name = {"adiabatic": "assm-mpc"}.get(variant, f"assm-mpc-{variant}")
        name += "-4d" if recipe == "trunk_4d" else ""
        name += "-paper" if preset == "paper" else ""
        return pretrained_mpc(recipe, variant, robot=robot, family=family, preset=preset,
                              name=name)

    def files(env_id: str) -> list[Path]:
        robot, family = env_family(env_id)
        row = closed_loop(robot, family, preset, model=variant)   # the variant's own file
        return [pretrained_path(recipe or row.recipe, variant, row.interpolation)]
    return factory, files


def _rl(env_id: str) -> Controller:
    from baselines.rl import make_rl_controller   # stable-baselines3 and torch: the rl extra
    return make_rl_controller(env_id)


def _rl_budget(env_id: str) -> str:
    from baselines.rl import training_budget
    return training_budget(env_id)


def _rl_file(env_id: str) -> list[Path]:
    from baselines.rl.agents import agent_path
    return [agent_path(env_id)]


# agents trained under drawn robots (assm-train --randomize, docs/mismatch.md), beside the
# nominal ones: robot -> the shipped zip (its card beside it records the randomisation)
RANDOMIZED_AGENTS = {"short_arm": "short_arm_randomized.zip"}


def _rl_randomized_file(env_id: str) -> list[Path]:
    from baselines.rl.agents import AGENTS_DIR
    robot, _ = _family(env_id)
    return [AGENTS_DIR / RANDOMIZED_AGENTS[robot]]


def _rl_randomized(env_id: str) -> Controller:
    from baselines.rl import make_rl_controller
    return make_rl_controller(env_id, path=_rl_randomized_file(env_id)[0], name="sac-rl-randomized")


def _rl_randomized_budget(env_id: str) -> str:
    from baselines.rl import training_budget
    return training_budget(env_id, _rl_randomized_file(env_id)[0])


def _koopman_file(env_id: str) -> list[Path]:
    return [KOOPMAN_MODELS / f"{_row(env_id)[0]}_koopman.npz"]


def _assm_entry(name: str, variant: str, envs, recipe: str | None = None,
                preset: str = "tuned", quick: bool = True) -> Entry:
    factory, files = _assm_mpc(variant, recipe, preset)
    return Entry(name, factory, envs, budget=_PROBING, family="aSSM", models=files, quick=quick)


ENTRIES: dict[str, Entry] = {e.name: e for e in [
    Entry("zero-input", lambda env_id: ZeroInput(), TRACKS, models=lambda env_id: []),
    # needs cheap statics: the trunk's Newton static solve (seconds) rules it out there
    Entry("quasi-static-pd", lambda env_id: QuasiStaticPD(), PENDULUM + ARMS, privileged=True,
          models=lambda env_id: []),
    # the aSSM MPC and its first- and zeroth-order approximations on every track (each its
    # own row of controllers/mpc/settings.py; the 4D aSSM on the planar figure-8 with the
    # aSSM's), the paper's settings
    _assm_entry("assm-mpc", "adiabatic", TRACKS),
    _assm_entry("assm-mpc-first", "first", TRACKS, quick=False),
    _assm_entry("assm-mpc-zeroth", "zeroth", TRACKS),
    _assm_entry("assm-mpc-4d", "adiabatic", ("assm_gym/Trunk-Figure8-v0",), recipe="trunk_4d"),
    _assm_entry("assm-mpc-paper", "adiabatic", TRUNK + ARMS, preset="paper", quick=False),
    # the linear baselines (baselines/): Koopman static pregain by LQR and on the MPC core
    # with its own row of the table, TPWL (privileged: it reads the FE state) likewise
    Entry("koopman-lqr", lambda env_id: koopman_lqr(env_id), TRACKS, budget=_PROBING,
          family="linear", models=_koopman_file),
    Entry("koopman-mpc", lambda env_id: koopman_mpc(env_id, preset="tuned"), TRACKS,
          budget=_PROBING, family="linear", models=_koopman_file),
    # ~1 s a step with obstacles (a 379-point set on a stiff model): not in --quick
    Entry("tpwl", lambda env_id: tpwl_mpc(env_id, preset="tuned"), TRUNK, privileged=True,
          budget="5 Latin-hypercube FE runs", family="linear",
          models=lambda env_id: [TPWL_MODELS / "trunk_tpwl.npz"], quick=False),
    # SAC agents trained on each robot's random-target env (baselines/rl), one per robot
    Entry("sac-rl", _rl, TRACKS, budget=_rl_budget, family="RL", models=_rl_file),
    # the short arm's agent trained on drawn robots (issue 28), for the mismatch condition
    Entry("sac-rl-randomized", _rl_randomized, ("assm_gym/ShortArm-Trifolium-v0",),
          budget=_rl_randomized_budget, family="RL", models=_rl_randomized_file, quick=False),
]}

# ``--quick`` (README's ``make leaderboard``): every entry on these envs, full-length
# episodes, one seed, with and without the paper's noise where it has one
QUICK_ENVS = ("assm_gym/DoublePendulum-Track-v0", "assm_gym/ShortArm-Trifolium-v0",
              "assm_gym/LongArm-Spiral-v0", "assm_gym/Trunk-Figure8-v0",
              "assm_gym/Trunk-PacmanObstacles-v0")
QUICK_SEEDS = (0,)
FULL_SEEDS = (0, 1, 2, 3, 4)
# the generalisation grid's test seeds: disjoint from the MPC sweep's training tracks (task
# seeds 101, 102, ...; benchmarks/mpc_sweep.py) and the RL agents' held-out evaluation
# seeds (10**6 + i; baselines/rl/train.py)
GENERALISATION_SEEDS = tuple(range(200, 210))
# robot -> its random-target env (the registry's ``*-Random-v0`` ids), a new track per seed
RANDOM_ENVS: dict[str, str] = {robot: f"assm_gym/{key}" for key, (robot, _, _) in ENVS.items()
                               if key.endswith("-Random-v0")}


@lru_cache(maxsize=None)
def _family(env_id: str) -> tuple[str, str]:
    return env_family(env_id)


def generalisation_envs(entries=None) -> list[str]:
    """The random-target envs the ``entries`` (default: all) run on, in table order: a
    robot's ``*-Random-v0`` where the entry runs on a track of that robot and of the
    same task family."""
    out: dict[str, None] = {}
    for entry in (entries or ENTRIES.values()):
        own = {_family(e) for e in entry.envs}
        out.update(dict.fromkeys(e for e in RANDOM_ENVS.values() if _family(e) in own))
    return list(out)


def robots_of(entry: Entry) -> list[str]:
    """The robots an entry runs on (those of its tracks), in table order."""
    return list(dict.fromkeys(_family(e)[0] for e in entry.envs))


def make_controller(name: str, env_id: str) -> Controller:
    """A fresh controller of entry ``name`` for ``env_id``; raises listing the valid names."""
    try:
        entry = ENTRIES[name]
    except KeyError:
        raise KeyError(f"unknown controller {name!r}; valid: {sorted(ENTRIES)}") from None
    return entry.factory(env_id)


def default_envs(entries=None) -> list[str]:
    """Every env id some entry runs on, in table order."""
    seen: dict[str, None] = {}
    for entry in (entries or ENTRIES.values()):
        seen.update(dict.fromkeys(entry.envs))
    return list(seen)
