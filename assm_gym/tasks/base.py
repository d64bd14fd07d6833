"""The Task contract: a target trajectory Gamma(t), its duration, tube and obstacles."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class Sphere:
    """A spherical obstacle ||z - center|| >= radius, in workspace units."""

    center: tuple[float, ...]
    radius: float

    def signed_distance(self, z: np.ndarray) -> np.ndarray:
        """Distance from ``z`` (..., w) to the sphere's surface; negative inside."""
        return np.linalg.norm(np.asarray(z) - np.asarray(self.center), axis=-1) - self.radius


@dataclass(frozen=True)
class Task:
    """A seeded target trajectory in a robot's workspace (plain, picklable data).

    Subclasses implement :meth:`_gamma` on times already clipped to [0, duration].

    Attributes:
        duration: episode length [s].
        seed: seed of everything random in the task (Perlin signals, obstacles).
        randomized: whether an env draws a fresh seed for this task at every reset
            (the random-target variants used to train RL policies).
        tube_radius: radius of the operational tolerance tube, in workspace units
            (the paper's rule: 2% of the track length where it gives no number).
        obstacles: spherical constraints the tip must stay out of.
        scored_axes: the workspace coordinates the scores (and a controller's tracking
            cost) use, e.g. (0, 1) for a planar track; ``None``: all of them. The others
            are still logged and plotted.
    """

    seed: int = 0
    randomized: bool = field(default=False, kw_only=True)

    name = "task"
    robot = "robot"       # name of the robot this task is written for
    units = ""            # workspace units of Gamma
    scored_axes = None    # workspace axes the scores use (None: all)
    duration: float = field(init=False, default=0.0)

    # -- the contract -----------------------------------------------------------
    def __call__(self, t) -> np.ndarray:
        """Gamma(t): the target at time(s) ``t`` [s], shape ``(..., w)``.

        Times outside [0, duration] are clipped (the target holds its end points).
        """
        return self._gamma(np.clip(np.asarray(t, dtype=float), 0.0, self.duration))

    def _gamma(self, t: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    @property
    def obstacles(self) -> tuple[Sphere, ...]:
        return ()

    @property
    def tube_radius(self) -> float:
        return 0.02 * self.length

    def with_seed(self, seed: int) -> "Task":
        """The same task with another seed (a new random track for random tasks)."""
        return dataclasses.replace(self, seed=int(seed))

    # -- derived ------------------------------------------------------------------
    def samples(self, n: int = 20001) -> tuple[np.ndarray, np.ndarray]:
        """``n`` evenly spaced times over the episode and the targets there."""
        t = np.linspace(0.0, self.duration, n)
        return t, self(t)

    @cached_property
    def length(self) -> float:
        """Arc length of the track, in workspace units."""
        return self._measure_length()

    def _measure_length(self) -> float:
        _, g = self.samples()
        return float(np.sum(np.linalg.norm(np.diff(g, axis=0), axis=-1)))

    @property
    def mean_speed(self) -> float:
        """Mean target speed, in workspace units per second."""
        return self.length / self.duration
