"""The Task contract: a target trajectory Gamma(t), its duration, tube and obstacles.

A new task is a frozen dataclass subclass of :class:`Task` that sets ``name``, ``robot``
and ``units``, a ``duration`` (a field, or set in ``__post_init__`` with
:func:`set_fields`) and implements ``_gamma(t)``; :func:`constant_speed_polyline` runs a
polyline at constant speed. docs/tasks.md, "Writing a task", walks through one.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np


def set_fields(task, **values) -> None:
    """Set fields of a frozen task, for its ``__post_init__`` (a duration derived from the
    other fields, precomputed tables): ``set_fields(self, duration=length / speed)``."""
    for k, v in values.items():
        object.__setattr__(task, k, v)


def arclengths(points: np.ndarray) -> np.ndarray:
    """Cumulative arc length at each vertex of the polyline ``points`` (n, w), 0 first."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=-1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def constant_speed_polyline(points: np.ndarray, t: np.ndarray, duration: float,
                            s: np.ndarray | None = None) -> np.ndarray:
    """The points at times ``t`` [s] along the polyline ``points`` (n, w) traversed at
    constant speed from its first to its last point over ``duration`` [s]; (..., w).
    ``s``: the polyline's :func:`arclengths`, if the task keeps them (a task evaluated at
    every control step should: they cost more than the interpolation; and its points in
    Fortran order, whose columns np.interp reads without a copy)."""
    s = arclengths(points) if s is None else s
    q = np.asarray(t) / duration * s[-1]
    return np.stack([np.interp(q, s, points[:, k]) for k in range(points.shape[1])], axis=-1)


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

    Subclasses implement :meth:`_gamma` on times already clipped to [0, duration] and set
    the class attributes ``name``, ``robot`` and ``units``.

    Class attributes:
        name: the task's name (the harness records it in ``EpisodeResult.task_name``).
        robot: the robot name (or a tuple of names) the task is written for; empty: any
            robot whose workspace has the task's units and dimension.
        units: the workspace units of Gamma (``"mm"``, ``"m"``, ``"rad"``); a robot with
            other units is refused (:meth:`check_robot`).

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
    robot = ()            # robot name(s) this task is written for; () any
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

    def check_robot(self, robot) -> None:
        """Refuse a robot this task is not written for, with ``ValueError``: a robot not
        named by ``robot``, workspace units other than ``units``, or a tip dimension other
        than Gamma's. ``robot`` needs ``name``, ``units`` and ``n_w``."""
        names = (self.robot,) if isinstance(self.robot, str) else tuple(self.robot)
        who = f"task {self.name!r} ({type(self).__name__})"
        if names and robot.name not in names:
            raise ValueError(f"{who} is written for {' or '.join(names)}, not {robot.name}")
        if self.units != robot.units:
            raise ValueError(f"{who} gives targets in {self.units or 'no declared units'!s}; "
                             f"{robot.name}'s workspace is in {robot.units}")
        w = np.shape(self(0.0))
        if w != (robot.n_w,):
            raise ValueError(f"{who} gives targets of shape {w}; {robot.name}'s tip has "
                             f"{robot.n_w} coordinates")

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
