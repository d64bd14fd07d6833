"""RL training throughput: env steps per second, alone and with SAC updates, per robot and setup.

    python benchmarks/rl_throughput.py [ROBOT ...] [--seconds S]

For each robot (default: all four) the training venv of ``assm-train`` (2 envs,
wrapped as in training, ``VecNormalize`` and the SAC of ``Trainer``, built by
:class:`baselines.rl.Trainer` itself) is stepped in one of two ways:

* ``dummy``: both envs in the training process (one process in all);
* ``subproc``: one worker process per env (2 worker processes, ``SubprocVecEnv``),

and measured for ``--seconds`` of wall time each: the env alone (random actions in
[-1, 1], no model) and SAC training (``SAC_DEFAULTS``, one gradient update per 2 env
steps, as in ``assm-train``) with torch on 1 or 2 threads. The SAC setups differ only in
where the envs run and how many threads torch uses: the algorithm, its data and its
update-to-data ratio are the same, so the fastest one can be the default without
changing what is trained. Updates start after 256 steps (not ``learning_starts``), and
the first 16 updates (at most 3 s of them) are not timed (warm-up).

Each figure is env steps per wall second; ``cpu`` is env steps per CPU second of the
training process and its workers (the figure to read on a shared, loaded machine, where
wall time counts other processes' turns). Ends with ``name=value`` lines: the load
average at the start and the end (``under_load=1`` when either is at least half the cpu
count), every figure, and last the fastest setup over all robots (highest geometric mean
of the SAC steps per wall second), its margin over the next one and whether it is
``assm-train``'s default. About 7
minutes for the four robots (each builds its envs twice; the trunk's take the longest).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from baselines.rl.envs import ROBOTS  # noqa: E402
from baselines.rl.train import RUNTIME_DEFAULTS, Trainer  # noqa: E402

VEC_ENVS = ("dummy", "subproc")
THREADS = (1, 2)
WARMUP_UPDATES, WARMUP_S = 16, 3.0     # untimed: the first 16 updates or 3 s of them
FIRST_UPDATE = 256


def _worker_cpu_s(venv) -> float:
    """CPU seconds (user + system) used so far by a ``SubprocVecEnv``'s workers (0 if none)."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for proc in getattr(venv, "processes", ()):
        with open(f"/proc/{proc.pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        total += (int(fields[11]) + int(fields[12])) / tick   # utime, stime
    return total


def _cpu_s(venv) -> float:
    return time.process_time() + _worker_cpu_s(venv)


def env_alone(venv, seconds: float, seed: int = 0) -> tuple[float, float]:
    """(env steps per wall s, per CPU s) of ``venv`` under random actions for ``seconds``."""
    rng = np.random.default_rng(seed)
    shape = (venv.num_envs, *venv.action_space.shape)
    venv.reset()
    venv.step(rng.uniform(-1, 1, shape).astype(np.float32))   # warm caches
    steps, t0, c0 = 0, time.perf_counter(), _cpu_s(venv)
    while time.perf_counter() - t0 < seconds:
        venv.step(rng.uniform(-1, 1, shape).astype(np.float32))
        steps += venv.num_envs
    wall, cpu = time.perf_counter() - t0, _cpu_s(venv) - c0
    return steps / wall, steps / cpu


def with_sac(trainer: Trainer, seconds: float, threads: int) -> tuple[float, float, float]:
    """(env steps per wall s, per CPU s, gradient updates per wall s) of SAC training."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(threads)
    model = trainer._new()
    venv = model.get_env().venv

    class Clock(BaseCallback):
        start = first = None

        def _on_step(self) -> bool:
            if self.start is None:
                if self.first is None and self.model._n_updates > 0:
                    self.first = time.perf_counter()
                if self.first is not None and (self.model._n_updates >= WARMUP_UPDATES
                                               or time.perf_counter() - self.first > WARMUP_S):
                    self.start = (time.perf_counter(), _cpu_s(venv), self.num_timesteps,
                                  self.model._n_updates)
                return True
            return time.perf_counter() - self.start[0] < seconds

    clock = Clock()
    model.learn(total_timesteps=10 ** 9, callback=clock)
    t0, c0, n0, u0 = clock.start
    wall, cpu = time.perf_counter() - t0, _cpu_s(venv) - c0
    steps, updates = model.num_timesteps - n0, model._n_updates - u0
    return steps / wall, steps / cpu, updates / wall


def measure(robot: str, seconds: float, run_dir: Path) -> dict:
    """Every figure of one robot: ``{(vec_env, threads or None): (wall, cpu[, updates])}``."""
    out = {}
    for vec_env in VEC_ENVS:
        trainer = Trainer(robot, run_dir / robot, subprocess=vec_env == "subproc",
                          hyper={"learning_starts": FIRST_UPDATE, "buffer_size": 50_000})
        venv = trainer._venv()
        trainer._venv = lambda steps=0, venv=venv: venv     # build (and compile) the envs once
        try:
            out[(vec_env, None)] = env_alone(venv, seconds)
            for threads in THREADS:
                out[(vec_env, threads)] = with_sac(trainer, seconds, threads)
        finally:
            venv.close()
    return out


def _under_load(load: float) -> bool:
    """Whether a load average means the measurement shared the cpus (half of them busy)."""
    return load >= 0.5 * os.cpu_count()


def _label(vec_env: str, threads: int | None) -> str:
    procs = "1 process" if vec_env == "dummy" else "2 workers"
    return f"{vec_env} ({procs})" + ("" if threads is None else f", torch {threads} thread(s)")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("robots", nargs="*", default=sorted(ROBOTS),
                   help=f"robots to measure, of {sorted(ROBOTS)}")
    p.add_argument("--seconds", type=float, default=10.0,
                   help="wall seconds of each measurement (6 per robot)")
    a = p.parse_args(argv)
    load = os.getloadavg()[0]
    print(f"{os.cpu_count()} cpus, load average {load:.2f} at the start"
          + (" (taken UNDER LOAD: " if _under_load(load) else " (")
          + "the wall figures count other processes' turns on a shared machine; the cpu "
          "figures do not)", flush=True)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for robot in a.robots:
            results[robot] = measure(robot, a.seconds, Path(tmp))
            print(f"\n{robot} (env steps per second: wall, cpu; SAC: and updates per second)")
            for (vec_env, threads), figs in results[robot].items():
                extra = "" if threads is None else f", {figs[2]:7.1f} updates/s"
                what = "env alone" if threads is None else "SAC      "
                print(f"  {what} {_label(vec_env, threads):42s} {figs[0]:8.1f} wall, "
                      f"{figs[1]:8.1f} cpu{extra}", flush=True)
    setups = [(v, t) for v in VEC_ENVS for t in THREADS]
    geo = {s: math.exp(np.mean([math.log(results[r][s][0]) for r in results])) for s in setups}
    best, second = sorted(geo, key=geo.get, reverse=True)[:2]
    margin = geo[best] / geo[second] - 1
    print(f"\nfastest SAC setup (geometric mean over {len(results)} robot(s) of env steps per "
          f"wall s): {_label(*best)}, {100 * margin:.0f}% ahead of {_label(*second)} (on a "
          f"loaded machine two runs can disagree by more: compare runs); assm-train's default: "
          f"{_label(RUNTIME_DEFAULTS['vec_env'], RUNTIME_DEFAULTS['torch_threads'])}")
    end = os.getloadavg()[0]
    print(f"load_average_start={load:.2f}\nload_average_end={end:.2f}\n"
          f"under_load={int(_under_load(load) or _under_load(end))}")
    for robot, figs in results.items():
        for (vec_env, threads), f in figs.items():
            key = f"{robot}_{vec_env}" + ("_env" if threads is None else f"_sac_t{threads}")
            print(f"{key}_steps_per_s={f[0]:.4g}\n{key}_cpu_steps_per_s={f[1]:.4g}")
            if threads is not None:
                print(f"{key}_updates_per_s={f[2]:.4g}")
    for s in setups:
        print(f"{s[0]}_t{s[1]}_geomean_sac_steps_per_s={geo[s]:.4g}")
    print(f"best_vec_env={best[0]}\nbest_torch_threads={best[1]}\nbest_margin={margin:.3f}\n"
          f"default_follows_best={int(best == (RUNTIME_DEFAULTS['vec_env'], RUNTIME_DEFAULTS['torch_threads']))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
