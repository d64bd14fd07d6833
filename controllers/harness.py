"""The episode harness: run one (controller, env, seed) episode and score it."""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import NamedTuple

import gymnasium as gym
import numpy as np

from assm_gym import metrics
from assm_gym.envs.registry import ENVS
from assm_gym.tasks import Task

from .base import Controller, EpisodeSpec


class SolveTimes(NamedTuple):
    """Wall time of ``act()`` per control step [ms]."""

    median: float
    mean: float
    p95: float


@dataclass
class EpisodeResult:
    """The record of one episode (like ``scipy.integrate.solve_ivp``'s result).

    Attributes:
        controller, env_id, seed: what ran (``env_id``: the id or class of the env,
            whose task may have been replaced; ``task_name`` says which task ran).
        task_name: the name of the episode's task (``task.name``).
        task: the episode's task.
        t: sample times (n + 1,) [s], from 0.
        tips: true tips (n + 1, w).
        observables: what the controller saw (n + 1, n_obs), ``info["observable"]``: the
            observed tips on the trunk and the arms, the noisy phase space on the pendulum;
            its first w columns are the observed (noisy) tips, :attr:`observed`.
        targets: Gamma(t) (n + 1, w).
        inputs: the inputs the robot applied (n, n_u), physical units: the commanded
            ones after the robot's clip to its input box (``info["applied_input"]``).
        solve_s: wall time of each ``act()`` (n,) [s].
        n_clipped: input components the env clipped over the episode.
        diverged: whether the simulation blew up (the episode then ended early).
        metrics: every score of :func:`assm_gym.metrics.tracking_metrics` plus timings.
        physical: the robot's physical parameters in the episode (``info["physical"]``:
            the drawn ones with an env's ``randomize``), name -> value in its unit.
    """

    controller: str
    env_id: str
    task_name: str
    seed: int | None
    task: Task
    t: np.ndarray
    tips: np.ndarray
    observables: np.ndarray
    targets: np.ndarray
    inputs: np.ndarray
    solve_s: np.ndarray
    n_clipped: int
    diverged: bool
    privileged: bool
    metrics: dict = field(default_factory=dict)
    physical: dict = field(default_factory=dict)

    @property
    def observed(self) -> np.ndarray:
        """The observed (noisy) tips (n + 1, w): the tip part of :attr:`observables`."""
        return self.observables[:, :self.tips.shape[1]]

    @property
    def solve_ms(self) -> SolveTimes:
        s = metrics.timing_stats(self.solve_s)
        return SolveTimes(s["solve_ms_median"], s["solve_ms_mean"], s["solve_ms_p95"])


def _check_supported(controller: Controller, env: gym.Env | str) -> None:
    """Raise ``ValueError`` if ``controller.robots`` excludes the robot of ``env`` (an env,
    or a registered id: then before the env is built)."""
    robots = getattr(controller, "robots", None)
    if robots is None:
        return
    if isinstance(env, str):
        env_id = env
        robot = ENVS.get(env.split("/", 1)[-1], (None,))[0]
        if robot is None:  # not one of the suite's ids: gym.make says what is wrong
            return
    else:
        env_id = env.spec.id if env.spec is not None else type(env.unwrapped).__name__
        robot = env.unwrapped.robot.name
    if robot not in robots:
        raise ValueError(f"{type(controller).__name__} ({controller.name}) does not support the "
                         f"{robot} of {env_id}; it supports: {', '.join(robots)}")


def run_episode(controller: Controller, env: gym.Env | str, seed: int | None = 0,
                options: dict | None = None, env_kwargs: dict | None = None) -> EpisodeResult:
    """Run ``controller`` for one episode of ``env`` (an env or a registered id).

    The harness times every ``act()`` itself and computes every metric from the logged
    true tips and targets (never from rewards). An env given by id is built with
    ``env_kwargs`` and closed afterwards. A controller whose ``robots`` do not include the
    env's robot raises ``ValueError`` before the episode starts. A suite id may omit the
    ``assm_gym/`` prefix (``"Trunk-Figure8-v0"``).
    """
    if isinstance(env, str) and "/" not in env and ":" not in env and env in ENVS:
        env = f"assm_gym/{env}"
    _check_supported(controller, env)
    own = isinstance(env, str)
    env_id = env if own else (env.spec.id if env.spec is not None else type(env.unwrapped).__name__)
    if own:
        env = gym.make(env, **(env_kwargs or {}))
    try:
        obs, info = env.reset(seed=seed, options=options)
        physical = info.get("physical", {})
        spec = EpisodeSpec.from_env(env, controller.privileged)
        controller.reset(spec)
        tips, observables, targets = [info["tip"]], [info["observable"]], [info["target"]]
        times, inputs, solve = [info["time"]], [], []
        diverged, n_clipped = False, 0
        while True:
            start = time.perf_counter()
            u = controller.act(obs, info)
            solve.append(time.perf_counter() - start)
            obs, _, terminated, truncated, info = env.step(u)
            inputs.append(info["applied_input"])
            n_clipped = info["clipped_total"]
            if info["diverged"]:
                diverged = True
                break
            tips.append(info["tip"])
            observables.append(info["observable"])
            targets.append(info["target"])
            times.append(info["time"])
            if terminated or truncated:
                break
        unwrapped = env.unwrapped
        result = EpisodeResult(
            controller=controller.name, env_id=env_id, task_name=unwrapped.task.name, seed=seed,
            task=unwrapped.task,
            t=np.asarray(times), tips=np.asarray(tips), observables=np.asarray(observables),
            targets=np.asarray(targets), inputs=np.asarray(inputs), solve_s=np.asarray(solve),
            n_clipped=n_clipped, diverged=diverged, privileged=controller.privileged,
            physical=dict(physical))
        result.metrics = {
            **metrics.tracking_metrics(result.t, result.tips, result.targets, unwrapped.task,
                                       unwrapped.tube_radius, unwrapped.robot.length_scale),
            **metrics.timing_stats(result.solve_s),
            "n_clipped": n_clipped, "diverged": diverged,
            "completed": float(len(result.inputs) / unwrapped.n_steps),  # share of steps run
            **controller.diagnostics(),
        }
        return result
    finally:
        if own:
            env.close()
