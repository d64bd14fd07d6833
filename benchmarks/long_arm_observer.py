"""Does the observed past determine the start state the long arm's 8D model needs?
A learned linear observer against the best start (issue 26).

    python -m controllers.ssm.probe long_arm -o data/long_arm_s0.npz --seed 0   # ~1.5 min
    python benchmarks/long_arm_observer.py              # ~4 min on 1 core
    python benchmarks/long_arm_observer.py --closed-loop 101 103   # + the 8D MPC with it

The 8D spectral model's dynamics follow the arm over the MPC's 0.1 s horizon from the start
state that fits that horizon best (its best-start 5-step error 4x Koopman's along the
shipped loops, docs/mpc.md), but no estimate from the past found so far gives such a
start: the chart's, the EKF's and the moving-horizon fit's forecasts are 10x Koopman's and
more. This benchmark asks whether *any* linear map of the past gives it. Steps:

1. the 8D spectral model (``benchmarks/long_arm_models.py``'s ``8d_spectral``) learned from
   ``--data``; the runs: the shipped aSSM MPC's episodes on ``LongArm-Random-v0`` at training
   seeds 101, 102, 103 (cl101 ...) and ``controlled_test_run(robot, 8, 10, 0.1, seed)`` at
   seeds 7 and 8 (fast7, fast8: random inputs |u_d| <= 10 N m, knots every 0.1 s);
2. at every ``--stride``-th step t of a run, as the MPC localises: the local model at the
   delay vector of t, its chart state r_c, and the best start r* (the start whose roll-out
   under the recorded inputs fits the recorded tips of t .. t + N best; N = 5);
3. the observer: r0 = r_c + K x, x = [the delay vector less its static point y_s(q), the
   inputs of the last ``--input-lags`` steps less u_s(q), 1], K by ridge regression of
   r* - r_c on x over the fitting runs (cl101, cl102, fast7; the ridge weight chosen by
   fitting on cl101 and fast7 and scoring on cl102, then refitted on all three);
4. scored on the held-out runs (cl103, fast8): the mean tip error N steps on, raw and
   offset-corrected (shifted by the k = 0 error, as ``tip_offset`` does), from the chart,
   from the observer and from the best start (the bound), beside the shipped Koopman
   model's own and the shipped 4D aSSM's [mm];
5. with ``--closed-loop``: the aSSM MPC with the 8D model and this observer (the long arm's
   row otherwise) at those training seeds [ISE, m^2 s].

Ends with ``name=value`` lines: ``<start>_k5_<run>_mm`` and ``<start>_k5c_<run>_mm`` for the
starts chart, observer, best and the models koopman and shipped4d, ``ridge``, and with
closed loops ``observer_ise_<seed>`` (inf where it diverged).
"""
from __future__ import annotations

import argparse
import collections
import os
import sys
import time
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE)]

import numpy as np  # noqa: E402
from long_arm_models import MODELS, check_args  # noqa: E402
from long_arm_pem import record_runs  # noqa: E402
from model_vs_koopman import _history  # noqa: E402

import assm_gym  # noqa: E402,F401
from baselines.koopman import load_koopman  # noqa: E402
from controllers import load_pretrained, run_episode  # noqa: E402
from controllers.assm_mpc import SSMPlanningModel  # noqa: E402
from controllers.cli import at_least  # noqa: E402
from controllers.mpc import MPC, closed_loop  # noqa: E402
from controllers.mpc.model import fit_start, tips_along  # noqa: E402
from controllers.ssm import load_dataset  # noqa: E402
from controllers.ssm.learning import learn  # noqa: E402

ENV = "assm_gym/LongArm-Random-v0"
N = 5                                   # the long arm row's horizon [steps]
FIT_RUNS = ("cl101", "cl102", "fast7")
HELD_OUT = ("cl103", "fast8")
RIDGES = (1e-6, 1e-4, 1e-2, 1.0, 1e2)


def say(s: str = "") -> None:
    print(s, flush=True)


def features(model, history, u_past, loc) -> np.ndarray:
    """x (p + L n_u + 1,): the delay vector less y_s(q), the past inputs less u_s(q), 1."""
    y = model.delay_vector(history)
    return np.concatenate([y - np.asarray(loc.y_s, float),
                           (u_past - np.asarray(loc.u_s, float)).reshape(-1), [1.0]])


