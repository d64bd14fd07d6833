"""The aSSM MPC against its zeroth order on tracks drawn here on the trunk's bowl.

    python benchmarks/assm_vs_zeroth_bowl.py                 # 12 episodes, ~10 min on 1 core
    python benchmarks/assm_vs_zeroth_bowl.py --input-cost total target   # the paper's cost and the table's

Tracks (none of the seven evaluation tracks; no setting is chosen on them): circles and
five-petal stars (r = r0 (1 + 0.25 cos 5 th)) of radius r0 = 15, 25, 35 mm, one 10 s
revolution, on the sphere z = R - sqrt(R^2 - x^2 - y^2), R = 50 mm (the SphericalRandom
bowl), started on the track. Each runs the 5D aSSM (MIDW) and its zeroth order with the
closed-loop table's "tuned" trunk settings (``--input-cost``: with these input costs
instead; default: the table's own). Printed per
track: ISE (after the first second), the mean z error of the tip against the target
(z_tip - z_target, mm) and the ratio aSSM / zeroth. Headline: the largest and the
median ratio per input cost, and the ratio beyond 25 mm.
"""
from __future__ import annotations

import argparse
import os
from dataclasses import dataclass

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402
from joblib import Parallel, delayed  # noqa: E402

import assm_gym  # noqa: E402,F401
from assm_gym.metrics import ise  # noqa: E402
from assm_gym.tasks import Task  # noqa: E402
from controllers import run_episode  # noqa: E402
from controllers.cli import workers  # noqa: E402
from controllers.assm_mpc import pretrained_mpc  # noqa: E402

ENV = "assm_gym/Trunk-Random-v0"


@dataclass(frozen=True)
class BowlCurve(Task):
    """A closed polar curve on the bowl [mm], traversed once in ``period`` seconds."""

    name, robot, units = "bowl_curve", "trunk", "mm"
    r0: float = 25.0
    petals: int = 0            # 0: a circle
    period: float = 10.0
    R: float = 50.0

    def __post_init__(self):
        object.__setattr__(self, "duration", self.period)

    def _gamma(self, t):
        th = 2 * np.pi * t / self.period
        r = self.r0 * (1 + (0.25 * np.cos(self.petals * th) if self.petals else 0.0))
        x, y = r * np.cos(th), r * np.sin(th)
        # start at the track (the first second is left out of the score anyway)
        z = self.R - np.sqrt(self.R ** 2 - x ** 2 - y ** 2)
        return np.stack([x, y, z], axis=-1)


def _run(variant: str, task: Task, input_cost: str):
    over = {} if input_cost == "table" else {"input_cost": input_cost}
    mpc = pretrained_mpc(robot="trunk", variant=variant, **over)
    r = run_episode(mpc, ENV, seed=0, options={"task": task})
    late = r.t >= 1.0
    return {"ise": ise(r.t[late], r.tips[late], r.targets[late]),
            "z_err": float(np.mean(r.tips[late, 2] - r.targets[late, 2])),
            "failures": r.metrics["solver_failures"]}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--input-cost", nargs="+", default=["table"],
                    help="input costs to compare (default: the table's)")
    ap.add_argument("--radii", type=float, nargs="+", default=[15.0, 25.0, 35.0])
    ap.add_argument("--n-jobs", type=workers, default=1)
    args = ap.parse_args(argv)
    tracks = [BowlCurve(r0=r, petals=p) for r in args.radii for p in (0, 5)]
    jobs = [(v, t, c) for c in args.input_cost for t in tracks for v in ("adiabatic", "zeroth")]
    out = Parallel(n_jobs=args.n_jobs)(delayed(_run)(*j) for j in jobs)
    res = {(j[0], j[1], j[2]): o for j, o in zip(jobs, out)}
    print("input cost | track | aSSM ISE | zeroth ISE | ratio | aSSM z err | zeroth z err [mm]")
    head = {}
    for c in args.input_cost:
        ratios, far = [], []
        for t in tracks:
            a, z = res["adiabatic", t, c], res["zeroth", t, c]
            ratio = a["ise"] / z["ise"]
            ratios.append(ratio)
            if t.r0 > 25:
                far.append(ratio)
            shape = "star" if t.petals else "circle"
            print(f"{c} | {shape} {t.r0:g} mm | {a['ise']:.4g} | {z['ise']:.4g} | {ratio:.3f} | "
                  f"{a['z_err']:+.3f} | {z['z_err']:+.3f}")
        head[f"{c}_max_ratio"] = max(ratios)
        head[f"{c}_median_ratio"] = float(np.median(ratios))
        if far:
            head[f"{c}_beyond_25mm_ratio"] = float(np.max(far))
    for k, v in head.items():
        print(f"assm_over_zeroth_{k}={v:.4g}")


if __name__ == "__main__":
    main()
