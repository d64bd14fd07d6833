"""Which part of the aSSM is off? Each SSM variant against the Koopman model, per robot,
on training tasks only (issue 19, item 1).

    python benchmarks/model_vs_koopman.py                       # both arms, ~4 min on 1 core
    python benchmarks/model_vs_koopman.py --robots short_arm long_arm double_pendulum
        # benchmarks/results/model_vs_koopman.txt (~6 min; the pendulum's model observes its
        # whole phase space: EpisodeResult.observables)
    python benchmarks/model_vs_koopman.py --robots short_arm --seeds 101 102 103
    python benchmarks/model_vs_koopman.py --robots trunk --family planar --seeds 101 102 103

For each robot, the models of its closed-loop row (``controllers/mpc/settings.py``): the
aSSM, its first and zeroth orders, and the Koopman model (``baselines/koopman.py``), all
seen through the MPC core's planning-model protocol, as the MPC uses them:

- **k-step tip error** [workspace units], k = 0 .. the row's horizon N: from each start
  step, the model is localised on the observed history (the local model frozen there and
  r0, the MPC's own step), rolled out under the recorded inputs, and its tip compared
  with the recorded tip. k = 0 is the tip the model gives at r0 (the chart and the lift of
  the observed delay vector, before any prediction); "offset-corrected" shifts every
  predicted tip by that k = 0 error (what ``tip_offset=True`` gives the MPC's cost);
  "hold" is the error of predicting no motion. Along closed-loop episodes (the row's aSSM
  MPC on ``*-Random-v0`` training seeds: the MPC's own use of the model) and open loop
  (a fresh random-input response about the origin, |u_d| <= half the input box's half
  range, knots as the probing's controlled runs).
- **best start** (closed loop): the same k-step errors from the start state r0* that
  fits the recorded tips k = 0 .. N best (least squares over r0, the local model and the
  recorded inputs as above): a bound no state estimate can beat (it sees the future). If
  its errors stay far above Koopman's, the defect is in the reduced dynamics or the input
  map over the horizon, not in r0.
- **static map**: the tip the simulator holds (``Robot.static_tip``) at the model's
  static input for a target (the aSSM's u_s(q), Koopman's G z), 8 targets per training
  track, as a share of the target's distance from rest (median, max).
- **steady-state gain** d tip / du: the local model's -H A^-1 B at those static inputs
  against the simulator's finite difference (``Robot.static_jacobian``), relative
  Frobenius error (median).
- **QP and SCP** of the closed-loop episodes: the median condition number of the
  condensed QP Hessian over the horizon (scaled inputs, along the recorded inputs), the
  SCP steps GuSTO rejected, failed subproblems, the share of input components at a bound.

Seeds 200-209 (the test set) and the evaluation tracks are refused. Ends with name=value
lines per (robot, model), one ``part_<part>_<robot>=`` per part of the aSSM, its measure
over its threshold (above 1: off), and ``verdict_<robot>=`` listing the parts that are
off, worst first. The thresholds: chart_lift, the closed loop's k = 0 error over the
tip's one-step motion (the model's tip at r0 further off than the tip moves in a step);
one_step_velocity, the offset-corrected k = 1 error over twice Koopman's;
best_start_prediction, the best start's k = N error over 1.5 times Koopman's offset-corrected
one (above 1: no observer can close the gap);
horizon_prediction, the offset-corrected k = N error over 1.5 times Koopman's;
open_loop_prediction, the open loop's k = N error over twice Koopman's; static_map, the
median static-map error over twice Koopman's; scp_rejections, rejected SCP steps per
episode; qp_conditioning, the condition number over 1e6.
"""
from __future__ import annotations

import argparse
import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

import assm_gym  # noqa: E402,F401
from assm_gym.robots import make_robot  # noqa: E402
from baselines.koopman import load_koopman  # noqa: E402
from controllers import load_pretrained, run_episode  # noqa: E402
from controllers.assm_mpc import ASSMMPC, SSMPlanningModel  # noqa: E402
from controllers.mpc import closed_loop  # noqa: E402
from controllers.mpc.model import backward_euler, fit_start, rollout  # noqa: E402
from controllers.ssm.probing import preset  # noqa: E402
from controllers.ssm.validate import controlled_test_run  # noqa: E402

