"""Closed-loop figures of the linear baselines (Koopman static pregain, TPWL) per track.

    python benchmarks/baselines_closed_loop.py                 # every case, ~15 min on 1 core
    python benchmarks/baselines_closed_loop.py --only Trunk    # cases whose env id has "Trunk"

An evaluation, not a tuning run: koopman-lqr uses its LQR preset (the paper's weights),
koopman-mpc and tpwl the aSSM's row of the closed-loop table ("tuned", chosen on training
tasks), unchanged. Per (env, controller): ISE, ISE relative to the aSSM MPC (the table's
model and settings, run here on the same env and seed) and to zero input, tube fraction,
violation ratio, input components clipped by the env, median / 95th-percentile act() time
[ms], and the highest tip and target z (the paper: TPWL cannot lift the trunk to Pacman's
height). Ends with one ``name=value`` line per (env, controller): its ISE relative to the aSSM.
"""
from __future__ import annotations

import argparse
import os
import time

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import assm_gym  # noqa: E402,F401
from baselines.koopman import koopman_lqr, koopman_mpc  # noqa: E402
from baselines.tpwl import tpwl_mpc  # noqa: E402
from controllers import ZeroInput, run_episode  # noqa: E402

TRACKS = ["DoublePendulum-Track-v0", "Trunk-Figure8-v0", "Trunk-SphericalRandom-v0",
          "Trunk-SphericalRandomFast-v0", "Trunk-Pacman-v0", "Trunk-PacmanObstacles-v0",
          "ShortArm-Trifolium-v0", "LongArm-Spiral-v0"]


def _assm(env_id: str):
    from controllers.assm_mpc import pretrained_mpc
    from controllers.mpc import env_family
    robot, family = env_family(env_id)
    return pretrained_mpc(robot=robot, family=family)


def controllers_for(env_id: str):
    yield "zero-input", lambda: ZeroInput()
    yield "assm-mpc", lambda: _assm(env_id)
    yield "koopman-lqr", lambda: koopman_lqr(env_id)
    yield "koopman-mpc", lambda: koopman_mpc(env_id)
    if "Trunk" in env_id:
        yield "tpwl", lambda: tpwl_mpc(env_id)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="", help="run the cases whose env id contains this")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--controllers", default="",
                    help="comma-separated subset (zero-input, assm-mpc, koopman-lqr, "
                    "koopman-mpc, tpwl); zero-input and assm-mpc always run (the references)")
    args = ap.parse_args(argv)
    keep = {c for c in args.controllers.split(",") if c} | {"zero-input", "assm-mpc"}
    print("env | controller | ISE | rel. aSSM | rel. zero | tube | violations | clipped | "
          "act ms median (p95) | max z (target) | diverged | wall s")
    print("|".join(["---"] * 12))
    headline = {}
    for env in TRACKS:
        if args.only not in env:
            continue
        env_id = f"assm_gym/{env}"
        ise = {}
        for name, make in controllers_for(env_id):
            if args.controllers and name not in keep:
                continue
            t0 = time.perf_counter()
            try:
                r = run_episode(make(), env_id, seed=args.seed)
            except Exception as e:          # a baseline that cannot run here says why
                print(f"{env} | {name} | failed: {type(e).__name__}: {e}")
                continue
            m = r.metrics
            ise[name] = m["ise"]
            rel_a = m["ise"] / ise["assm-mpc"] if "assm-mpc" in ise else float("nan")
            rel_z = m["ise"] / ise["zero-input"]
            print(f"{env} | {name} | {m['ise']:.4g} | {rel_a:.3g} | {rel_z:.3g} | "
                  f"{m['tube_fraction']:.3f} | {m['violation_ratio']:.3f} | {m['n_clipped']} | "
                  f"{m['solve_ms_median']:.2f} ({m['solve_ms_p95']:.2f}) | "
                  f"{r.tips[:, -1].max():.3g} ({r.targets[:, -1].max():.3g}) | {m['diverged']} | "
                  f"{time.perf_counter() - t0:.0f}", flush=True)
            if name not in ("zero-input", "assm-mpc"):
                key = env.rsplit("-v", 1)[0].lower().replace("-", "_")
                headline[f"{key}_{name.replace('-', '_')}_rel_assm_ise"] = rel_a
    for k, v in headline.items():
        print(f"{k}={v:.4g}")


if __name__ == "__main__":
    main()
