"""The long arm's reduced models side by side (issue 26, item 4): 4D as shipped (SVD
chart), and 4D, 6D, 8D with the chart chosen by spectrum (``--tangent spectral``), all
from one probing data file.

    python -m controllers.ssm.probe long_arm -o data/long_arm_s0.npz --seed 0   # ~1.5 min
    python benchmarks/long_arm_models.py                      # ~2 min on 1 core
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
  training seeds (the windows of ``model_vs_koopman.py``'s criterion);
- with ``--closed-loop SEED ...``: the aSSM MPC with the long arm's row
  (``controllers/mpc/settings.py``: its settings and its interpolation; ``--observer``
  and ``--observer-window`` change its estimate of r0, ``--Ru`` and ``--input-cost`` its
  cost) on ``LongArm-Random-v0`` at those training seeds [m^2 s].

Experiments beside the package's learning: ``--spectral-chart orthogonal`` projects the
delay vectors orthogonally onto the kept modes' right eigenvectors instead of along the
other modes (controllers/ssm/tangent.py says why the package does the latter),
``--forcing interpolated`` interpolates the static inputs instead of the Taylor forcing,
``--control calibrated`` takes the least-squares input matrices instead of the static-gain
ones. The runs committed before the arms took the static-gain input matrix (every
``benchmarks/results/long_arm_models*.txt`` but ``..._8d_static.txt``) used the calibrated
one: add ``--control calibrated`` to their commands to reproduce them (the 160-point data
file of ``--data data/long_arm_n160.npz`` holds no static gains).

Ends with ``name=value`` lines: ``<model>_test_nmte``, ``<model>_mode1_err``,
``<model>_mode2_err`` (relative; 1 where the model holds no such pair),
``<model>_k5_fast_mm``, ``<model>_best_fast_mm``, ``koopman_k5_fast_mm``,
``koopman_best_fast_mm``, ``hold_k5_fast_mm``, with ``--best-start`` ``<model>_best_cl_mm``
and ``koopman_best_cl_mm``, and with closed loops ``<model>_ise`` and ``<model>_best_own_mm`` (the best-start error
along the model's own closed loops).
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
from controllers.mpc import closed_loop  # noqa: E402
from controllers.mpc.controller import OBSERVERS  # noqa: E402
from controllers.ssm import load_dataset, load_model  # noqa: E402
from controllers.ssm.learning import learn  # noqa: E402
from controllers.ssm.validate import controlled_test_run  # noqa: E402
from model_vs_koopman import kstep_errors  # noqa: E402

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
    ap.add_argument("--models", nargs="+", default=list(MODELS), choices=list(MODELS))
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
    ap.add_argument("--input-cost", choices=("total", "target"), default=None,
                    help="the closed loop's input cost (default: the row's)")
    ap.add_argument("--observer", choices=OBSERVERS, default=None,
                    help="the closed loop's estimate of r0 (default: the row's, the chart)")
    ap.add_argument("--observer-window", type=int, default=None,
                    help="steps of the moving-horizon observer's window (default: the row's)")
    args = ap.parse_args(argv)
    if set(args.closed_loop + args.best_start) & set(range(200, 210)):
        ap.error("seeds 200-209 are the test set")
    if not Path(args.data).is_file():
        ap.error(f"{args.data} not found; probe it first: python -m controllers.ssm.probe long_arm "
                 f"-o {args.data} --seed 0")
    data = load_dataset(args.data)
    robot = make_robot("long_arm")
    ref = simulator_pairs(robot)
    print("simulator's bending pairs at rest: " + ", ".join(f"{z.real:.3f}{z.imag:+.3f}i" for z in ref))
    runs = {"slow": controlled_test_run(robot, 8.0, 10.0, 0.5, seed=7),
            "fast": controlled_test_run(robot, 8.0, 10.0, 0.1, seed=7)}
    row = closed_loop("long_arm")
    settings = row.settings.replace(**{k: v for k, v in (
        ("observer", args.observer), ("observer_window", args.observer_window), ("Ru", args.Ru),
        ("input_cost", args.input_cost)) if v is not None})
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
        if shipped:
            best = np.mean([kstep_errors(pm, r.observed, r.inputs, robot.dt, N)["best"][N]
                            for r in shipped])
            out["closed_loop_best"] = best
            print(f"  along the shipped aSSM MPC's closed loops (seeds {args.best_start}): "
                  f"best start k={N} {1e3 * best:7.3f} mm")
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
            e = kstep(SSMPlanningModel(model), name)
            heads += [f"{name}_test_nmte={np.nanmean(nm):.4g}", f"{name}_mode1_err={errs[0]:.3g}",
                      f"{name}_mode2_err={errs[1]:.3g}",
                      f"{name}_k5_fast_mm={1e3 * e['fast']['corrected'][N]:.4g}",
                      f"{name}_best_fast_mm={1e3 * e['fast']['best'][N]:.4g}"]
            if shipped:
                heads.append(f"{name}_best_cl_mm={1e3 * e['closed_loop_best']:.4g}")
            if args.closed_loop:
                path = Path(tmp) / f"{name}.npz"
                model.save(path)
                ise, own = [], []
                for seed in args.closed_loop:
                    r = run_episode(ASSMMPC(load_model(path), settings), ENV, seed=seed)
                    ise.append(np.inf if r.diverged else r.metrics["ise"])
                    own.append(kstep_errors(SSMPlanningModel(model), r.observed, r.inputs,
                                            robot.dt, N)["best"][N])
                print(f"  closed loop (seeds {args.closed_loop}): ISE " + " ".join(f"{x:.4g}" for x in ise)
                      + f"; best start k={N} along them {1e3 * np.mean(own):.3f} mm")
                heads += [f"{name}_ise={np.median(ise):.4g}", f"{name}_best_own_mm={1e3 * np.mean(own):.4g}"]
    print("== koopman (the shipped model)")
    e = kstep(load_koopman("long_arm"), "koopman")
    heads += [f"koopman_k5_fast_mm={1e3 * e['fast']['corrected'][N]:.4g}",
              f"koopman_best_fast_mm={1e3 * e['fast']['best'][N]:.4g}",
              *([f"koopman_best_cl_mm={1e3 * e['closed_loop_best']:.4g}"] if shipped else []),
              f"hold_k5_fast_mm={1e3 * e['fast']['hold'][N]:.4g}"]
    for h in heads:
        print(h)
    return 0


if __name__ == "__main__":
    sys.exit(main())