ENV = {"short_arm": "assm_gym/ShortArm-Random-v0", "long_arm": "assm_gym/LongArm-Random-v0",
       "double_pendulum": "assm_gym/DoublePendulum-Random-v0", "trunk": "assm_gym/Trunk-Random-v0"}
TEST_SEEDS = range(200, 210)
VARIANTS = ("adiabatic", "first", "zeroth")


def models_of(robot: str, family: str = "free") -> dict:
    """The row's three SSM variants (as planning models) and the Koopman model."""
    rows = {v: closed_loop(robot, family, model=v) for v in VARIANTS}   # each variant's interpolation
    out = {v: SSMPlanningModel(load_pretrained(r.recipe, v, r.interpolation)) for v, r in rows.items()}
    out["koopman"] = load_koopman(robot)
    return out


def _history(obs, t: int, n: int) -> np.ndarray:
    h = obs[max(0, t + 1 - n):t + 1]
    return np.concatenate([np.repeat(h[:1], n - len(h), 0), h]) if len(h) < n else h


def kstep_errors(pm, obs, U, dt: float, N: int, qp=None, stride: int = 5, axes=None) -> dict:
    """Mean tip errors (N + 1,) of ``pm``'s k-step predictions along (obs, U): raw, offset-
    corrected and hold (obs (T + 1, n_obs): what the controller saw, the tip its first n_w
    columns, ``EpisodeResult.observables``), over the workspace ``axes`` (default all; the best start fits every
    axis); and, with ``qp = (Qz, Ru, S)`` (scalar weights, the input scale
    S (n_u,) of the QP's variables u = u_c + S v), the median condition number of the
    condensed QP Hessian Qz G^T G + Ru S^2 over the horizon (G: the inputs' effect on
    the tips, backward Euler along the roll-out)."""
    starts = np.arange(0, len(U) - N, stride)
    raw, corr, hold, cond, best = [], [], [], [], []
    ax = slice(None) if axes is None else list(axes)
    w = U.shape[1]
    for t in starts:
        loc, r0 = pm.localise(_history(obs, t, pm.n_history), None)
        rs = rollout(loc, r0, U[t:t + N], dt)
        if not np.all(np.isfinite(rs)) or np.max(np.abs(rs)) > 1e12:
            raw.append(np.full(N + 1, np.inf))
            corr.append(np.full(N + 1, np.inf))
            continue
        lin = loc.linearise(rs, np.concatenate([U[t:t + 1], U[t:t + N]]))
        z = np.einsum("nij,nj->ni", lin.H, rs) + lin.g
        zt = obs[t:t + N + 1, :z.shape[1]]
        raw.append(np.linalg.norm((z - zt)[:, ax], axis=1))
        corr.append(np.linalg.norm((z - z[:1] + zt[:1] - zt)[:, ax], axis=1))
        hold.append(np.linalg.norm((zt[:1] - zt)[:, ax], axis=1))
        best.append(_best_start_errors(loc, rs[0], U[t:t + N], zt, dt, axes))
        # condensed QP: tips over the horizon as a linear map of the inputs (backward Euler)
        Ad, Bd, _ = backward_euler(lin.A[1:], lin.B[1:], lin.c[1:], dt)
        G = np.zeros((N, z.shape[1], N, w))
        for j in range(N):
            x = Bd[j]
            for k in range(j, N):
                if k > j:
                    x = Ad[k] @ x
                G[k, :, j] = lin.H[k + 1] @ x
        if qp is not None:
            Qz, Ru, S = qp
            G = G.reshape(N * z.shape[1], N * w) * np.tile(S, N)
            cond.append(np.linalg.cond(Qz * G.T @ G + Ru * np.diag(np.tile(S ** 2, N))))
    return {"raw": np.mean(raw, 0), "corrected": np.mean(corr, 0), "hold": np.mean(hold, 0),
            "best": np.mean(best, 0) if best else np.full(N + 1, np.nan),
            "cond": float(np.median(cond)) if cond else float("nan")}


