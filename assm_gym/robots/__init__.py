"""Physics: the Robot contract and the suite's robots.

``ROBOTS`` is the one table of robots: name -> ``"module:Class"`` (imported lazily,
so ``import assm_gym`` stays fast and a robot's heavy dependencies load only when it
is built).
"""
from __future__ import annotations

import importlib

from .base import Robot, SimulationDiverged

ROBOTS = {
    "double_pendulum": "assm_gym.robots.double_pendulum:DoublePendulum",
    "trunk": "assm_gym.robots.trunk:Trunk",
    "short_arm": "assm_gym.robots.arm:ShortArm",
    "long_arm": "assm_gym.robots.arm:LongArm",
}


def make_robot(name: str, **kwargs) -> Robot:
    """Build the robot ``name`` of :data:`ROBOTS` with its keyword arguments."""
    try:
        module, cls = ROBOTS[name].split(":")
    except KeyError:
        raise KeyError(f"unknown robot {name!r}; valid robots: {sorted(ROBOTS)}") from None
    return getattr(importlib.import_module(module), cls)(**kwargs)


__all__ = ["ROBOTS", "Robot", "SimulationDiverged", "make_robot"]
