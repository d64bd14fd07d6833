"""The leaderboard's MPC entries on a robot's own random-target task (``*-Random-v0``),
training seeds: is the aSSM MPC at least as good as Koopman MPC and its own approximations?

    python benchmarks/random_targets.py --robots short_arm long_arm --seeds 101 102 103
    python benchmarks/random_targets.py --robots long_arm --entries assm-mpc --observers chart ekf mhe
    python benchmarks/random_targets.py --robots long_arm --entries assm-mpc --assm-model M.npz

Each entry is built as the leaderboard builds it (``leaderboard.entries.make_controller``:
the closed-loop table's rows, Koopman MPC with the aSSM's tuned row and its own static
map). Per (robot, entry): the ISE [workspace units^2 s] per seed, the median and its
ratio to the aSSM's, the SCP steps rejected. ``--observers`` runs every MPC entry once per
state estimate of r0 (``controllers.mpc.EstimateSettings``: the chart, an EKF or a moving
horizon fit on the observed tips), named ``entry[observer]`` but for the chart
(``assm_best`` compares the rows' own, the chart); ``--assm-model`` puts another model
file on the aSSM's row. Seeds 200-209 are the test set and are refused. Ends with ``median_ise_<robot>_<entry>=`` and ``assm_best_<robot>=`` (1 if the
aSSM's median is at most every other entry's).
"""
from __future__ import annotations

import argparse
import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

import assm_gym  # noqa: E402,F401
from controllers import run_episode  # noqa: E402
from controllers.assm_mpc import ASSMMPC  # noqa: E402
from controllers.mpc import MPC, OBSERVERS  # noqa: E402
from controllers.ssm import load_model  # noqa: E402
from leaderboard.entries import make_controller  # noqa: E402

ENV = {"short_arm": "assm_gym/ShortArm-Random-v0", "long_arm": "assm_gym/LongArm-Random-v0",
       "double_pendulum": "assm_gym/DoublePendulum-Random-v0", "trunk": "assm_gym/Trunk-Random-v0"}
ENTRIES = ("assm-mpc", "assm-mpc-first", "assm-mpc-zeroth", "koopman-mpc")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["short_arm", "long_arm"], choices=sorted(ENV))
    ap.add_argument("--seeds", type=int, nargs="+", default=[101, 102, 103])
    ap.add_argument("--entries", nargs="+", default=list(ENTRIES))
    ap.add_argument("--observers", nargs="+", default=["chart"], choices=list(OBSERVERS),
                    help="state estimates of r0 to run each MPC entry with (default: chart, "
                         "the rows' own)")
    ap.add_argument("--assm-model", default=None, metavar="PATH",
                    help="an aSSM model file (assm-learn's) for the assm-mpc entry instead of "
                         "the shipped one, on the same row (default: the shipped model)")
    args = ap.parse_args(argv)
    if set(args.seeds) & set(range(200, 210)):
        ap.error("seeds 200-209 are the test set")
    for rb in args.robots:
        med = {}
        runs = [(e, o) for e in args.entries for o in args.observers]
        for entry, observer in runs:
            name = entry if observer == "chart" else f"{entry}[{observer}]"
            ise, rej = [], []
            for seed in args.seeds:
                c = make_controller(entry, ENV[rb])
                if args.assm_model and entry == "assm-mpc":
                    c = ASSMMPC(load_model(args.assm_model), c.settings)
                if not isinstance(c, MPC) and observer != args.observers[0]:
                    break                          # no r0 to estimate: run it once
                if isinstance(c, MPC):
                    c.settings = c.settings.replace(observer=observer)
                r = run_episode(c, ENV[rb], seed=seed)
                ise.append(np.inf if r.diverged else r.metrics["ise"])
                rej.append(r.metrics.get("scp_rejected", 0))
            if not ise:
                continue
            med[name] = float(np.median(ise))
            print(f"{rb} | {name} | ISE {' '.join(f'{x:.4g}' for x in ise)} | median "
                  f"{med[name]:.4g} | SCP rejected {rej}", flush=True)
        ref = med.get("assm-mpc")
        for name, m in med.items():
            print(f"median_ise_{rb}_{name}={m:.4g}")
            if ref:
                print(f"ratio_{rb}_{name}={m / ref:.3g}")
        if ref is not None:
            plain = [m for n, m in med.items() if "[" not in n]
            print(f"assm_best_{rb}={int(all(ref <= m for m in plain))}")


if __name__ == "__main__":
    main()
