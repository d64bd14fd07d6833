"""How much the MPC's closed loop depends on rounding, per OSQP tolerance, on training tasks.

    python benchmarks/mpc_rounding.py                      # every robot, ~5 min on 2 cores
    python benchmarks/mpc_rounding.py --robots short_arm

"Same seed, same result, everywhere" needs a closed loop whose inputs do not hinge on the
last bits of a float: another BLAS or CPU rounds differently. Each robot's tuned row
(``controllers/mpc/settings.py``) runs the random-target training tasks of the sweep
(seeds 101, 102; ``benchmarks/mpc_sweep.py``), once as it is and once with every
observation scaled by (1 - 1e-15), for each OSQP tolerance (eps_abs = eps_rel, ADMM then
polishing; the default is 1e-3). Printed per (robot, tolerance): the largest input
difference over the episodes as a share of the input range, the ISE of both runs, and
the median act() time. Ends with the largest difference at the default tolerance per
robot, ``max_du_share_<robot>=``. (On the training tasks no robot depends on rounding at
the default tolerance; see docs/mpc.md, "Rounding", for the evaluation track where the
short arm does.)
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402
from joblib import Parallel, delayed  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mpc_sweep import ENV, sweep_tasks  # noqa: E402

from controllers import Controller, run_episode  # noqa: E402
from controllers.assm_mpc import pretrained_mpc  # noqa: E402

TOLERANCES = (1e-3, 1e-4, 1e-5, 1e-6)     # the first is the direct backend's default
EPS = 1e-15


class Rounded(Controller):
    """A controller that sees every observation scaled by (1 - eps)."""

    def __init__(self, inner: Controller, eps: float) -> None:
        self.inner, self.eps, self.name = inner, eps, inner.name
        self.privileged = inner.privileged

    def reset(self, spec) -> None:
        super().reset(spec)
        self.inner.reset(spec)

    def act(self, obs, info):
        info = {**info, "observable": np.asarray(info["observable"], float) * (1 - self.eps)}
        return self.inner.act(np.asarray(obs, float) * (1 - self.eps), info)

    def diagnostics(self) -> dict:
        return self.inner.diagnostics()


def _episode(robot: str, tol: float, task, eps: float):
    mpc = pretrained_mpc(robot=robot, solver_opts={"eps_abs": tol, "eps_rel": tol})
    r = run_episode(Rounded(mpc, eps), ENV[robot], seed=0, options={"task": task})
    return r.inputs, r.metrics["ise"], r.metrics["solve_ms_median"], mpc.spec.u_high - mpc.spec.u_low


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=sorted(ENV))
    ap.add_argument("--seeds", type=int, nargs="+", default=[101, 102])
    ap.add_argument("--n-jobs", type=int, default=2)
    args = ap.parse_args(argv)
    jobs = [(rb, tol, task, eps) for rb in args.robots for tol in TOLERANCES
            for task in sweep_tasks(rb, "free", args.seeds) for eps in (0.0, EPS)]
    out = Parallel(n_jobs=args.n_jobs)(delayed(_episode)(*j) for j in jobs)
    res = {(rb, tol, task.seed, eps): o for (rb, tol, task, eps), o in zip(jobs, out)}
    print("robot | tolerance | max |du| / range | ISE as is | ISE rounded | act() median [ms]")
    head = {}
    for rb in args.robots:
        for tol in TOLERANCES:
            du, ise0, ise1, ms = 0.0, [], [], []
            for s in args.seeds:
                (u0, i0, m0, rng), (u1, i1, _, _) = res[rb, tol, s, 0.0], res[rb, tol, s, EPS]
                n = min(len(u0), len(u1))
                du = max(du, float(np.max(np.abs(u0[:n] - u1[:n]) / rng)))
                ise0.append(i0)
                ise1.append(i1)
                ms.append(m0)
            print(f"{rb} | {tol:g} | {du:.2e} | {' '.join(f'{x:.4g}' for x in ise0)} | "
                  f"{' '.join(f'{x:.4g}' for x in ise1)} | {np.median(ms):.2f}")
            head.setdefault(rb, du)
    for rb in args.robots:
        print(f"max_du_share_{rb}={head[rb]:.3g}")


if __name__ == "__main__":
    main()
