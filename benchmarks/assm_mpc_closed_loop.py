"""Closed-loop figures of the aSSM MPC per evaluation track and model variant.

    python benchmarks/assm_mpc_closed_loop.py                   # every case, ~10 min on 1 core
    python benchmarks/assm_mpc_closed_loop.py --only Trunk      # cases whose env id has "Trunk"

An evaluation, not a tuning run: every setting comes from the closed-loop table
(controllers/mpc/settings.py: "tuned", chosen on training tasks by
benchmarks/mpc_sweep.py, and the paper's settings, the "paper" preset, beside it).
Prints, per (env, model, preset): ISE, ISE relative to zero input (run here on the same env and seed) and
to the aSSM, RMSE, the median and 95th-percentile act() time [ms], the solver counts
and, with obstacles, the violation ratio and the maximum violation.
"""
from __future__ import annotations

import argparse
import os
import time

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import assm_gym  # noqa: E402,F401
from controllers import ZeroInput, run_episode  # noqa: E402
from controllers.assm_mpc import pretrained_mpc  # noqa: E402
from controllers.mpc import env_family  # noqa: E402

TRACKS = ["DoublePendulum-Track-v0", "Trunk-Figure8-v0", "Trunk-SphericalRandom-v0",
          "Trunk-SphericalRandomFast-v0", "Trunk-Pacman-v0", "Trunk-PacmanObstacles-v0",
          "ShortArm-Trifolium-v0", "LongArm-Spiral-v0"]
# (variant, recipe or None for the table's, preset)
VARIANTS = [("adiabatic", None, "tuned"), ("first", None, "tuned"), ("zeroth", None, "tuned"),
            ("adiabatic", None, "paper")]
EXTRA = {"Trunk-Figure8-v0": [("adiabatic", "trunk_4d", "tuned")]}


def cases():
    for env in TRACKS:
        robot, family = env_family(env)
        for variant, recipe, preset in VARIANTS + EXTRA.get(env, []):
            yield f"assm_gym/{env}", robot, family, variant, recipe, preset


def _key(env: str, variant: str, recipe, preset: str) -> str:
    """name of a case's headline line, e.g. trunk_figure8_adiabatic_tuned_rel_ise"""
    name = env.split("/")[-1].rsplit("-v", 1)[0].lower().replace("-", "_")
    model = variant + (f"_{recipe}" if recipe else "")
    return f"{name}_{model}_{preset}_rel_ise"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="", help="run the cases whose env id contains this")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    zero, assm, headline = {}, {}, {}
    print("env | model | preset | ISE | rel. zero input | rel. aSSM | RMSE | act ms median (p95) | "
          "QPs / rejected / failed / softened | wall s")
    for env, robot, family, variant, recipe, preset in cases():
        if args.only.lower() not in env.lower():
            continue
        if env not in zero:
            zero[env] = run_episode(ZeroInput(), env, seed=args.seed).metrics["ise"]
            print(f"{env} | zero input | - | {zero[env]:.4g} | 1 | - | - | - | - | -", flush=True)
        mpc = pretrained_mpc(recipe, variant, robot=robot, family=family, preset=preset)
        t0 = time.perf_counter()
        r = run_episode(mpc, env, seed=args.seed)
        m, st = r.metrics, mpc.stats
        if (variant, recipe, preset) == ("adiabatic", None, "tuned"):
            assm[env] = m["ise"]
        rel_assm = m["ise"] / assm[env] if env in assm else float("nan")
        label = variant + (f" ({recipe})" if recipe else "")
        viol = (f" | violation ratio {m['violation_ratio']:.4f}, max {m['max_violation']:.3g}"
                if r.task.obstacles else "")
        print(f"{env} | {label} | {preset} | {m['ise']:.4g} | {m['ise'] / zero[env]:.4f} | "
              f"{rel_assm:.3f} | {m['rmse']:.4g} | {r.solve_ms.median:.2f} ({r.solve_ms.p95:.2f}) | "
              f"{st['qp_solves']} / {st['rejected']} / {st['failed']} / {st['obstacle_softened']}"
              f"{' DIVERGED' if r.diverged else ''} | {time.perf_counter() - t0:.1f}{viol}", flush=True)
        headline[_key(env, variant, recipe, preset)] = m["ise"] / zero[env]
    for k, v in headline.items():           # ISE relative to zero input, one per case
        print(f"{k}={v:.4g}")


if __name__ == "__main__":
    main()
