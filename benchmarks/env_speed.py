"""Env throughput: control steps per wall second and real-time factor of every env id.

Prints a table, then one ``<name>_rtf=<value>`` line per id (simulated s per wall s,
one process, random actions, warm caches: the first step, which compiles or loads the
numba kernels, is not timed) and one ``<name>_cpu_rtf=<value>`` (simulated s per CPU s
of this process: the figure to read on a shared, overloaded machine, where wall time
counts other processes' turns). Usage: python benchmarks/env_speed.py [--steps N] [ids...]

``--randomize E=0.2,damping=0.3`` measures each id twice in this process, nominal and with
the robot's physical parameters drawn at every reset (every ``--reset-every`` steps, a new
seed each), interleaved over ``--repeats`` rounds, and prints the ratio of the CPU time
per step (``<name>_randomized_cpu_ratio=``; the resets left out), the same ratio with the
draws pinned to the nominal values (half-width 0: the mechanism alone), and the CPU time
of a reset without and with a draw (``<name>_reset_cpu_s=``, ``..._randomized_reset_cpu_s=``).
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


def measure(env_id: str, steps: int, randomize: dict | None = None,
            reset_every: int | None = None) -> tuple[float, float, float]:
    """(steps per wall s, RTF, CPU RTF) of ``steps`` steps; with ``reset_every`` the env
    is reset every that many steps and the resets' own CPU time is left out (it is
    :func:`reset_cost`'s)."""
    env = gym.make(env_id, **({"randomize": randomize} if randomize is not None else {}))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    low, high = env.action_space.low, env.action_space.high
    mid = (low + high) / 2
    env.step(mid)  # warm-up (jit compilation)
    start, cpu = time.perf_counter(), time.process_time()
    paused_wall = paused_cpu = 0.0
    for k in range(steps):
        *_, term, trunc, _ = env.step(mid + 0.3 * (high - low) * rng.uniform(-0.5, 0.5, low.shape))
        if term or trunc or (reset_every and (k + 1) % reset_every == 0):
            w0, c0 = time.perf_counter(), time.process_time()
            env.reset(seed=k + 1 if reset_every else None)
            paused_wall += time.perf_counter() - w0
            paused_cpu += time.process_time() - c0
    wall = time.perf_counter() - start - (paused_wall if reset_every else 0.0)
    cpu = time.process_time() - cpu - (paused_cpu if reset_every else 0.0)
    dt = env.unwrapped.dt
    env.close()
    return steps / wall, steps * dt / wall, steps * dt / cpu


def reset_cost(env_id: str, randomize: dict | None, n: int = 5) -> float:
    """Mean CPU seconds of a reset with a new seed (a new robot drawn with ``randomize``)."""
    env = gym.make(env_id, **({"randomize": randomize} if randomize is not None else {}))
    env.reset(seed=0)
    c0 = time.process_time()
    for s in range(1, n + 1):
        env.reset(seed=s)
    return (time.process_time() - c0) / n


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("ids", nargs="*", help="env ids (default: all registered)")
    p.add_argument("--steps", type=int, default=300, help="control steps per id")
    p.add_argument("--randomize", metavar="SPEC",
                   help="also time each id with these parameters drawn per reset, e.g. "
                        "E=0.2,damping=0.3, and print the CPU-time ratio (default: off)")
    p.add_argument("--reset-every", type=int, default=100,
                   help="with --randomize: reset (and draw) every N steps (default: 100)")
    p.add_argument("--repeats", type=int, default=3,
                   help="with --randomize: interleaved rounds of each timing (default: 3)")
    args = p.parse_args(argv)
    ids = args.ids or list(assm_gym.ENV_IDS)
    if args.randomize:
        from assm_gym.robots.params import parse_randomize_text
        spec = parse_randomize_text(args.randomize)
        zero = {k: 0.0 for k in spec}
        for i in ids:
            name = i.split('/')[-1].lower().replace('-', '_')
            cpu = {"nominal": [], "randomized": [], "zero": []}
            for _ in range(args.repeats):
                for label, r in (("nominal", None), ("randomized", spec), ("zero", zero)):
                    cpu[label].append(measure(i, args.steps, r, args.reset_every)[2])
            best = {k: max(v) for k, v in cpu.items()}           # CPU RTF: higher is faster
            print(f"{i}: CPU RTF nominal {best['nominal']:.3g}, randomized {best['randomized']:.3g}, "
                  f"zero-width draws {best['zero']:.3g} (best of {args.repeats})")
            print(f"{name}_randomized_cpu_ratio={best['nominal'] / best['randomized']:.3f}")
            print(f"{name}_reset_cpu_s={reset_cost(i, None):.3g}")
            print(f"{name}_randomized_reset_cpu_s={reset_cost(i, spec):.3g}")
            print(f"{name}_zero_width_cpu_ratio={best['nominal'] / best['zero']:.3f}")
        return 0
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
