"""How much the MPC's closed loop depends on rounding, per OSQP tolerance, on training tasks,
and (``--tracks``) every MPC entry's ISE on the evaluation tracks under a 1e-12 perturbation
(of the observations, and of the start state r0 where a privileged model reads it from the
simulator: TPWL).

    python benchmarks/mpc_rounding.py                      # every robot, ~5 min on 2 cores
    python benchmarks/mpc_rounding.py --robots short_arm
    python benchmarks/mpc_rounding.py --tracks ShortArm-Trifolium-v0 LongArm-Spiral-v0
    python benchmarks/mpc_rounding.py --tracks all         # the seven tracks, ~6 min on 2 cores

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

``--tracks``: each of the leaderboard's MPC entries (:data:`TRACK_ENTRIES`, as the
leaderboard builds them) on each named evaluation track (seed 0, no noise), once as it is
and once with every observation scaled by (1 - 1e-12) (issue 19: no entry's ISE may move
by more than 2%). An evaluation, not a tuning run: nothing is chosen on it. Ends with
``max_ise_change_<track>=`` (relative, over the entries) and ``max_ise_change=``.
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
from controllers.cli import workers  # noqa: E402
from controllers.assm_mpc import pretrained_mpc  # noqa: E402

TOLERANCES = (1e-3, 1e-4, 1e-5, 1e-6)     # the first is the direct backend's default
EPS = 1e-15
TRACK_EPS = 1e-12                          # the tracks check's relative perturbation
TRACK_ENTRIES = ("assm-mpc", "assm-mpc-first", "assm-mpc-zeroth", "assm-mpc-4d",
                 "assm-mpc-paper", "koopman-mpc", "tpwl")


class StartScaled:
    """A planning model whose start state r0 is scaled by (1 - eps): a privileged model
    reads r0 from the simulator's state, which no observation scaling reaches (TPWL)."""

    def __init__(self, model, eps: float) -> None:
        self._model, self._eps = model, eps

    def __getattr__(self, name):
        return getattr(self._model, name)

    def localise(self, history, spec):
        loc, r0 = self._model.localise(history, spec)
        return loc, np.asarray(r0, float) * (1 - self._eps)


class Rounded(Controller):
    """A controller that sees every observation scaled by (1 - eps); an MPC on a
    privileged model also starts its plans from r0 scaled by (1 - eps)."""

    def __init__(self, inner: Controller, eps: float) -> None:
        self.inner, self.eps, self.name = inner, eps, inner.name
        self.privileged = inner.privileged
        model = getattr(inner, "model", None)
        if eps and model is not None and getattr(model, "privileged", False):
            if hasattr(model, "localise_and_static"):
                raise NotImplementedError("a privileged model with localise_and_static")
            inner.model = StartScaled(model, eps)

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


def ise_change(entry: str, env_id: str, eps: float = TRACK_EPS, seed: int = 0,
               options: dict | None = None) -> tuple[float, float]:
    """(ISE as it is, ISE with every observation scaled by (1 - eps)) of a leaderboard
    entry on ``env_id`` (``options``: e.g. a shorter task)."""
    from leaderboard.entries import make_controller
    out = []
    for e in (0.0, eps):
        r = run_episode(Rounded(make_controller(entry, env_id), e), env_id, seed=seed,
                        options=options)
        out.append(r.metrics["ise"])
    return out[0], out[1]


def _tracks(names, n_jobs: int) -> None:
    from leaderboard.entries import ENTRIES, TRACKS
    envs = list(TRACKS) if names == ["all"] else [f"assm_gym/{n.split('/')[-1]}" for n in names]
    jobs = [(e, env) for env in envs for e in TRACK_ENTRIES if env in ENTRIES[e].envs]
    out = Parallel(n_jobs=n_jobs)(delayed(ise_change)(e, env) for e, env in jobs)
    print(f"entry | track | ISE as is | ISE with observations x (1 - {TRACK_EPS:g}) | change")
    worst: dict = {}
    for (e, env), (a, b) in zip(jobs, out):
        ch = abs(b - a) / max(abs(a), 1e-300)
        worst[env] = max(worst.get(env, 0.0), ch)
        print(f"{e} | {env.split('/')[-1]} | {a:.6g} | {b:.6g} | {100 * ch:.3g}%")
    for env, ch in worst.items():
        print(f"max_ise_change_{env.split('/')[-1]}={ch:.3g}")
    print(f"max_ise_change={max(worst.values()):.3g}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=sorted(ENV))
    ap.add_argument("--seeds", type=int, nargs="+", default=[101, 102])
    ap.add_argument("--n-jobs", type=workers, default=2)
    ap.add_argument("--tracks", nargs="+", help="evaluation track ids (or 'all'): the 1e-12 "
                    "check of every MPC entry instead of the training-task tolerance table")
    args = ap.parse_args(argv)
    if args.tracks:
        return _tracks(args.tracks, args.n_jobs)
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
