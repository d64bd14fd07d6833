"""assm-gym: soft-robot trajectory-tracking tasks as Gymnasium envs.

``import assm_gym`` registers every id of :data:`assm_gym.envs.ENVS` as
``assm_gym/<id>``, e.g. ``gym.make("assm_gym/DoublePendulum-Track-v0")``.
"""
from __future__ import annotations

import gymnasium as gym

from .envs import ENVS, TrackingEnv

__version__ = "0.1.0"


def _register_all() -> None:
    for env_id, (robot, task, kwargs) in ENVS.items():
        full = f"assm_gym/{env_id}"
        if full not in gym.registry:
            gym.register(id=full, entry_point="assm_gym.envs.tracking:TrackingEnv",
                         kwargs={"robot": robot, "task": task, **kwargs})


_register_all()

ENV_IDS = tuple(f"assm_gym/{i}" for i in ENVS)

__all__ = ["ENVS", "ENV_IDS", "TrackingEnv", "__version__"]
