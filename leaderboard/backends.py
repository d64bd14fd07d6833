"""Where the episodes run: local processes (joblib) or a Dask distributed cluster.

Each backend takes the jobs to run and yields ``(job, record)`` as episodes finish
(in any order); the caller stores every record as it arrives, so an interrupted run
keeps what finished. Workers only compute; nothing is written on them.
"""
from __future__ import annotations

import warnings
from typing import Iterable, Iterator

from .grid import Job, run_job
from .kernels import compile_kernels

BACKENDS = ("local", "dask")


def _indexed(i: int, job: Job) -> tuple[int, dict]:
    return i, run_job(job)


#: joblib's loky executor replaces a worker process between two episodes when the worker
#: has grown (its memory-leak guard) or sat idle past its timeout, and warns "A worker
#: stopped while some jobs were given to the executor"; no episode is lost (the next one
#: runs on the new worker), so the leaderboard does not show it
LOKY_RESTART = "A worker stopped while some jobs were given to the executor"


def expected_seconds(jobs: list[Job]) -> list[float]:
    """Each job's expected worker time [s]: the committed full reference's mean wall time
    of its (controller, env) pair, else of its env's episodes, else 5 s (a guess: about the mean
    episode of the reference before issue 29). Used only to order the work."""
    from collections import defaultdict

    from .reference import REFERENCE, read_episodes
    pair, env = defaultdict(list), defaultdict(list)
    for row in read_episodes(REFERENCE / "full") or []:
        try:
            w = float(row.get("wall_s") or "nan")
        except ValueError:
            continue
        if w == w:
            pair[(row["controller"], row["env_id"])].append(w)
            env[row["env_id"]].append(w)
    mean = lambda v: sum(v) / len(v)  # noqa: E731
    return [mean(pair[(j.entry.name, j.env_id)]) if pair.get((j.entry.name, j.env_id)) else
            mean(env[j.env_id]) if env.get(j.env_id) else 5.0 for j in jobs]


def longest_first(jobs: list[Job]) -> list[Job]:
    """``jobs`` ordered by :func:`expected_seconds`, longest first, so that no worker is
    left with a long episode while the others idle at the end (ties keep their order)."""
    cost = expected_seconds(jobs)
    return [jobs[i] for i in sorted(range(len(jobs)), key=lambda i: -cost[i])]


def run_local(jobs: list[Job], n_jobs: int = 1) -> Iterator[tuple[Job, dict]]:
    """Run ``jobs`` in ``n_jobs`` joblib (loky) processes; 1 runs them in this process.
    loky's warning on a replaced worker (:data:`LOKY_RESTART`) is silenced: it loses no
    episode."""
    from joblib import Parallel, delayed

    warnings.filterwarnings("ignore", message=LOKY_RESTART, category=UserWarning)
    if not jobs:
        return
    parallel = Parallel(n_jobs=n_jobs, return_as="generator_unordered")
    for i, record in parallel(delayed(_indexed)(i, job) for i, job in enumerate(jobs)):
        yield jobs[i], record


def run_dask(jobs: list[Job], scheduler: str) -> Iterator[tuple[Job, dict]]:
    """Run ``jobs`` on the Dask cluster at ``scheduler`` (e.g. ``tcp://host:8786``).

    The workers need this package installed (``pip install "assm-gym[dist]"``).
    """
    from distributed import Client, as_completed

    if not jobs:
        return
    with Client(scheduler, set_as_default=False) as client:
        futures = client.map(run_job, jobs, pure=False)
        which = {f.key: job for f, job in zip(futures, jobs)}
        try:
            for future in as_completed(futures, loop=client.loop):
                yield which[future.key], future.result()
        finally:
            client.cancel(futures)


def run(jobs: list[Job], backend: str = "local", n_jobs: int = 1,
        scheduler: str | None = None) -> Iterable[tuple[Job, dict]]:
    """Dispatch to :func:`run_local` or :func:`run_dask`.

    Local: the robots' numba kernels are compiled first, here, once, in this process
    (:func:`~leaderboard.kernels.compile_kernels`), so that the workers load them from
    numba's cache instead of each compiling them at the same time. Either backend gets
    the jobs longest first (:func:`longest_first`).
    """
    jobs = longest_first(list(jobs))
    if backend == "dask":
        return run_dask(jobs, scheduler)
    if jobs:
        compile_kernels(jobs)
    return run_local(jobs, n_jobs)
