"""Env throughput: control steps per wall second and real-time factor of every env id.

Prints a table, then one ``<name>_rtf=<value>`` line per id (simulated s per wall s,
one process, random actions, warm caches: the first step, which compiles or loads the
numba kernels, is not timed) and one ``<name>_cpu_rtf=<value>`` (simulated s per CPU s
of this process: the figure to read on a shared, overloaded machine, where wall time
counts other processes' turns). Usage: python benchmarks/env_speed.py [--steps N] [ids...]
"""
from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import assm_gym  # noqa: E402


def measure(env_id: str, steps: int) -> tuple[float, float, float]:
    env = gym.make(env_id)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    low, high = env.action_space.low, env.action_space.high
    mid = (low + high) / 2
    env.step(mid)  # warm-up (jit compilation)
    start, cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        *_, term, trunc, _ = env.step(mid + 0.3 * (high - low) * rng.uniform(-0.5, 0.5, low.shape))
        if term or trunc:
            env.reset()
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    dt = env.unwrapped.dt
    env.close()
    return steps / wall, steps * dt / wall, steps * dt / cpu


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("ids", nargs="*", help="env ids (default: all registered)")
    p.add_argument("--steps", type=int, default=300, help="control steps per id")
    args = p.parse_args(argv)
    ids = args.ids or list(assm_gym.ENV_IDS)
    rows = [(i, *measure(i, args.steps)) for i in ids]
    print(f"{'env':40s} {'steps/s':>10s} {'RTF':>8s} {'CPU RTF':>8s}")
    for i, sps, rtf, cpu_rtf in rows:
        print(f"{i:40s} {sps:10.1f} {rtf:8.2f} {cpu_rtf:8.2f}")
    for i, _, rtf, cpu_rtf in rows:
        name = i.split('/')[-1].lower().replace('-', '_')
        print(f"{name}_rtf={rtf:.3g}")
        print(f"{name}_cpu_rtf={cpu_rtf:.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
