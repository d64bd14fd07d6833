"""Closed-loop figures of the aSSM MPC (controllers/assm_mpc.py) per env and model variant.

    python benchmarks/assm_mpc_closed_loop.py                   # every case, ~3 min on 1 core
    python benchmarks/assm_mpc_closed_loop.py --only trunk      # cases whose env id has "Trunk"

Prints, per (env, model file, settings): ISE, ISE relative to zero input (run here on the
same env and seed), RMSE, the median and 95th-percentile act() time [ms] and the SCP
counts (and, with obstacles, the violation ratio and the maximum violation). Settings:
the paper's where it gives them (trunk: horizon 0.02 s, 0.05 s with obstacles, Qz = I,
Ru = 1e-3 I; short arm: 0.1 s, Qz = 10 I, Ru = 0.8 I) and the tuned ones beside them.
"""
from __future__ import annotations

import argparse
import os
import time

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import assm_gym  # noqa: E402,F401
from controllers import ZeroInput, load_pretrained, run_episode  # noqa: E402
from controllers.assm_mpc import ASSMMPC  # noqa: E402

PENDULUM = dict(horizon=10, Qz=10.0, Ru=1e-2, input_cost="target")
TRUNK_PAPER = dict(horizon=2, Qz=1.0, Ru=1e-3)
TRUNK = dict(horizon=2, Qz=1.0, Ru=1e-5)
TRUNK_OBSTACLES = dict(horizon=5, Qz=1.0, Ru=1e-5)     # the paper's 0.05 s with obstacles
ARM_PAPER = dict(horizon=5, Qz=10.0, Ru=0.8)
ARM = dict(horizon=5, Qz=10.0, Ru=1e-3)

CASES = [
    ("assm_gym/DoublePendulum-Track-v0", "double_pendulum", "adiabatic", "qpr", PENDULUM),
    ("assm_gym/DoublePendulum-Track-v0", "double_pendulum", "adiabatic", "midw", PENDULUM),
    ("assm_gym/DoublePendulum-Track-v0", "double_pendulum", "first", "qpr", PENDULUM),
    ("assm_gym/DoublePendulum-Track-v0", "double_pendulum", "zeroth", "qpr", PENDULUM),
    ("assm_gym/Trunk-Figure8-v0", "trunk_5d", "adiabatic", "midw", TRUNK_PAPER),
    ("assm_gym/Trunk-Figure8-v0", "trunk_5d", "adiabatic", "qpr", TRUNK_PAPER),
    ("assm_gym/Trunk-Figure8-v0", "trunk_5d", "adiabatic", "midw", TRUNK),
    ("assm_gym/Trunk-Figure8-v0", "trunk_5d", "adiabatic", "qpr", TRUNK),
    ("assm_gym/Trunk-Figure8-v0", "trunk_5d", "first", "qpr", TRUNK),
    ("assm_gym/Trunk-Figure8-v0", "trunk_5d", "zeroth", "qpr", TRUNK),
    ("assm_gym/Trunk-Figure8-v0", "trunk_4d", "adiabatic", "midw", TRUNK),
    ("assm_gym/Trunk-Figure8-v0", "trunk_4d", "adiabatic", "qpr", TRUNK),
    ("assm_gym/Trunk-PacmanObstacles-v0", "trunk_5d", "adiabatic", "midw", TRUNK_OBSTACLES),
    ("assm_gym/Trunk-PacmanObstacles-v0", "trunk_5d", "adiabatic", "midw",
     dict(TRUNK_OBSTACLES, obstacles=False)),
    ("assm_gym/Trunk-PacmanObstacles-v0", "trunk_5d", "adiabatic", "midw",
     dict(TRUNK_OBSTACLES, obstacle_margin=0.5)),
    ("assm_gym/Trunk-PacmanObstacles-v0", "trunk_5d", "adiabatic", "qpr", TRUNK_OBSTACLES),
    ("assm_gym/Trunk-PacmanObstacles-v0", "trunk_5d", "zeroth", "qpr", TRUNK_OBSTACLES),
    ("assm_gym/ShortArm-Trifolium-v0", "short_arm_4d", "adiabatic", "qpr", ARM_PAPER),
    ("assm_gym/ShortArm-Trifolium-v0", "short_arm_4d", "adiabatic", "qpr", ARM),
    ("assm_gym/ShortArm-Trifolium-v0", "short_arm_4d", "adiabatic", "midw", ARM),
    ("assm_gym/ShortArm-Trifolium-v0", "short_arm_4d", "zeroth", "qpr", ARM),
]


def _key(env: str, robot: str, variant: str, interp: str, kw: dict) -> str:
    """name of a case's headline line, e.g. trunk_figure8_trunk_5d_adiabatic_midw_rel_ise"""
    tag = {id(TRUNK_PAPER): "_paper", id(ARM_PAPER): "_paper"}.get(id(kw), "")
    if kw.get("obstacles") is False:
        tag = "_no_obstacles"
    elif kw.get("obstacle_margin"):
        tag = "_margin"
    name = env.split("/")[-1].rsplit("-v", 1)[0].lower().replace("-", "_")
    model = robot + "_" + variant + ("" if variant == "zeroth" else "_" + interp)
    return f"{name}_{model}{tag}_rel_ise"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="", help="run the cases whose env id contains this")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    zero, headline = {}, {}
    print("env | model | settings | ISE | rel. zero input | RMSE | act ms median (p95) | "
          "QPs / rejected / failed | wall s")
    for env, robot, variant, interp, kw in CASES:
        if args.only.lower() not in env.lower():
            continue
        if env not in zero:
            zero[env] = run_episode(ZeroInput(), env, seed=args.seed).metrics["ise"]
            print(f"{env} | zero input | - | {zero[env]:.4g} | 1 | - | - | - | -", flush=True)
        model = load_pretrained(robot, variant, interp)
        mpc = ASSMMPC(model, **kw)
        t0 = time.perf_counter()
        r = run_episode(mpc, env, seed=args.seed)
        m, st = r.metrics, mpc.stats
        label = f"{robot} {variant}" + ("" if variant == "zeroth" else f" {interp}")
        viol = (f" | violation ratio {m['violation_ratio']:.4f}, max {m['max_violation']:.3g}"
                if r.task.obstacles else "")
        print(f"{env} | {label} | {kw} | {m['ise']:.4g} | {m['ise'] / zero[env]:.4f} | "
              f"{m['rmse']:.4g} | {r.solve_ms.median:.2f} ({r.solve_ms.p95:.2f}) | "
              f"{st['qp_solves']} / {st['rejected']} / {st['failed']}"
              f"{' DIVERGED' if r.diverged else ''} | {time.perf_counter() - t0:.1f}{viol}", flush=True)
        headline[_key(env, robot, variant, interp, kw)] = m["ise"] / zero[env]
    for k, v in headline.items():           # ISE relative to zero input, one per case
        print(f"{k}={v:.4g}")


if __name__ == "__main__":
    main()
