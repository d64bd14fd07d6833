"""Physics: the Robot contract and the suite's robots.

``ROBOTS`` is the one table of robots: name -> ``"module:Class"`` (imported lazily,
so ``import assm_gym`` stays fast and a robot's heavy dependencies load only when it
is built).
"""
from __future__ import annotations

import importlib

from .base import Robot, SimulationDiverged
from .first_compile import note_first_compile

ROBOTS = {
    "double_pendulum": "assm_gym.robots.double_pendulum:DoublePendulum",
    "trunk": "assm_gym.robots.trunk:Trunk",
    "short_arm": "assm_gym.robots.arm:ShortArm",
    "long_arm": "assm_gym.robots.arm:LongArm",
}
#: the module of each robot's own numba kernels (the first build on an install compiles them)
KERNELS = {"trunk": "assm_gym.robots.trunk.fem", "short_arm": "assm_gym.robots.arm.kernels",
           "long_arm": "assm_gym.robots.arm.kernels"}


def make_robot(name: str, **kwargs) -> Robot:
    """Build the robot ``name`` of :data:`ROBOTS` with its keyword arguments."""
    try:
        module, cls = ROBOTS[name].split(":")
    except KeyError:
        raise KeyError(f"unknown robot {name!r}; valid robots: {sorted(ROBOTS)}") from None
    robot_class = getattr(importlib.import_module(module), cls)
    if name in KERNELS:
        note_first_compile(name, importlib.import_module(KERNELS[name]))
    return robot_class(**kwargs)


__all__ = ["ROBOTS", "Robot", "SimulationDiverged", "make_robot"]
