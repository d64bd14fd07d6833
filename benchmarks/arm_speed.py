"""Real-time factor of the soft arms (simulated s per wall s, one process, one core).

For each arm and n_elem (default 20 and 50) and both integrators (the jitted substep
loop ``fast``, the default, and PyElastica's public ``PositionVerlet.step`` loop),
holds random couples (uniform in the input box, a new draw every control step) for ``--seconds`` of simulated time, ``--repeats`` times, and prints the median
and best wall-clock RTF and the RTF by process CPU time (less sensitive to other
jobs on a shared machine). Ends with ``short_arm_rtf=<v>`` and ``long_arm_rtf=<v>``:
the median wall-clock RTF of the default robot (fast path, n_elem 20).

Usage: python benchmarks/arm_speed.py [--seconds S] [--repeats R] [--n-elem 20 50]
"""
from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from assm_gym.robots.arm import LongArm, ShortArm  # noqa: E402


def random_couples(arm, rng) -> np.ndarray:
    """Couples uniform in the input box [N m]."""
    return arm.torque_limit * rng.uniform(-1.0, 1.0, arm.n_u)


def measure(cls, n_elem: int, fast: bool, seconds: float, repeats: int) -> dict:
    arm = cls(n_elem=n_elem, fast=fast)
    rng = np.random.default_rng(0)
    arm.step(random_couples(arm, rng))  # warm-up: jit compilation or cache load
    n = max(1, int(round(seconds / arm.dt)))
    walls, cpus = [], []
    for _ in range(repeats):
        arm.reset()
        us = [random_couples(arm, rng) for _ in range(n)]
        w0, c0 = time.perf_counter(), time.process_time()
        for u in us:
            arm.step(u)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    sim = n * arm.dt
    return {"median": sim / statistics.median(walls), "best": sim / min(walls),
            "cpu": sim / statistics.median(cpus), "substep": arm.substep_dt,
            "n_substeps": arm.n_substeps,
            "us_per_substep": 1e6 * statistics.median(walls) / (n * arm.n_substeps)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run")
    p.add_argument("--repeats", type=int, default=3, help="runs per configuration")
    p.add_argument("--n-elem", type=int, nargs="+", default=[20, 50], help="resolutions")
    args = p.parse_args(argv)
    if 20 not in args.n_elem:
        args.n_elem = [20] + args.n_elem
    print(f"cpus: {os.cpu_count()}, load average: {os.getloadavg()[0]:.2f} (shared machine: "
          "wall-clock numbers are noisy)")
    print(f"{'arm':10s} {'n_elem':>6s} {'path':>6s} {'substep [s]':>12s} {'substeps':>8s} "
          f"{'us/substep':>10s} {'RTF med':>8s} {'RTF best':>8s} {'RTF cpu':>8s}")
    rows = {}
    for cls in (ShortArm, LongArm):
        for n_elem in args.n_elem:
            for fast in (True, False):
                r = measure(cls, n_elem, fast, args.seconds, args.repeats)
                rows[(cls.name, n_elem, fast)] = r
                print(f"{cls.name:10s} {n_elem:6d} {'fast' if fast else 'public':>6s} "
                      f"{r['substep']:12.3e} {r['n_substeps']:8d} {r['us_per_substep']:10.1f} "
                      f"{r['median']:8.1f} {r['best']:8.1f} {r['cpu']:8.1f}")
    for (name, n_elem, fast), r in rows.items():
        path = "fast" if fast else "public"
        print(f"{name}_{path}_n{n_elem}_rtf={r['median']:.3g}")
        print(f"{name}_{path}_n{n_elem}_cpu_rtf={r['cpu']:.3g}")
    print(f"short_arm_rtf={rows[('short_arm', 20, True)]['median']:.3g}")
    print(f"long_arm_rtf={rows[('long_arm', 20, True)]['median']:.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
