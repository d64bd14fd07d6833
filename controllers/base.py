"""The common policy interface: every method of the suite is a :class:`Controller`."""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from assm_gym.tasks import Task


@dataclass(frozen=True)
class EpisodeSpec:
    """What a controller is told at reset: the episode's task and the robot's facts.

    Attributes:
        task: the whole target (Gamma(t), duration, obstacles, tube), plain data.
        robot_name: e.g. ``"trunk"``.
        dt: control period [s].
        n_u, input_units: the number of inputs and their units.
        u_low, u_high: the robot's exact input set, the box [u_low, u_high] (n_u,): an
            input inside it is applied as given, one outside is clipped to it (and the
            harness logs the clipped one).
        n_w, units: the workspace (tip) dimension and units.
        preview: observation layout: offsets (control steps) of the previewed targets.
        tube_radius: the (noise-widened) operational tolerance tube, workspace units.
        feedback_noise: bound of the observation noise, workspace units.
        robot: the simulator itself, given only to controllers with ``privileged``
            set (the TPWL baseline reads the full FE state); ``None`` otherwise.
    """

    task: Task
    robot_name: str
    dt: float
    n_u: int
    u_low: np.ndarray
    u_high: np.ndarray
    input_units: str
    n_w: int
    units: str
    preview: tuple[int, ...]
    tube_radius: float
    feedback_noise: float
    robot: Any = field(default=None, repr=False)

    @classmethod
    def from_env(cls, env, privileged: bool) -> "EpisodeSpec":
        """The spec of the current episode of a (possibly wrapped) TrackingEnv."""
        e = env.unwrapped
        r = e.robot
        return cls(task=e.task, robot_name=r.name, dt=r.dt, n_u=r.n_u, u_low=r.u_low.copy(),
                   u_high=r.u_high.copy(), input_units=r.input_units, n_w=r.n_w, units=r.units,
                   preview=e.preview, tube_radius=e.tube_radius, feedback_noise=e.feedback_noise,
                   robot=r if privileged else None)

    def split(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Observation -> (observed tip (w,), current target (w,), preview (len(preview), w))."""
        w = self.n_w
        obs = np.asarray(obs, dtype=float)
        return obs[:w], obs[w:2 * w], obs[2 * w:].reshape(len(self.preview), w)


class Controller(ABC):
    """A policy for the tracking envs.

    ``reset(spec)`` starts an episode; ``act(obs, info)`` returns the input in the
    robot's physical units. ``privileged`` controllers receive the simulator in
    ``spec.robot`` (and the leaderboard marks them). ``robots`` names the robots it
    supports (``None``: any); the harness refuses an env of another robot at once.
    """

    name: str = "controller"
    privileged: bool = False
    robots: tuple[str, ...] | None = None

    def reset(self, spec: EpisodeSpec) -> None:
        self.spec = spec

    @abstractmethod
    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        """The input for the next control period, shape ``(n_u,)``."""

    def diagnostics(self) -> dict:
        """Counts of the episode so far (e.g. the MPC's solver failures), which the harness
        adds to the episode's metrics; none by default."""
        return {}


class ZeroInput(Controller):
    """Open-loop zero input: the robot stays at rest. The floor every method must beat."""

    name = "zero-input"

    def act(self, obs, info):
        return np.clip(np.zeros(self.spec.n_u), self.spec.u_low, self.spec.u_high)
