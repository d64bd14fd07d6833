"""Solve time of the aSSM MPC's ``act()`` per (robot, track), warm caches.

    python benchmarks/mpc_solve_time.py              # ~2 min on 1 core
    python benchmarks/mpc_solve_time.py --steps 500

For each case the controller and env are built, a first episode of ``--warm`` steps
warms every cache (numba, the QP's setup, the model's interpolants), then ``--steps``
control steps of a fresh episode are timed (the first solve of an episode iterates the
SCP and is left out). Settings: the closed-loop table's "tuned" rows. Targets (issue
#9): trunk <= 3 ms, trunk with obstacles <= 30 ms, both arms <= 1 ms (the paper: 1 ms
on the arms, 320 ms with obstacles). Ends with the medians as name=value lines. Timings
are of this machine under its current load: compare them on one machine only.
"""
from __future__ import annotations

import argparse
import os
import time

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import assm_gym  # noqa: E402,F401
from controllers.assm_mpc import pretrained_mpc  # noqa: E402
from controllers.base import EpisodeSpec  # noqa: E402

CASES = {  # headline name -> (robot, family, env id)
    "trunk": ("trunk", "free", "assm_gym/Trunk-SphericalRandom-v0"),
    "trunk_obstacles": ("trunk", "obstacles", "assm_gym/Trunk-PacmanObstacles-v0"),
    "short_arm": ("short_arm", "free", "assm_gym/ShortArm-Trifolium-v0"),
    "long_arm": ("long_arm", "free", "assm_gym/LongArm-Spiral-v0"),
}


def time_act(robot: str, family: str, env_id: str, steps: int, warm: int) -> np.ndarray:
    mpc = pretrained_mpc(robot=robot, family=family)
    env = gym.make(env_id)
    out = []
    for n, record in ((warm, False), (steps + 1, True)):
        obs, info = env.reset(seed=0)
        mpc.reset(EpisodeSpec.from_env(env, False))
        for k in range(n):
            t0 = time.perf_counter()
            u = mpc.act(obs, info)
            dt = time.perf_counter() - t0
            if record and k > 0:
                out.append(dt)
            obs, _, term, trunc, info = env.step(u)
            if term or trunc:
                break
    env.close()
    return 1e3 * np.asarray(out)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--warm", type=int, default=30)
    ap.add_argument("--only", nargs="+", choices=sorted(CASES), default=list(CASES))
    args = ap.parse_args(argv)
    print("case | env | act() ms median | mean | p95")
    head = {}
    for name in args.only:
        robot, family, env_id = CASES[name]
        ms = time_act(robot, family, env_id, args.steps, args.warm)
        print(f"{name} | {env_id} | {np.median(ms):.3f} | {np.mean(ms):.3f} | "
              f"{np.percentile(ms, 95):.3f}", flush=True)
        head[f"{name}_solve_ms"] = float(np.median(ms))
    for k, v in head.items():
        print(f"{k}={v:.3f}")


if __name__ == "__main__":
    main()
