"""Compile the numba kernels once, in this process, before the workers start.

The trunk's FE kernels, the arms' PyElastica kernels and the aSSM's model kernels
(``controllers/ssm/kernels.py``) are ``numba.njit(cache=True)``: the first process that
calls one compiles it (tens of seconds each) and stores it in ``__pycache__``; later
processes load it. Without this warm-up every worker of a first run compiles the same
kernels at the same time, silently. :func:`compile_kernels` builds one env per robot,
resets it, steps it once with zero input and solves one static tip, then runs two steps
of one episode of each entry family whose controllers run kernels
(:data:`KERNEL_FAMILIES`), and says what it did.
"""
from __future__ import annotations

import sys
import time

import gymnasium as gym
import numpy as np

from dataclasses import replace

from controllers.mpc import env_family

from .grid import run_job

#: entry families whose controllers call numba kernels (the aSSM: controllers/ssm/kernels.py)
KERNEL_FAMILIES = ("aSSM",)
#: robots whose physics runs numba kernels (the double pendulum is closed-form NumPy)
KERNEL_ROBOTS = ("trunk", "short_arm", "long_arm")


def _dispatchers() -> list:
    """Every numba dispatcher of the loaded robot and PyElastica modules."""
    from numba.core.dispatcher import Dispatcher

    found = {}
    for name, module in list(sys.modules.items()):
        if module is None or not name.startswith(("assm_gym", "elastica", "controllers")):
            continue
        for obj in list(vars(module).values()):
            if isinstance(obj, Dispatcher):
                found[id(obj)] = obj
    return list(found.values())


def _counts() -> tuple[int, int]:
    """(signatures compiled, signatures loaded from numba's cache) so far."""
    ds = _dispatchers()
    return (sum(sum(d.stats.cache_misses.values()) for d in ds),
            sum(sum(d.stats.cache_hits.values()) for d in ds))


def _exercise(env_id: str) -> None:
    """One reset, one zero-input step and one static tip of ``env_id``'s robot."""
    env = gym.make(env_id)
    try:
        env.reset(seed=0)
        robot = env.unwrapped.robot
        u = np.clip(np.zeros(robot.n_u), robot.u_low, robot.u_high)
        env.step(u)
        robot.static_tip(u)
    finally:
        env.close()


def compile_kernels(jobs, stream=sys.stderr) -> float:
    """Compile (or load from numba's on-disk cache) the kernels the episodes of ``jobs``
    (:class:`~leaderboard.grid.Job`) call, in this process, printing what it does to
    ``stream``; returns the wall time [s]."""
    by_robot: dict[str, str] = {}
    for job in jobs:
        if env_family(job.env_id)[0] in KERNEL_ROBOTS:
            by_robot.setdefault(env_family(job.env_id)[0], job.env_id)
    controllers = {}
    for job in jobs:
        if job.entry.family in KERNEL_FAMILIES:
            controllers.setdefault(job.entry.family, job)
    if not by_robot and not controllers:
        return 0.0                      # nothing here runs a numba kernel
    what = ", ".join(list(by_robot) + [f"the {f} controllers" for f in controllers])
    print(f"kernels: preparing the numba kernels of {what} once, in this process, before the "
          "workers start (a first run compiles them, tens of seconds each; numba caches them "
          "on disk for later runs) ...", file=stream, flush=True)
    start = time.perf_counter()
    missed, hit = _counts()
    steps = [(robot, lambda e=env_id: _exercise(e)) for robot, env_id in by_robot.items()]
    steps += [(f"the {family} controllers", lambda j=job: run_job(replace(j, max_steps=2)))
              for family, job in controllers.items()]      # run_job never raises
    for k, (what_now, step) in enumerate(steps, 1):
        t0 = time.perf_counter()
        print(f"kernels: [{k}/{len(steps)}] {what_now} ...", file=stream, flush=True)
        try:
            step()
        except Exception as exc:  # the episodes on it then fail and say why
            print(f"kernels: {what_now} failed to run ({type(exc).__name__}: {exc})",
                  file=stream, flush=True)
            continue
        print(f"kernels: [{k}/{len(steps)}] {what_now} ready in {time.perf_counter() - t0:.1f} s",
              file=stream, flush=True)
    missed_after, hit_after = _counts()
    wall = time.perf_counter() - start
    print(f"kernels: ready in {wall:.1f} s ({missed_after - missed} compiled, "
          f"{hit_after - hit} loaded from numba's cache)", file=stream, flush=True)
    return wall
