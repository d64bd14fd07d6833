"""The table of leaderboard entries: controller name -> (factory, env ids it runs on).

A factory takes the env id and returns a fresh Controller (built inside the worker
process, so entries need not pickle). :data:`REFERENCE` names, per env, the controller
whose ISE is the denominator of the relative ISE.
"""
from __future__ import annotations

from typing import Callable

from controllers import Controller, QuasiStaticPD, ZeroInput, pretrained_mpc

PENDULUM = ("assm_gym/DoublePendulum-Track-v0",)
ARMS = ("assm_gym/ShortArm-Trifolium-v0", "assm_gym/LongArm-Spiral-v0")
TRUNK = ("assm_gym/Trunk-Figure8-v0", "assm_gym/Trunk-SphericalRandom-v0",
         "assm_gym/Trunk-SphericalRandomFast-v0", "assm_gym/Trunk-Pacman-v0",
         "assm_gym/Trunk-PacmanObstacles-v0")

# env id -> (shipped model recipe, variant, interpolation, settings over the robot's
# PRESETS) of the aSSM MPC entries: the envs it was checked on in closed loop
_RECIPE = {"assm_gym/DoublePendulum-Track-v0": ("double_pendulum", "adiabatic", "qpr", {}),
           "assm_gym/Trunk-Figure8-v0": ("trunk_5d", "adiabatic", "midw", {}),
           # the paper's 0.05 s horizon with obstacles
           "assm_gym/Trunk-PacmanObstacles-v0": ("trunk_5d", "adiabatic", "midw", {"horizon": 5}),
           "assm_gym/ShortArm-Trifolium-v0": ("short_arm_4d", "adiabatic", "qpr", {})}


def _assm_mpc(env_id: str, variant: str | None = None) -> Controller:
    recipe, default, interpolation, settings = _RECIPE[env_id]
    return pretrained_mpc(recipe, variant or default, interpolation, **settings)


ENTRIES: dict[str, tuple[Callable[[str], Controller], tuple[str, ...]]] = {
    "zero-input": (lambda env_id: ZeroInput(), PENDULUM + ARMS + TRUNK),
    # needs cheap statics: the trunk's Newton static solve (seconds) rules it out there
    "quasi-static-pd": (lambda env_id: QuasiStaticPD(), PENDULUM + ARMS),
    # the aSSM MPC (controllers/assm_mpc.py, settings in its PRESETS) and its zeroth-order
    # approximation; checked in closed loop on these envs only
    "assm-mpc": (lambda env_id: _assm_mpc(env_id), tuple(_RECIPE)),
    "assm-mpc-zeroth": (lambda env_id: _assm_mpc(env_id, "zeroth"),
                        PENDULUM + ("assm_gym/Trunk-Figure8-v0", "assm_gym/Trunk-PacmanObstacles-v0")),
}

REFERENCE: dict[str, str] = {**{e: "quasi-static-pd" for e in PENDULUM + ARMS},
                             **{e: "zero-input" for e in TRUNK}}


def make_controller(name: str, env_id: str) -> Controller:
    """A fresh controller ``name`` for ``env_id``; raises listing the valid names."""
    try:
        factory, _ = ENTRIES[name]
    except KeyError:
        raise KeyError(f"unknown controller {name!r}; valid: {sorted(ENTRIES)}") from None
    return factory(env_id)


def default_envs() -> list[str]:
    """Every env id some entry runs on, in table order."""
    seen: dict[str, None] = {}
    for _, envs in ENTRIES.values():
        seen.update(dict.fromkeys(envs))
    return list(seen)
