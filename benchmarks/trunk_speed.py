"""Speed of the soft trunk simulator: ms per step by phase and the real-time factor.

Runs the default trunk (one core: BLAS pinned to one thread before numpy loads)
for a few seconds of simulated time under a varying cable input, and prints the
ms per step of each phase (elements: per-tet rotations, forces and the banded
assembly of K_w; forces_rhs: gravity, cables, right-hand side; factor_solve: the
banded Cholesky; update) and, last, ``trunk_rtf=<simulated s per wall s>``.

    python benchmarks/trunk_speed.py [--seconds 3] [--repeats 3] [--volumetric tet]
"""
from __future__ import annotations

import argparse
import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
           "NUMBA_NUM_THREADS"):
    os.environ[_v] = "1"

import time  # noqa: E402

import numpy as np  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0,
                    help="simulated seconds per repeat (default 3)")
    ap.add_argument("--repeats", type=int, default=3,
                    help="repeats; the fastest is reported (default 3)")
    ap.add_argument("--ds-flank", type=float, default=None,
                    help="flank slab thickness [mm] (default: the robot's)")
    ap.add_argument("--volumetric", choices=("prism", "tet"), default=None,
                    help="volumetric term per prism (B-bar, the default) or per tet")
    args = ap.parse_args()

    from assm_gym.robots.trunk import Trunk
    kw = {} if args.ds_flank is None else {"ds_flank": args.ds_flank}
    if args.volumetric is not None:
        kw["volumetric"] = args.volumetric
    t0 = time.perf_counter()
    robot = Trunk(**kw)
    print(f"build (mesh, numba load/compile, rest state): {time.perf_counter() - t0:.2f} s")
    print(f"mesh: {robot.n_nodes} nodes, {len(robot.mesh.tets)} tets, "
          f"volumetric={robot.volumetric} "
          f"({len(robot.tets)} with a free node), {robot.n_free} free DOFs, "
          f"half-bandwidth {robot.kd}")
    n = int(round(args.seconds / robot.dt))
    tt = np.arange(n) * robot.dt
    # a slowly rotating pull on the long cables plus a short-cable component
    u = np.zeros((n, 8))
    for i in range(4):
        u[:, i] = 200 * (1 + np.cos(2 * np.pi * 0.5 * tt - i * np.pi / 2))
        u[:, 4 + i] = 100 * (1 + np.sin(2 * np.pi * 0.3 * tt - i * np.pi / 2))
    best, phases = np.inf, None
    for _ in range(args.repeats):
        robot.reset()
        robot.step(u[0])
        robot.timing = {}
        t0 = time.perf_counter()
        for k in range(n):
            robot.step(u[k])
        wall = time.perf_counter() - t0
        if wall < best:
            best, phases = wall, dict(robot.timing)
        robot.timing = None
    steps = phases.pop("steps")
    for k, v in phases.items():
        print(f"  {k:>13s}: {1e3 * v / steps:.3f} ms/step")
    print(f"  {'total':>13s}: {1e3 * best / n:.3f} ms/step "
          f"(dt = {robot.dt} s, {n} steps, best of {args.repeats})")
    print(f"tip after the run: {np.round(robot.tip(), 3)} mm")
    print(f"trunk_rtf={n * robot.dt / best:.3f}")


if __name__ == "__main__":
    main()
