"""The aSSM's input matrix from the static gains against the calibrated one, on training
seeds only (docs/mpc.md, "The arms' input matrix from their static gains").

    python -m controllers.ssm.probe long_arm -o data/long_arm_s0.npz --seed 0   # the shipped data
    python benchmarks/static_gain_control.py                        # both arms, ~3 min on 2 cores
    python benchmarks/static_gain_control.py --robots trunk         # the trunk: ~3 min of static
                                                                    # gains first, then ~1 min

Per robot, from its probing data file (seed 0, the shipped models' data): the aSSM and its
first order learned with the robot's preset twice, ``control="calibrated"`` (least squares
on each static point's controlled run) and ``control="static"`` (B_i = -A_i V_i^T dy_s/du
from the measured static gains; where the file holds none, as the trunk's, they are
measured here at its static points by ``probing.static_gain``, as ``assm-probe
--gain-step 0.02`` would), each run with its tuned row of ``controllers/mpc/settings.py``
on the robot's ``*-Random-v0`` training seeds (default 101-105). Prints the ISE per seed
[workspace units^2 s], the medians, the origin's B singular values, and ends with
``<robot>_<variant>_static_over_calibrated=`` (median ISE ratio) lines.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent)]

import numpy as np  # noqa: E402
from joblib import Parallel, delayed  # noqa: E402

from controllers.cli import workers  # noqa: E402

ENVS = {"short_arm": "assm_gym/ShortArm-Random-v0", "long_arm": "assm_gym/LongArm-Random-v0",
        "trunk": "assm_gym/Trunk-Random-v0"}


def _episode(path: str, seed: int) -> float:
    from controllers import run_episode
    from controllers.assm_mpc import ASSMMPC
    from controllers.mpc import closed_loop
    from controllers.ssm import load_model
    m = load_model(path)
    r = run_episode(ASSMMPC(m, closed_loop(m.robot_, model=m.variant).settings), ENVS[m.robot_],
                    seed=seed)
    return np.inf if r.diverged else float(r.metrics["ise"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["short_arm", "long_arm"], choices=sorted(ENVS))
    ap.add_argument("--seeds", type=int, nargs="+", default=[101, 102, 103, 104, 105],
                    help="training seeds (default 101-105; 200-209 are the test set)")
    ap.add_argument("--data", default="data", help="folder of <robot>_s0.npz (default data/)")
    ap.add_argument("--n-jobs", type=workers, default=2)
    args = ap.parse_args(argv)
    if set(args.seeds) & set(range(200, 210)):
        ap.error("seeds 200-209 are the test set")
    from assm_gym.robots import make_robot
    from controllers.mpc import closed_loop
    from controllers.ssm import load_dataset
    from controllers.ssm.learning import learn
    from controllers.ssm.probing import static_gain
    heads = []
    with tempfile.TemporaryDirectory() as tmp:
        for robot in args.robots:
            path = Path(args.data) / f"{robot}_s0.npz"
            if not path.is_file():
                ap.error(f"{path} not found; probe it: python -m controllers.ssm.probe {robot} -o {path}")
            data = load_dataset(path)
            if any(d.static_gain is None for d in data.decays):
                print(f"{robot}: measuring the static gains at its {len(data.decays)} static points ...",
                      flush=True)
                r = make_robot(robot, **(data.robot_kwargs or {}))
                for d in data.decays:
                    d.static_gain = static_gain(r, d.u_s, 0.02)
            files = {}
            for control in ("calibrated", "static"):
                for variant in ("adiabatic", "first"):
                    row = closed_loop(robot, model=variant)
                    key = f"{variant}_{row.interpolation}"
                    m = learn(data, [variant], [row.interpolation], control=control)[key]
                    files[control, variant] = str(Path(tmp) / f"{robot}_{control}_{key}.npz")
                    m.save(files[control, variant])
                    if variant == "adiabatic":
                        sv = np.linalg.svd(m.local(m.y_s0_).B, compute_uv=False)
                        print(f"{robot} {control}: origin B singular values "
                              + " ".join(f"{s:.3g}" for s in sv))
            jobs = [(k, s) for k in files for s in args.seeds]
            ises = Parallel(n_jobs=args.n_jobs)(delayed(_episode)(files[k], s) for k, s in jobs)
            med = {}
            for k in files:
                v = [x for (kk, _), x in zip(jobs, ises) if kk == k]
                med[k] = float(np.median(v))
                print(f"{robot} {k[1]:9s} {k[0]:10s} ISE " + " ".join(f"{x:.4g}" for x in v)
                      + f"  median {med[k]:.4g}")
            for variant in ("adiabatic", "first"):
                heads.append(f"{robot}_{variant}_static_over_calibrated="
                             f"{med['static', variant] / med['calibrated', variant]:.3g}")
    for h in heads:
        print(h)
    return 0


if __name__ == "__main__":
    sys.exit(main())
