"""The long arm's reduced models side by side (issue 26, item 4): 4D as shipped (SVD
chart), and 4D, 6D, 8D with the chart chosen by spectrum (``--tangent spectral``), all
from one probing data file.

    python -m controllers.ssm.probe long_arm -o data/long_arm_s0.npz --seed 0   # ~1.5 min
    python benchmarks/long_arm_models.py                      # ~2 min on 1 core (4D to 8D)
    python benchmarks/long_arm_models.py --closed-loop 101    # + the aSSM MPC on a training seed

Per model:

- the test-decay NMTE over the static points (mean, median, max) [%];
- the origin spectrum against the simulator's own modes (``benchmarks/arm_modes.py``: the
  rest state's first and second bending pairs, identified from the whole centreline), as
  the relative distance of the nearest learned eigenvalue to each;
- forced-response errors on two fresh random-input runs about rest (|u_d| <= 10 N m,
  knots every 0.5 s, as the probing's runs, and every 0.1 s, as an MPC's inputs vary),
  through the MPC's own protocol (``benchmarks/model_vs_koopman.py:kstep_errors``, the row's
  horizon N = 5): the tip at r0 (k = 0, the chart and lift), the offset-corrected k = 1 and
  k = N errors [mm], beside holding the tip still and the Koopman model;
- the best-start k = N error [mm] (the roll-out from the start state that fits the
  recorded tips best: ``model_vs_koopman.py``'s bound no observer beats) on the fast run,
  and with ``--best-start SEED ...`` along the shipped aSSM MPC's closed loops on those
  training seeds (the windows of ``model_vs_koopman.py``'s criterion; ``--horizons K ...``
  over other horizons too: a fit of 3 (N + 1) tip coordinates by d unknowns nears an
  interpolation for large d and short N);
- with ``--window-fit M``: the k = N error from the start state fitted to the *past* M
  steps' tips (``window_errors``: what an observer that fits the past, such as the
  moving-horizon one, can give the MPC), on the fast run and along the ``--best-start``
  closed loops;
- with ``--closed-loop SEED ...``: the aSSM MPC with the long arm's row
  (``controllers/mpc/settings.py``: its settings and its interpolation; ``--observer``
  and ``--observer-window`` change its estimate of r0, ``--Ru``, ``--Rdu`` and
  ``--input-cost`` its cost) on ``LongArm-Random-v0`` at those training seeds [m^2 s].

Experiments beside the package's learning: ``--spectral-chart orthogonal`` projects the
delay vectors orthogonally onto the kept modes' right eigenvectors instead of along the
other modes (controllers/ssm/tangent.py says why the package does the latter),
``--forcing interpolated`` interpolates the static inputs instead of the Taylor forcing,
``--control calibrated`` takes the least-squares input matrices instead of the static-gain
ones, ``--start manifold`` takes r0 as the nearest point of the learned manifold to the
delay vector (``ManifoldStart``) instead of the chart's. The result files
``benchmarks/results/long_arm_models_{first,13d,mhe,n160,orthogonal,orthogonal_interp}.txt``
were written before the arms took the static-gain input matrix, by the code and data of
then: today's code does not print them again to the digit, not even with ``--control
calibrated`` (docs/mpc.md cites each with its command; the 160-point data file of
``--data data/long_arm_n160.npz`` holds no static gains: give it ``--control calibrated``).

Ends with ``name=value`` lines: ``<model>_test_nmte``, ``<model>_mode1_err``,
``<model>_mode2_err`` (relative; 1 where the model holds no such pair),
``<model>_k5_fast_mm``, ``<model>_best_fast_mm``, ``koopman_k5_fast_mm``,
``koopman_best_fast_mm``, ``hold_k5_fast_mm``, with ``--best-start`` ``<model>_best_cl_mm``
and ``koopman_best_cl_mm`` (``..._best_cl_<K>_mm`` for the other ``--horizons``), with
``--window-fit`` ``<model>_window_fast_mm`` (and ``_window_cl_mm`` with ``--best-start``;
the same for koopman), and with closed loops
``<model>_ise`` and ``<model>_best_own_mm`` (the best-start error along the model's own
closed loops).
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
sys.path[:0] = [str(HERE.parent), str(HERE)]

import numpy as np  # noqa: E402

import assm_gym  # noqa: E402,F401
from arm_modes import euler_bernoulli, modes, pulse_responses  # noqa: E402
from assm_gym.robots import make_robot  # noqa: E402
from baselines.koopman import load_koopman  # noqa: E402
from controllers import load_pretrained, run_episode  # noqa: E402
from controllers.assm_mpc import ASSMMPC, SSMPlanningModel  # noqa: E402
from controllers.cli import at_least  # noqa: E402
from controllers.mpc import closed_loop  # noqa: E402
from controllers.mpc.controller import OBSERVERS  # noqa: E402
from controllers.mpc.model import fit_start, tips_along  # noqa: E402
from controllers.ssm import load_dataset, load_model  # noqa: E402
from controllers.ssm.learning import learn  # noqa: E402
from controllers.ssm.validate import controlled_test_run  # noqa: E402
from model_vs_koopman import _history, kstep_errors  # noqa: E402

ENV = "assm_gym/LongArm-Random-v0"
# name -> learning settings over the preset (the 8D chart: 6 copies, 18 >= 2 d + 1 entries)
MODELS = {
    "4d_svd": {},
    "4d_spectral": dict(tangent="spectral", n_copies=6),
    "6d_spectral": dict(dim=6, tangent="spectral", n_copies=6),
    "8d_spectral": dict(dim=8, tangent="spectral", n_copies=6),
    # three bending pairs in both planes and the slowest real mode the spectral fit finds
    # among them (d = 12 would split the third pair): 9 copies, 27 >= 2 d + 1 entries
    "13d_spectral": dict(dim=13, tangent="spectral", n_copies=9),
}


class ManifoldStart(SSMPlanningModel):
    """r0 the nearest point of the local model's manifold y_s + W phi_w(r) to the delay
    vector (least squares over every entry, a few Gauss-Newton steps from the chart's r):
    an experiment on the start state, not a package option."""

    def localise(self, history, spec):
        loc, r = super().localise(history, spec)
        y = self.ssm.delay_vector(history)
        r0 = r
        for _ in range(10):
            J = np.einsum("pm,mk->pk", loc.W, loc._ev_w.jacobian(r))
            step = np.linalg.lstsq(J, y - loc.lift(r), rcond=None)[0]
            r = r + step
            if not np.all(np.isfinite(r)):
                return loc, r0
            if np.linalg.norm(step) <= 1e-10 * max(1.0, np.linalg.norm(r)):
                break
        return loc, r


def window_errors(pm, obs, U, dt: float, N: int, M: int, stride: int = 5) -> tuple[float, float]:
    """What an observer that fits the past can do (the moving-horizon estimate's bound): at
    every ``stride``-th step t, the start state of the window t - M .. t whose tips fit the
    recorded ones best (from ``pm``'s r0 at t - M), rolled on under the recorded inputs for N
    steps by the same local model. (median window fit error, mean tip error N steps after t) [m]."""
    fits, errs = [], []
    for t in range(M, len(U) - N, stride):
        loc, r0 = pm.localise(_history(obs, t - M, pm.n_history), None)
        rs, z = fit_start(loc, r0, U[t - M:t], obs[t - M:t + 1, :pm.n_w], dt)
        fits.append(np.mean(np.linalg.norm(z - obs[t - M:t + 1, :pm.n_w], axis=1)))
        _, z = tips_along(loc, rs[-1], U[t:t + N], dt)
        errs.append(np.linalg.norm(z[-1] - obs[t + N, :pm.n_w]))
    return float(np.median(fits)), float(np.mean(errs))


def check_args(ap, data: str, seeds) -> None:
    """Refuse (``ap.error``) test seeds 200-209 among ``seeds`` and a missing probing file."""
    if set(seeds) & set(range(200, 210)):
        ap.error("seeds 200-209 are the test set")
    if not Path(data).is_file():
        ap.error(f"{data} not found; probe it first: python -m controllers.ssm.probe long_arm "
                 f"-o {data} --seed 0")


def simulator_pairs(robot) -> list[complex]:
    """The rest state's first and second bending pairs [1/s] (benchmarks/arm_modes.py)."""
    lam, _, _ = modes(pulse_responses(robot, np.zeros(robot.n_u), 0.02, 8.0), robot.dt)
    return [complex(lam[np.argmin(np.abs(lam.imag - w))]) for w in euler_bernoulli(robot.spec)[:2]]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="data/long_arm_s0.npz", help="probing data file (default data/long_arm_s0.npz)")
    ap.add_argument("--closed-loop", type=int, nargs="*", default=[], metavar="SEED",
                    help="training seeds of LongArm-Random-v0 to run the aSSM MPC on (default none)")
    ap.add_argument("--best-start", type=int, nargs="*", default=[], metavar="SEED",
                    help="training seeds of LongArm-Random-v0 along whose shipped aSSM MPC "
                         "episodes each model's best-start error is measured (default none)")
    ap.add_argument("--horizons", type=at_least(1), nargs="+", default=None, metavar="K",
                    help="the --best-start errors over these horizons [steps] (default: the "
                         "row's N = 5)")
    ap.add_argument("--window-fit", type=at_least(1), default=None, metavar="M",
                    help="also the errors N steps on from the start state fitted to the past M "
                         "steps (window_errors), on the fast run and along the --best-start "
                         "closed loops (default off)")
    ap.add_argument("--models", nargs="+", default=list(MODELS)[:4], choices=list(MODELS),
                    help="the models (default: " + " ".join(list(MODELS)[:4]) + "; 13d_spectral "
                         "takes about 5 min more)")
    ap.add_argument("--spectral-chart", choices=("modal", "orthogonal"), default="modal",
                    help="an experiment on the spectral models' chart: 'modal' (the package's, "
                         "the kept modes' left eigenvectors) or 'orthogonal' (the orthogonal "
                         "projection onto their right eigenvectors' span; default modal)")
    ap.add_argument("--forcing", choices=("taylor", "interpolated"), default=None,
                    help="the aSSM's static-input forcing (default: the preset's, taylor)")
    ap.add_argument("--alignment", choices=("global", "procrustes"), default=None,
                    help="the static points' charts: the origin's at every point (global, the "
                         "preset's) or each point's own, rotated onto the origin's (procrustes)")
    ap.add_argument("--control", choices=("calibrated", "static"), default=None,
                    help="the static points' input matrices (default: the preset's, static)")
    ap.add_argument("--Ru", type=float, default=None, help="the closed loop's Ru (default: the row's)")
    ap.add_argument("--Rdu", type=float, default=None,
                    help="the closed loop's input-rate weight Rdu (default: the row's, 0)")
    ap.add_argument("--start", choices=("chart", "manifold"), default="chart",
                    help="an experiment on r0: the model's chart (the package's) or the nearest "
                         "point of the learned manifold to the delay vector (Gauss-Newton from "
                         "the chart; default chart)")
    ap.add_argument("--input-cost", choices=("total", "target"), default=None,
                    help="the closed loop's input cost (default: the row's)")
    ap.add_argument("--observer", choices=OBSERVERS, default=None,
                    help="the closed loop's estimate of r0 (default: the row's, the chart)")
    ap.add_argument("--observer-window", type=int, default=None,
                    help="steps of the moving-horizon observer's window (default: the row's)")
    args = ap.parse_args(argv)
    check_args(ap, args.data, args.closed_loop + args.best_start)
    data = load_dataset(args.data)
    robot = make_robot("long_arm")
    ref = simulator_pairs(robot)
    print("simulator's bending pairs at rest: " + ", ".join(f"{z.real:.3f}{z.imag:+.3f}i" for z in ref))
    runs = {"slow": controlled_test_run(robot, 8.0, 10.0, 0.5, seed=7),
            "fast": controlled_test_run(robot, 8.0, 10.0, 0.1, seed=7)}
    row = closed_loop("long_arm")
    settings = row.settings.replace(**{k: v for k, v in (
        ("observer", args.observer), ("observer_window", args.observer_window), ("Ru", args.Ru),
        ("Rdu", args.Rdu), ("input_cost", args.input_cost)) if v is not None})
    if args.spectral_chart == "orthogonal":
        import controllers.ssm.tangent as tangent
        modal = tangent.dmd

        def dmd_orthogonal(Ys, dt, rank=None):     # the right eigenvectors where the left ones were
            lam, Phi, _, amp = modal(Ys, dt, rank)
            return lam, Phi, Phi, amp
        tangent.dmd = dmd_orthogonal
    extra = {k: v for k, v in (("forcing", args.forcing), ("control", args.control),
                                ("alignment", args.alignment)) if v}
    N = int(row.settings.cost.horizon)
    heads = []
    planning = SSMPlanningModel if args.start == "chart" else ManifoldStart

    shipped = [run_episode(ASSMMPC(load_pretrained(row.recipe, "adiabatic", row.interpolation),
                               row.settings), ENV, seed=s) for s in args.best_start]

    def kstep(pm, tag):
        out = {}
        for name, run in runs.items():
            e = kstep_errors(pm, run.obs, run.u, run.dt, N)
            out[name] = e
            print(f"  {name} inputs ({tag}): tip at r0 {1e3 * e['raw'][0]:7.2f} mm | corrected k=1 "
                  f"{1e3 * e['corrected'][1]:7.3f} k={N} {1e3 * e['corrected'][N]:7.2f} mm | hold k={N} "
                  f"{1e3 * e['hold'][N]:6.2f} mm | best start k={N} {1e3 * e['best'][N]:7.3f} mm")
        for h in (args.horizons or [N]) if shipped else []:
            best = np.mean([kstep_errors(pm, r.observables, r.inputs, robot.dt, h)["best"][h]
                            for r in shipped])
            out["closed_loop_best" if h == N else f"closed_loop_best_{h}"] = best
            print(f"  along the shipped aSSM MPC's closed loops (seeds {args.best_start}): "
                  f"best start k={h} {1e3 * best:7.3f} mm")
        if args.window_fit:
            M = args.window_fit
            paths = [("fast inputs", runs["fast"].obs, runs["fast"].u)] + (
                [("the shipped closed loops", r.observables, r.inputs) for r in shipped])
            w = [window_errors(pm, o, u, robot.dt, N, M) for _, o, u in paths]
            shown = [("fast inputs", w[0])] + (
                [("the shipped closed loops", tuple(np.mean(w[1:], axis=0)))] if shipped else [])
            for where, (fit, err) in shown:
                print(f"  fitted to the past {M} steps ({where}): window fit {1e3 * fit:7.3f} mm, "
                      f"k={N} on {1e3 * err:7.2f} mm")
            out["window_fast"] = w[0][1]
            if shipped:
                out["window_cl"] = float(np.mean([x[1] for x in w[1:]]))
        return out

    with tempfile.TemporaryDirectory() as tmp:
        for name in args.models:
            fitted = learn(data, ["adiabatic"], [row.interpolation], **MODELS[name], **extra)
            fits, model = fitted["_fits"], fitted[f"adiabatic_{row.interpolation}"]
            nm = fits.test_nmte
            lam = fits.ssms[fits.origin].linear_spectrum()
            lam = lam[lam.imag > 0]
            errs = [float(np.min(np.abs(lam - z)) / abs(z)) if lam.size else 1.0 for z in ref]
            errs = [e if e < 0.5 else 1.0 for e in errs]        # no pair near it
            print(f"== {name}: {MODELS[name] or 'the preset'}; test NMTE {np.nanmean(nm):.2f}% "
                  f"(median {np.nanmedian(nm):.2f}, max {np.nanmax(nm):.2f}); origin pairs "
                  + ", ".join(f"{z.real:.3f}{z.imag:+.3f}i" for z in sorted(lam, key=lambda z: z.imag))
                  + f"; distance to the first / second pair {errs[0]:.3f} / {errs[1]:.3f}")
            e = kstep(planning(model), name)
            heads += [f"{name}_test_nmte={np.nanmean(nm):.4g}", f"{name}_mode1_err={errs[0]:.3g}",
                      f"{name}_mode2_err={errs[1]:.3g}",
                      f"{name}_k5_fast_mm={1e3 * e['fast']['corrected'][N]:.4g}",
                      f"{name}_best_fast_mm={1e3 * e['fast']['best'][N]:.4g}"]
            heads += [f"{name}_{k.replace('closed_loop_best', 'best_cl')}_mm={1e3 * v:.4g}"
                      for k, v in e.items() if k.startswith("closed_loop_best")]
            heads += [f"{name}_window_{k}_mm={1e3 * e[f'window_{k}']:.4g}" for k in ("fast", "cl")
                      if f"window_{k}" in e]
            if args.closed_loop:
                path = Path(tmp) / f"{name}.npz"
                model.save(path)
                ise, own = [], []
                for seed in args.closed_loop:
                    mpc = ASSMMPC(load_model(path), settings)
                    mpc.model = planning(mpc.model.ssm)
                    r = run_episode(mpc, ENV, seed=seed)
                    ise.append(np.inf if r.diverged else r.metrics["ise"])
                    own.append(kstep_errors(planning(model), r.observables, r.inputs,
                                            robot.dt, N)["best"][N])
                print(f"  closed loop (seeds {args.closed_loop}): ISE " + " ".join(f"{x:.4g}" for x in ise)
                      + f"; best start k={N} along them {1e3 * np.mean(own):.3f} mm")
                heads += [f"{name}_ise={np.median(ise):.4g}", f"{name}_best_own_mm={1e3 * np.mean(own):.4g}"]
    print("== koopman (the shipped model)")
    e = kstep(load_koopman("long_arm"), "koopman")
    heads += [f"koopman_k5_fast_mm={1e3 * e['fast']['corrected'][N]:.4g}",
              f"koopman_best_fast_mm={1e3 * e['fast']['best'][N]:.4g}",
              *[f"koopman_{k.replace('closed_loop_best', 'best_cl')}_mm={1e3 * v:.4g}"
                for k, v in e.items() if k.startswith("closed_loop_best")],
              *[f"koopman_window_{k}_mm={1e3 * e[f'window_{k}']:.4g}" for k in ("fast", "cl")
                if f"window_{k}" in e],
              f"hold_k5_fast_mm={1e3 * e['fast']['hold'][N]:.4g}"]
    for h in heads:
        print(h)
    return 0


if __name__ == "__main__":
    sys.exit(main())
