"""The one table of environments: id -> (robot name, task name, default env kwargs).

Each row becomes ``assm_gym/<id>`` on ``import assm_gym``.
"""
from __future__ import annotations

ENVS: dict[str, tuple[str, str, dict]] = {
    "DoublePendulum-Track-v0": ("double_pendulum", "pendulum_track", {}),
    "DoublePendulum-Random-v0": ("double_pendulum", "pendulum_random", {}),
    "Trunk-Figure8-v0": ("trunk", "figure8", {}),
    "Trunk-SphericalRandom-v0": ("trunk", "spherical_random", {}),
    "Trunk-SphericalRandomFast-v0": ("trunk", "spherical_random_fast", {}),
    "Trunk-Pacman-v0": ("trunk", "pacman", {}),
    "Trunk-PacmanObstacles-v0": ("trunk", "pacman_obstacles", {}),
    "Trunk-Random-v0": ("trunk", "trunk_random", {}),
    "ShortArm-Trifolium-v0": ("short_arm", "trifolium", {}),
    "ShortArm-Random-v0": ("short_arm", "short_arm_random", {}),
    "LongArm-Spiral-v0": ("long_arm", "spiral", {}),
    "LongArm-Random-v0": ("long_arm", "long_arm_random", {}),
}