def past_inputs(U, t: int, lags: int, n_u: int) -> np.ndarray:
    """The inputs of steps t - lags .. t - 1 (lags, n_u), zeros before the run's start."""
    out = np.zeros((lags, n_u))
    lo = max(0, t - lags)
    if t > 0:
        out[lags - (t - lo):] = U[lo:t]
    return out


def windows(pm, obs, U, dt: float, lags: int, stride: int) -> dict:
    """Per window start t: the local model the MPC would plan with (``loc``), the features x,
    the chart's state r_c and the best start r*."""
    m = pm.ssm
    rec = collections.defaultdict(list)
    for t in range(0, len(U) - N, stride):
        hist = _history(obs, t, pm.n_history)
        loc, r_c = pm.localise(hist, None)
        Z = obs[t:t + N + 1, :pm.n_w]
        rs, _ = fit_start(loc, r_c, U[t:t + N], Z, dt)
        rec["t"].append(t)
        rec["loc"].append(loc)
        rec["x"].append(features(m, hist, past_inputs(U, t, lags, U.shape[1]), loc))
        rec["rc"].append(r_c)
        rec["rstar"].append(rs[0])
    return {k: (v if k == "loc" else np.asarray(v)) for k, v in rec.items()}


def k_errors(locs, obs, U, dt: float, ts, R0, n_w: int) -> tuple[float, float]:
    """Mean tip error N steps on from the starts R0 at the steps ts under the local models
    locs (one per start): raw, offset-corrected [m]."""
    raw, corr = [], []
    for loc, t, r0 in zip(locs, ts, R0):
        _, z = tips_along(loc, r0, U[t:t + N], dt)
        zt = obs[t:t + N + 1, :n_w]
        e = np.linalg.norm(z[-1] - zt[-1])
        ec = np.linalg.norm(z[-1] - z[0] + zt[0] - zt[-1])
        raw.append(e if np.isfinite(e) else 1e3)
        corr.append(ec if np.isfinite(ec) else 1e3)
    return float(np.mean(raw)), float(np.mean(corr))


def own_errors(pm, obs, U, dt: float, ts) -> tuple[float, float]:
    """The same errors with a model's own localisation (Koopman, the shipped 4D)."""
    locs, R0 = zip(*(pm.localise(_history(obs, t, pm.n_history), None) for t in ts))
    return k_errors(locs, obs, U, dt, ts, R0, pm.n_w)


def ridge(X, Y, lam: float) -> np.ndarray:
    """K (n_x, d) minimising |X K - Y|^2 + lam |K|^2 on standardised columns (the constant
    column unpenalised)."""
    s = X[:, :-1].std(0)
    s[s == 0] = 1.0
    Xs = np.concatenate([X[:, :-1] / s, X[:, -1:]], axis=1)
    P = lam * np.eye(Xs.shape[1])
    P[-1, -1] = 0.0
    K = np.linalg.solve(Xs.T @ Xs + P, Xs.T @ Y)
    K[:-1] /= s[:, None]
    return K


def tip_jacobians(locs, obs, U, dt: float, ts, R0, n_w: int, h: float = 1e-6):
    """Per window: the tips over the window from R0 under its local model, (N + 1) n_w
    flattened, the recorded ones, and their Jacobian in the start state (finite
    differences) ((N + 1) n_w, d)."""
    Zs, Zt, Js = [], [], []
    for loc, t, r0 in zip(locs, ts, R0):
        z0 = tips_along(loc, r0, U[t:t + N], dt)[1].reshape(-1)
        J = np.empty((z0.size, r0.size))
        for i in range(r0.size):
            dr = np.zeros_like(r0)
            dr[i] = h * max(1.0, abs(r0[i]))
            J[:, i] = (tips_along(loc, r0 + dr, U[t:t + N], dt)[1].reshape(-1) - z0) / dr[i]
        Zs.append(z0)
        Zt.append(obs[t:t + N + 1, :n_w].reshape(-1))
        Js.append(J)
    return np.asarray(Zs), np.asarray(Zt), np.asarray(Js)