def _best_start_errors(loc, r0, U, zt, dt: float, axes=None) -> np.ndarray:
    """Tip errors (N + 1,) over ``axes`` (default all) of the roll-out under U (N, n_u) from
    the start state that fits the recorded tips zt (N + 1, n_w) best (least squares from r0)."""
    _, z = fit_start(loc, r0, U, zt, dt, tol=1e-12)
    e = np.where(np.isfinite(z), z - zt, 1e6)
    return np.linalg.norm(e if axes is None else e[:, list(axes)], axis=1)


def static_checks(robot, pm, targets, axes=None) -> dict:
    """Static-map error shares (over ``axes``, default all) and steady-state gain errors at
    the model's static inputs."""
    rest = robot.static_tip(np.zeros(robot.n_u))
    ax = slice(None) if axes is None else list(axes)
    maps, gains = [], []
    for z in targets:
        u = np.clip(pm.static_inputs(z[None])[0], robot.u_low, robot.u_high)
        maps.append(np.linalg.norm((robot.static_tip(u) - z)[ax])
                    / max(np.linalg.norm((z - rest)[ax]), 1e-12))
        with robot.preserved():
            robot.state = robot.equilibrium(u)
            o = robot.observable()
        loc, r0 = pm.localise(np.tile(o, (pm.n_history, 1)), None)
        lin = loc.linearise(np.asarray(r0, float)[None], u[None])
        Gm = -lin.H[0] @ np.linalg.solve(lin.A[0], lin.B[0])
        Gs = robot.static_jacobian(u)
        gains.append(np.linalg.norm(Gm - Gs) / np.linalg.norm(Gs))
    return {"map_med": float(np.median(maps)), "map_max": float(np.max(maps)),
            "gain_med": float(np.median(gains))}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["short_arm", "long_arm"], choices=sorted(ENV))
    ap.add_argument("--seeds", type=int, nargs="+", default=[101, 102])
    ap.add_argument("--open-loop-s", type=float, default=10.0, help="open-loop run length [s]")
    ap.add_argument("--family", choices=("free", "planar"), default="free",
                    help="the task family (default free: the robot's *-Random-v0 tracks); "
                         "planar (trunk only): the sweep's planar training tracks, "
                         "mpc_sweep.PlanarBowl (x-y scored, z = 0), at the planar row, every "
                         "error over x-y only")
    args = ap.parse_args(argv)
    if set(args.seeds) & set(TEST_SEEDS):
        ap.error("seeds 200-209 are the test set: nothing is diagnosed or chosen on them")
    if args.family == "planar" and set(args.robots) != {"trunk"}:
        ap.error("the planar family exists for the trunk only: --robots trunk")
    axes = (0, 1) if args.family == "planar" else None
    if axes is not None:
        from mpc_sweep import PlanarBowl    # the sweep's planar training tracks
    for rb in args.robots:
        row, models, robot = closed_loop(rb, args.family), models_of(rb, args.family), make_robot(rb)
        N, dt, c = int(row.settings.cost.horizon), robot.dt, row.settings.cost
        qp = (float(c.Qz), float(c.Ru), 0.5 * np.asarray(robot.u_high - robot.u_low, float))
        cl = {m: [] for m in models}
        sol = {"scp_rejected": [], "solver_failures": [], "at_bound": [], "ise": []}
        targets = []
        for seed in args.seeds:
            mpc = ASSMMPC(models["adiabatic"].ssm, row.settings)
            r = (run_episode(mpc, ENV[rb], seed=seed) if axes is None else
                 run_episode(mpc, ENV[rb], seed=0, options={"task": PlanarBowl(seed, n_cells=4)}))
            for k in ("scp_rejected", "solver_failures", "ise"):
                sol[k].append(r.metrics[k])
            sol["at_bound"].append(float(np.mean(np.isclose(r.inputs, robot.u_low)
                                                  | np.isclose(r.inputs, robot.u_high))))
            for m, pm in models.items():
                cl[m].append(kstep_errors(pm, r.observables, r.inputs, dt, N, qp, axes=axes))
            targets += list(np.asarray(r.task(np.linspace(0.1, r.task.duration, 8)), float))
        p = preset(rb)
        delta = 0.5 * np.asarray(robot.u_high - robot.u_low) / 2
        ol_run = controlled_test_run(robot, args.open_loop_s, delta, p["knot_dt"], seed=7)
        print(f"== {rb} ({args.family}): horizon N = {N}, seeds {args.seeds}; aSSM MPC ISE "
              f"{' '.join(f'{x:.4g}' for x in sol['ise'])}, SCP rejected {sol['scp_rejected']}, "
              f"failed {sol['solver_failures']}, inputs at a bound "
              f"{' '.join(f'{x:.2f}' for x in sol['at_bound'])}")
        print("model | closed loop k=0, 1, N raw | offset-corrected k=1, N | hold k=1, N | "
              "best start k=0, 1, N | open loop k=0, 1, N raw | corrected k=N | QP cond | "
              "static map med, max | gain err")
        res = {}
        for m, pm in models.items():
            c = {k: np.mean([e[k] for e in cl[m]], 0) for k in ("raw", "corrected", "hold", "best")}
            ol = kstep_errors(pm, ol_run.obs, ol_run.u, dt, N, axes=axes)
            st = static_checks(robot, pm, targets, axes)
            cond = float(np.median([e["cond"] for e in cl[m]]))
            res[m] = dict(k0=c["raw"][0], k1=c["raw"][1], kN=c["raw"][N], k1c=c["corrected"][1],
                          kNc=c["corrected"][N], hold1=c["hold"][1], holdN=c["hold"][N],
                          best0=c["best"][0], best1=c["best"][1], bestN=c["best"][N],
                          ol_k0=ol["raw"][0], ol_kN=ol["raw"][N], ol_kNc=ol["corrected"][N],
                          cond=cond, **st)
            x = res[m]
            print(f"{m} | {x['k0']:.2e} {x['k1']:.2e} {x['kN']:.2e} | {x['k1c']:.2e} "
                  f"{x['kNc']:.2e} | {x['hold1']:.2e} {x['holdN']:.2e} | {x['best0']:.2e} "
                  f"{x['best1']:.2e} {x['bestN']:.2e} | {x['ol_k0']:.2e} "
                  f"{ol['raw'][1]:.2e} {x['ol_kN']:.2e} | {x['ol_kNc']:.2e} | {cond:.3g} | "
                  f"{x['map_med']:.3f} {x['map_max']:.3f} | {x['gain_med']:.3f}")
        a, kp = res["adiabatic"], res["koopman"]
        # each part's measure against its threshold (> 1: that part is off), see THRESHOLDS
        n_ep = len(args.seeds)
        parts = {"chart_lift": a["k0"] / a["hold1"],
                 "one_step_velocity": a["k1c"] / (2 * kp["k1c"]),
                 "horizon_prediction": a["kNc"] / (1.5 * kp["kNc"]),
                 "best_start_prediction": a["bestN"] / (1.5 * kp["kNc"]),
                 "open_loop_prediction": a["ol_kNc"] / (2 * kp["ol_kNc"]),
                 "static_map": a["map_med"] / (2 * kp["map_med"]),
                 "scp_rejections": float(np.sum(sol["scp_rejected"])) / n_ep,
                 "qp_conditioning": a["cond"] / 1e6}
        for m, x in res.items():
            for k, v in x.items():
                print(f"{k}_{rb}_{m}={v:.4g}")
        print(f"scp_rejected_{rb}={int(np.sum(sol['scp_rejected']))}")
        for k, v in parts.items():
            print(f"part_{k}_{rb}={v:.3g}")
        off = sorted((k for k, v in parts.items() if not v <= 1), key=lambda k: -parts[k])
        print(f"verdict_{rb}={','.join(off) or 'none'}")


if __name__ == "__main__":
    main()
