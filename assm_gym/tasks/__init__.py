"""Target trajectories: the paper's tracks and the random-target variants.

``TASKS`` is the one table of named tasks: name -> factory ``(seed=0, **kw) -> Task``.
"""
from __future__ import annotations

from functools import partial

from .base import Sphere, Task
from .perlin import Perlin1D, UnitSignals
from .tracks import (Figure8, Pacman, PerlinBox, PerlinCap, SphericalRandom, Spiral,
                     Trifolium, pacman_obstacles)

TASKS = {
    "figure8": Figure8,
    "spherical_random": SphericalRandom,
    "spherical_random_fast": partial(SphericalRandom, speed=2 * 50.16),
    "pacman": Pacman,
    "pacman_obstacles": pacman_obstacles,
    "trifolium": Trifolium,
    "spiral": Spiral,
    "pendulum_random": partial(PerlinBox, randomized=True),
    "pendulum_track": PerlinBox,
    "trunk_random": partial(SphericalRandom, randomized=True),
    # caps within 1 cm of each arm's static workspace at the calibrated couple bound,
    # out to polar angles beyond the arm tracks' (benchmarks/arm_workspace.py, docs/arms.md)
    "short_arm_random": partial(PerlinCap, sphere_radius=0.995, max_polar=1.05, shrink=0.13,
                                speed=0.2, randomized=True),
    "long_arm_random": partial(PerlinCap, sphere_radius=2.995, max_polar=0.9, shrink=0.13,
                               speed=0.1, randomized=True),
}


def make_task(name: str, seed: int = 0, **kw) -> Task:
    """Build the task ``name`` of :data:`TASKS`; raises ``KeyError`` listing valid names."""
    try:
        factory = TASKS[name]
    except KeyError:
        raise KeyError(f"unknown task {name!r}; valid tasks: {sorted(TASKS)}") from None
    return factory(seed, **kw)


__all__ = ["TASKS", "make_task", "Task", "Sphere", "Perlin1D", "UnitSignals", "Figure8",
           "SphericalRandom", "Pacman", "pacman_obstacles", "Trifolium", "Spiral",
           "PerlinBox", "PerlinCap"]
