"""The one Gymnasium env of the suite: a robot tracking a task's target trajectory."""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from scipy.spatial import cKDTree

from ..robots import Robot, SimulationDiverged, make_robot
from ..robots.params import Randomizer
from ..tasks import Task, make_task

_OPTIONS = ("task", "robot_seed")


class TrackingEnv(gym.Env):
    """A robot (physics) whose tip must follow a task's target Gamma(t).

    Action: the robot's inputs in physical units (mN for the trunk, N m for the arms
    and the pendulum). The robot clips it to its input box ``[u_low, u_high]`` (the
    action space); what it applied is ``info["applied_input"]`` and the clipped
    components are counted in ``info["n_clipped"]``. A wrong shape or a non-finite
    action raises ``ValueError``.

    Observation (float32, length w (2 + len(preview))): the observed tip (w workspace
    values, with feedback noise if asked), the current target Gamma(t) (w), then the
    targets at ``t + k dt`` for each k in ``preview`` (w each). Nothing of the
    internal state.

    Reward (for RL only; scores come from the harness's logs): -(e / l)^2, e the true
    tip error, l the task's tube radius, minus 10 for each step inside an obstacle.

    The episode ends with ``truncated`` at the task's duration, or ``terminated``
    with ``info["diverged"] = True`` if the simulation blows up (the observation then
    repeats the last finite one).

    Args:
        robot: a robot name of ``assm_gym.robots.ROBOTS`` or a Robot instance.
        task: a task name of ``assm_gym.tasks.TASKS`` or a Task instance; a task with
            ``randomized=True`` is redrawn from the env's seed at every reset. A task
            written for another robot, in other units or of another dimension is refused
            with ``ValueError`` (:meth:`~assm_gym.tasks.Task.check_robot`).
        robot_kwargs, task_kwargs: keyword arguments of the robot and task factories.
        feedback_noise: bound of the bounded Gaussian noise added to the observed tip
            (workspace units; the paper's arm case is 0.01 m). Per-component standard
            deviation bound / 2, the noise vector's norm clipped to the bound. The
            tube radius is widened by the bound when it is on.
        preview: offsets, in control steps, of the future targets observed.
        render_mode: ``None`` or ``"rgb_array"``.
        randomize: the robot's physical parameters drawn per episode
            (:mod:`assm_gym.robots.params`): ``{name: spec}`` with a relative half-width
            of a uniform draw about the robot's own value (``{"E": 0.2}``: +-20%), a
            ``(low, high)`` pair in the parameter's unit, a distribution with ``rvs`` or a
            callable of an rng. Drawn at every reset from the reset seed (or
            ``options["robot_seed"]``, an int or a tuple of ints) through a stream of its
            own, so the same seed gives the same robot, and the same track and feedback
            noise as without ``randomize``; a reset without a seed draws the next robot of
            the last seed's stream. ``info["physical"]`` holds every parameter's value in
            the episode. ``None`` (default): the robot as built, untouched.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, robot: str | Robot, task: str | Task, *, robot_kwargs: dict | None = None,
                 task_kwargs: dict | None = None, feedback_noise: float = 0.0,
                 preview: tuple[int, ...] = (1, 2, 5, 10, 20), render_mode: str | None = None,
                 randomize: dict | None = None, **unknown) -> None:
        if unknown:
            raise TypeError(f"unknown TrackingEnv keyword(s) {sorted(unknown)}; valid: "
                            "robot, task, robot_kwargs, task_kwargs, feedback_noise, "
                            "preview, render_mode, randomize")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if not (math.isfinite(feedback_noise) and feedback_noise >= 0):
            raise ValueError(f"feedback_noise must be a finite bound >= 0, got {feedback_noise}")
        self.robot = robot if isinstance(robot, Robot) else make_robot(robot, **(robot_kwargs or {}))
        self.task_template = task if isinstance(task, Task) else make_task(task, **(task_kwargs or {}))
        self.task_template.check_robot(self.robot)
        self.randomizer = Randomizer(self.robot, randomize)
        self._robot_seed: tuple | None = None     # (seed,) of the last seeded reset
        self._n_unseeded = 0
        self._physical = self.robot.physical
        self.task = self.task_template
        self.feedback_noise = float(feedback_noise)
        if any(not float(k).is_integer() or k < 1 for k in preview):
            raise ValueError(f"preview offsets must be whole control steps >= 1, got {preview}")
        self.preview = tuple(int(k) for k in preview)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.robot.dt))}
        r, w = self.robot, self.robot.n_w
        self.action_space = gym.spaces.Box(r.u_low.astype(np.float32), r.u_high.astype(np.float32),
                                           dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (w * (2 + len(self.preview)),),
                                                dtype=np.float32)
        self._renderer = None
        self._k = 0
        self._tips: list[np.ndarray] = []
        self._obs = None                # None until the first reset
        self._tube_radius = self.task.tube_radius + self.feedback_noise

    # -- facts a controller may read ------------------------------------------------
    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self.robot.dt

    @property
    def n_steps(self) -> int:
        """Number of control steps of the current episode."""
        return int(math.ceil(self.task.duration / self.dt - 1e-9))

    @property
    def tube_radius(self) -> float:
        """The task's tube radius, widened by the feedback-noise bound."""
        return self._tube_radius

    # -- Gymnasium API -----------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - set(_OPTIONS)
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; valid: {list(_OPTIONS)}")
        task = options.get("task", self.task_template)
        if isinstance(task, str):
            task = make_task(task)
        if not isinstance(task, Task):
            raise TypeError(f"options['task'] must be a Task or a task name, got {type(task).__name__}")
        if task.randomized and not isinstance(options.get("task"), Task):
            # the id's task or one named: a new track per seed; a Task object runs as given
            task = task.with_seed(int(self.np_random.integers(2 ** 31)))
        task.check_robot(self.robot)
        if self.randomizer:
            self.robot.set_physical(self.randomizer.draw(self._next_robot_seed(seed, options)))
        self._physical = self.robot.physical      # drawn, or as set (robot.set_physical)
        self.task = task
        # the scored workspace axes (a planar track ignores z in its tube and reward)
        self._axes = slice(None) if task.scored_axes is None else list(task.scored_axes)
        self._track = cKDTree(task.samples()[1][:, self._axes])
        self._tube_radius = task.tube_radius + self.feedback_noise
        self.robot.reset()
        self._k = 0
        self._clipped_total = 0
        self._tips = [self.robot.tip()]
        self._obs = self._observe(self._tips[0])
        return self._obs.copy(), self._info(self._tips[0], None, 0, diverged=False)

    def step(self, action):
        if self._obs is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = np.asarray(action, dtype=float)
        if a.shape != (self.robot.n_u,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be {self.robot.n_u} finite values in "
                             f"{self.robot.input_units} (bounds {self.robot.u_low} .. "
                             f"{self.robot.u_high}), got {action!r}")
        applied = self.robot.check_input(a)[0]         # the robot's own clip, as step applies it
        try:
            n_clipped = self.robot.step(a)
        except SimulationDiverged:
            info = self._info(self._tips[-1], applied, 0, diverged=True)
            return self._obs.copy(), -1e3, True, False, info
        self._clipped_total += n_clipped
        self._k += 1
        tip = self.robot.tip()
        self._tips.append(tip)
        self._obs = self._observe(tip)
        info = self._info(tip, applied, n_clipped, diverged=False)
        err = np.linalg.norm((tip - info["target"])[self._axes])
        reward = -(err / self.tube_radius) ** 2 - (10.0 if info["violation"] else 0.0)
        return self._obs.copy(), float(reward), False, self._k >= self.n_steps, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._obs is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        if self._renderer is None:
            from .render import Renderer  # matplotlib loads only when frames are asked for
            self._renderer = Renderer(self.robot.n_w, self.robot.units)
        return self._renderer.draw(self.task, np.asarray(self._tips), self.robot.skeleton(),
                                   self.time, self.tube_radius)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- internals -------------------------------------------------------------------------
    def _next_robot_seed(self, seed, options: dict) -> tuple:
        """The seed of this episode's robot draw: ``options["robot_seed"]``, else the reset
        seed, else the last one's stream continued (from OS entropy if never seeded)."""
        if options.get("robot_seed") is not None:
            rs = options["robot_seed"]
            return tuple(int(s) for s in (rs if isinstance(rs, (tuple, list)) else (rs,)))
        if seed is not None:
            self._robot_seed, self._n_unseeded = (int(seed),), 0
            return self._robot_seed
        if self._robot_seed is None:
            self._robot_seed = (int(np.random.SeedSequence().entropy % 2 ** 63),)
            return self._robot_seed
        self._n_unseeded += 1
        return self._robot_seed + (self._n_unseeded,)

    @property
    def physical(self) -> dict:
        """The robot's physical parameters in the current episode (a copy)."""
        return dict(self._physical)

    @property
    def time(self) -> float:
        return self._k * self.dt

    def _noise(self) -> np.ndarray:
        w = self.robot.n_w
        if self.feedback_noise == 0.0:
            return np.zeros(w)
        n = self.np_random.normal(0.0, self.feedback_noise / 2, w)
        norm = np.linalg.norm(n)
        return n if norm <= self.feedback_noise else n * (self.feedback_noise / norm)

    def _observe(self, tip: np.ndarray) -> np.ndarray:
        t = self.time + self.dt * np.array((0,) + self.preview)
        return np.concatenate([tip + self._noise(), self.task(t).ravel()]).astype(np.float32)

    def _observable(self) -> np.ndarray:
        """The robot's measurement, its tip part replaced by the observed (noisy) tip.

        For the trunk and the arms it is the observed tip; for the double pendulum the
        full phase space, as the paper observes it.
        """
        y = self.robot.observable().astype(float)
        y[: self.robot.n_w] = self._obs[: self.robot.n_w]
        return y

    def _info(self, tip: np.ndarray, applied, n_clipped: int, diverged: bool) -> dict:
        target = self.task(self.time)
        track_distance = float(self._track.query(tip[self._axes])[0])
        dist = min((float(s.signed_distance(tip)) for s in self.task.obstacles), default=math.inf)
        return {
            "time": self.time,                       # [s]
            "target": target,                        # Gamma(t), workspace units
            "tip": tip.copy(),                       # true tip, workspace units
            "observed_tip": self._obs[: self.robot.n_w].astype(float),
            "observable": self._observable(),         # the robot's measurement (noisy tip)
            "track_distance": track_distance,        # to the nearest track point
            "in_tube": track_distance <= self.tube_radius,
            "obstacle_distance": dist,               # signed, negative inside
            "violation": dist < 0.0,
            "applied_input": applied,                # what the robot applied (None at reset)
            "n_clipped": n_clipped,                  # input components clipped this step
            "clipped_total": self._clipped_total,
            "diverged": diverged,
            "physical": dict(self._physical),        # the robot's parameters in the episode
        }