def tip_fit(parts, lam: float) -> np.ndarray:
    """K (n_x, d) of the observer r0 = r_c + x K that minimises the window tips' squared
    error linearised about each window's r_lin, sum |z(r_lin) + J (r_c + x K - r_lin) - z|^2,
    over the parts (x, r_c, r_lin, z(r_lin), recorded tips z, J) of the fitting runs; the
    columns of x standardised, lam (relative to the mean diagonal) times |K|^2 added with
    the constant unpenalised."""
    X = np.concatenate([p[0] for p in parts])
    sc = X[:, :-1].std(0)
    sc[sc == 0] = 1.0
    sc = np.append(sc, 1.0)
    X = X / sc
    J = np.concatenate([p[5] for p in parts])
    # what J x K must give per window: z - z(r_lin) + J (r_lin - r_c)
    e = (np.concatenate([p[4] - p[3] for p in parts])
         + np.einsum("wmd,wd->wm", J, np.concatenate([p[2] - p[1] for p in parts])))
    JJ = np.einsum("wmi,wmk->wik", J, J)
    n_x, d = X.shape[1], J.shape[2]
    G = np.empty((n_x, d, n_x, d))
    for i in range(d):
        for k in range(d):
            G[:, i, :, k] = (X * JJ[:, i, k][:, None]).T @ X
    G = G.reshape(n_x * d, n_x * d)
    b = (X.T @ np.einsum("wmi,wm->wi", J, e)).reshape(-1)
    P = np.full(n_x * d, lam * np.trace(G) / G.shape[0])
    P[-d:] = 0.0
    return np.linalg.solve(G + np.diag(P), b).reshape(n_x, d) / sc[:, None]


class LearnedObserver(SSMPlanningModel):
    """r0 = r_c + K x from the recorded history and the inputs the robot applied."""

    def __init__(self, model, K, lags: int):
        super().__init__(model)
        self.K, self.lags = K, lags
        self.u_hist = collections.deque(maxlen=lags)

    def localise(self, history, spec):
        loc, r_c = super().localise(history, spec)
        u = np.zeros((self.lags, self.n_u))
        if self.u_hist:
            u[self.lags - len(self.u_hist):] = np.asarray(self.u_hist)
        r = r_c + features(self.ssm, history, u, loc) @ self.K
        return loc, (r if np.all(np.isfinite(r)) else r_c)


