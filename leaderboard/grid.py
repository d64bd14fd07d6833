"""The grid of episodes: one :class:`Job` per (entry, env, seed, noise) and the runner.

:func:`run_job` runs in a worker (a joblib process or a Dask worker) and returns a
plain, picklable record: the ``row`` of ``episodes.csv`` and the arrays the plots need.
A factory that raises or returns no :class:`~controllers.Controller`, a controller that
raises, returns a wrong shape or NaN (the env raises), takes longer than the step time
limit, or whose ``privileged`` flag disagrees with its entry's, gives a row with status
``failed`` and the message; a simulation that blows up gives status ``diverged``.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from assm_gym.envs.registry import ENVS
from assm_gym.tasks import make_task
from controllers import Controller, run_episode

from .entries import NOISE, Entry

NOISE_LEVELS = ("none", "paper")


@dataclass(frozen=True)
class Job:
    """One episode to run. ``noise`` is the label, ``noise_bound`` the env's
    ``feedback_noise`` [workspace units]; ``max_steps`` truncates the episode (None: the
    task's duration); ``step_limit_s`` fails the episode where one ``act()`` takes longer
    [s] (None: no limit)."""

    entry: Entry
    env_id: str
    seed: int
    noise: str
    noise_bound: float
    max_steps: int | None = None
    step_limit_s: float | None = None
    key: str = field(default="", compare=False)
    # a mismatch episode (leaderboard.mismatch): the env's ``randomize`` as sorted
    # (name, half-width) pairs and the draw's ``robot_seed``
    randomize: tuple = ()
    robot_seed: tuple = ()

    @property
    def options(self) -> dict:
        """The episode options of its cache key: ``max_steps``, the step limit where set,
        and the draw for a mismatch episode (nominal keys are unchanged)."""
        out = {"max_steps": self.max_steps}
        if self.step_limit_s is not None:
            out["step_limit_s"] = self.step_limit_s
        if self.randomize:
            out.update(randomize=[list(p) for p in self.randomize], robot_seed=list(self.robot_seed))
        return out

    @property
    def label(self) -> str:
        return f"{self.entry.name} on {self.env_id.split('/')[-1]} (seed {self.seed}, noise {self.noise})"


def _randomized(env_id: str) -> bool:
    """Whether the env draws a new track per seed (the random-target ids)."""
    return make_task(ENVS[env_id.split("/", 1)[1]][1]).randomized


def seeds_run(env_id: str, noise: str, seeds) -> list[int]:
    """The seeds that run on ``env_id`` at ``noise``: all of them, but only the first on a
    fixed track without noise (every seed would repeat the same deterministic episode)."""
    seeds = [int(s) for s in seeds]
    return seeds[:1] if noise == "none" and not _randomized(env_id) else seeds


def dropped_seeds(envs, seeds, noise_levels=NOISE_LEVELS) -> dict[str, list[int]]:
    """env id -> the requested seeds that :func:`build_jobs` does not run there without
    noise (a fixed track: its first seed stands for all); only envs that drop some."""
    if "none" not in noise_levels:
        return {}
    out = {e: [int(s) for s in seeds if int(s) not in seeds_run(e, "none", seeds)] for e in envs}
    return {e: d for e, d in out.items() if d}


def build_jobs(entries, envs, seeds, noise_levels=NOISE_LEVELS, max_steps=None,
               step_limit_s=None) -> list[Job]:
    """Every (entry, env, seed, noise) with the entry running on the env
    (:meth:`Entry.runs_on`); the paper's noise only where :data:`NOISE` has a bound for
    the env; a noise-free fixed track runs its first seed only (:func:`seeds_run`;
    :func:`dropped_seeds` says which seeds that drops)."""
    jobs = []
    for env_id in envs:
        for entry in entries:
            if not entry.runs_on(env_id):
                continue
            for noise in noise_levels:
                if noise == "paper" and env_id not in NOISE:
                    continue
                bound = NOISE[env_id] if noise == "paper" else 0.0
                jobs += [Job(entry, env_id, s, noise, bound, max_steps, step_limit_s)
                         for s in seeds_run(env_id, noise, seeds)]
    return jobs


def _base_row(job: Job) -> dict:
    return {"controller": job.entry.name, "family": job.entry.family, "env_id": job.env_id,
            "seed": job.seed, "noise": job.noise, "noise_bound": job.noise_bound,
            "privileged": job.entry.privileged, "training_budget": job.entry.budget_for(job.env_id),
            "max_steps": job.max_steps if job.max_steps is not None else "",
            "status": "ok", "error": ""}


class StepTimeout(RuntimeError):
    """One ``act()`` took longer than the step time limit."""


class _TimeLimited(Controller):
    """A controller whose every ``act()`` must return within ``limit`` seconds: a hung one
    is interrupted by a timer signal (where the episode runs in a main thread), a slow
    one fails the episode when it returns."""

    def __init__(self, inner: Controller, limit: float) -> None:
        self.inner, self.limit = inner, float(limit)
        self.name, self.privileged = inner.name, inner.privileged
        self.robots = getattr(inner, "robots", None)
        self._step = 0

    def reset(self, spec) -> None:
        self._step = 0
        self.inner.reset(spec)
        self.spec = spec

    def _raise(self, *_):
        raise StepTimeout(f"act() at step {self._step} ran past the step time limit "
                          f"{self.limit:g} s")

    def act(self, obs, info):
        import signal
        import threading
        timer = (hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread())
        if timer:
            old = signal.signal(signal.SIGALRM, self._raise)
            signal.setitimer(signal.ITIMER_REAL, 2 * self.limit + 0.05)
        start = time.perf_counter()
        try:
            u = self.inner.act(obs, info)
        finally:
            if timer:
                signal.setitimer(signal.ITIMER_REAL, 0)
                signal.signal(signal.SIGALRM, old)
        took = time.perf_counter() - start
        if took > self.limit:
            raise StepTimeout(f"act() at step {self._step} took {took:.3g} s, over the step "
                              f"time limit {self.limit:g} s")
        self._step += 1
        return u

    def diagnostics(self) -> dict:
        return self.inner.diagnostics()


def run_job(job: Job) -> dict:
    """Run one episode through the harness; never raises for a controller's failure."""
    row = _base_row(job)
    start = time.perf_counter()
    env_kwargs = {"feedback_noise": job.noise_bound}
    if job.max_steps is not None:
        env_kwargs["max_episode_steps"] = job.max_steps
    options = None
    if job.randomize:
        env_kwargs["randomize"] = dict(job.randomize)
        options = {"robot_seed": job.robot_seed}
    try:
        controller = job.entry.factory(job.env_id)
        if not isinstance(controller, Controller):
            raise TypeError(f"the factory of {job.entry.name} returned a "
                            f"{type(controller).__name__}, not a controllers.Controller")
        if job.step_limit_s is not None:
            controller = _TimeLimited(controller, job.step_limit_s)
        if bool(controller.privileged) != job.entry.privileged:
            raise ValueError(f"the entry says privileged={job.entry.privileged} but the "
                             f"controller has privileged={controller.privileged}")
        result = run_episode(controller, job.env_id, seed=job.seed, env_kwargs=env_kwargs,
                             options=options)
    except Exception as exc:  # the grid completes; the row says what went wrong
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}"[:500],
                   wall_s=time.perf_counter() - start)
        return {"row": row, "task": None, "tube_radius": None, "t": None, "tips": None,
                "targets": None}
    row.update({k: (float(v) if isinstance(v, (int, float, np.number, np.bool_)) else v)
                for k, v in result.metrics.items()})
    row["steps"] = len(result.inputs)
    if job.randomize:        # the drawn robot (numeric: episodes.csv's extra columns)
        row.update({f"physical_{k}": float(v) for k, v in result.physical.items()})
    row["wall_s"] = time.perf_counter() - start
    if result.diverged:
        row.update(status="diverged", error="the simulation diverged")
    elif not math.isfinite(row["ise"]):
        row.update(status="failed", error=f"non-finite ISE {row['ise']}")
    return {"row": row, "task": result.task, "tube_radius": result.task.tube_radius + job.noise_bound,
            "t": result.t, "tips": result.tips, "targets": result.targets}