class ObserverMPC(MPC):
    """The aSSM MPC on a :class:`LearnedObserver`, to which it hands the applied inputs."""

    def reset(self, spec):
        self.model.u_hist.clear()
        super().reset(spec)

    def act(self, obs, info):
        if info.get("applied_input") is not None:
            self.model.u_hist.append(np.asarray(info["applied_input"], float))
        return super().act(obs, info)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="data/long_arm_s0.npz",
                    help="probing data file (default data/long_arm_s0.npz)")
    ap.add_argument("--input-lags", type=at_least(0), default=25,
                    help="past input steps in the features (default 25: the 8D chart's 0.5 s)")
    ap.add_argument("--stride", type=at_least(1), default=5, help="steps between windows (default 5)")
    ap.add_argument("--closed-loop", type=int, nargs="*", default=[], metavar="SEED",
                    help="training seeds of LongArm-Random-v0 for the 8D MPC with the observer")
    args = ap.parse_args(argv)
    check_args(ap, args.data, args.closed_loop)
    t0 = time.time()
    row = closed_loop("long_arm")
    model = learn(load_dataset(args.data), ["adiabatic"], [row.interpolation],
                  **MODELS["8d_spectral"])[f"adiabatic_{row.interpolation}"]
    pm = SSMPlanningModel(model)
    say(f"== 8D spectral model learned ({time.time() - t0:.0f} s); delay span "
        f"{model.delay_span} steps, input lags {args.input_lags}")
    recorded = record_runs(row)
    runs = {k: (obs, U) for k, (obs, U, _) in recorded.items()}
    dt = recorded["cl101"][2]
    shipped = load_pretrained(row.recipe, "adiabatic", row.interpolation)
    win = {}
    for k, (obs, U) in runs.items():
        t1 = time.time()
        win[k] = windows(pm, obs, U, dt, args.input_lags, args.stride)
        say(f"{k}: {len(win[k]['t'])} windows, best starts fitted ({time.time() - t1:.0f} s)")

    def stack(keys):
        X = np.concatenate([win[k]["x"] for k in keys])
        Y = np.concatenate([win[k]["rstar"] - win[k]["rc"] for k in keys])
        return X, Y

    def observed(K, k):
        return win[k]["rc"] + win[k]["x"] @ K

    def score(K, k):
        """Offset-corrected k = 5 error of the observer K on run k [m]."""
        obs, U = runs[k]
        return k_errors(win[k]["loc"], obs, U, dt, win[k]["t"], observed(K, k), pm.n_w)[1]

    def choose_ridge(fit, label):
        """The ridge weight of fit(keys, lam) -> K: fitted on cl101 + fast7, scored on cl102
        (training runs only); (weight, its score)."""
        val = {}
        for lam in RIDGES:
            val[lam] = score(fit(("cl101", "fast7"), lam), "cl102")
            say(f"{label}ridge {lam:g}: cl102 offset-corrected k=5 {1e3 * val[lam]:.3f} mm")
        lam = min(val, key=val.get)
        return lam, val[lam]

    def tip_parts(keys, Kl):
        out = []
        for k in keys:
            obs, U = runs[k]
            rl = win[k]["rc"] if Kl is None else observed(Kl, k)
            zl, zt, J = tip_jacobians(win[k]["loc"], obs, U, dt, win[k]["t"], rl, pm.n_w)
            out.append((win[k]["x"], win[k]["rc"], rl, zl, zt, J))
        return out

    lam, val = choose_ridge(lambda keys, lam: ridge(*stack(keys), lam), "")
    K = ridge(*stack(FIT_RUNS), lam)
    # the observer fitted in tip space: two Gauss-Newton passes, linearised about r_c, then
    # about the first pass's estimate (the ridge weight chosen as above, on cl102)
    t1 = time.time()
    lam_t, val_t = choose_ridge(lambda keys, lam: tip_fit(tip_parts(keys, None), lam), "tip-space ")
    Kt = tip_fit(tip_parts(FIT_RUNS, None), lam_t)
    Kt = tip_fit(tip_parts(FIT_RUNS, Kt), lam_t)
    say(f"tip-space observer fitted ({time.time() - t1:.0f} s)")
    koop = load_koopman("long_arm")
    four = SSMPlanningModel(shipped)
    heads = [f"ridge={lam:g}", f"tip_ridge={lam_t:g}"]
    for k in FIT_RUNS:          # in-sample: can a linear map fit even the fitting runs?
        obs, U = runs[k]
        ts = win[k]["t"]
        for name, Kx in (("observer", K), ("tip_observer", Kt)):
            e, ec = k_errors(win[k]["loc"], obs, U, dt, ts, observed(Kx, k), pm.n_w)
            say(f" fitting run {k:>6s} {name:>12s}: {1e3 * e:9.3f} / {1e3 * ec:9.3f} mm")
            heads += [f"{name}_k5c_{k}_in_sample_mm={1e3 * ec:.4g}"]
    say("== held-out k = 5 tip error [mm], raw / offset-corrected")
    for k in HELD_OUT:
        obs, U = runs[k]
        ts = win[k]["t"]
        locs = win[k]["loc"]
        res = {"chart": k_errors(locs, obs, U, dt, ts, win[k]["rc"], pm.n_w),
               "observer": k_errors(locs, obs, U, dt, ts, observed(K, k), pm.n_w),
               "tip_observer": k_errors(locs, obs, U, dt, ts, observed(Kt, k), pm.n_w),
               "best": k_errors(locs, obs, U, dt, ts, win[k]["rstar"], pm.n_w),
               "koopman": own_errors(koop, obs, U, dt, ts),
               "shipped4d": own_errors(four, obs, U, dt, ts)}
        for name, (e, ec) in res.items():
            say(f" {k:>6s} {name:>10s}: {1e3 * e:9.3f} / {1e3 * ec:9.3f}")
            heads += [f"{name}_k5_{k}_mm={1e3 * e:.4g}", f"{name}_k5c_{k}_mm={1e3 * ec:.4g}"]
    for seed in args.closed_loop:
        t1 = time.time()
        mpc = ObserverMPC(LearnedObserver(model, Kt if val_t < val else K,
                                          args.input_lags), row.settings,
                          name="assm-mpc-8d-observer")
        r = run_episode(mpc, ENV, seed=seed)
        v = np.inf if r.diverged else r.metrics["ise"]
        say(f"8D MPC with the observer, seed {seed}: ISE {r.metrics['ise']:.5g} diverged "
            f"{r.diverged} ({time.time() - t1:.0f} s)")
        heads.append(f"observer_ise_{seed}={v:.5g}")
    say(f"(total {time.time() - t0:.0f} s)")
    for h in heads:
        say(h)
    return 0


if __name__ == "__main__":
    sys.exit(main())
