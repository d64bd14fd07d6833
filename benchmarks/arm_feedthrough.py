"""How much of the arms' best-start forced-response error is an instantaneous input path?
A diagnostic of issue 26, on training seeds only.

    python benchmarks/arm_feedthrough.py                         # long arm, seeds 101 / 102, ~2 min
    python benchmarks/arm_feedthrough.py --robots short_arm long_arm

The aSSM holds the slow bending pair(s); the rod's faster pairs answer a change of the
couples within a few control steps. ``benchmarks/model_vs_koopman.py`` measures the
*best-start* error: the k = 0 .. N tips of the model rolled out under the recorded inputs
from the start state r0* that fits them best (a bound no state estimate beats). Here the
residuals E_k of those best starts, along the row's aSSM MPC episodes (LongArm-Random-v0),
are regressed on the inputs' change since the window's start, dU_k = u_(t+k-1) - u_(t-1),
directly (a feedthrough tip += D dU_k: the truncated modes' quasi-static response) or
through a first-order lag of time constant tau (tip += D dF_k, F the lagged inputs: the
truncated modes answering within tau). D (n_w x n_u) is fitted on the first seed's
windows and scored on the second's, with r0* kept (a joint refit could only lower the
error). If the error falls toward Koopman's, the missing part is an input path faster
than the kept modes, not the slow dynamics.

Ends with name=value lines: ``bestN_<robot>_<model>`` [mm], the plain best-start k = N
error on the scoring seed, and ``bestN_<robot>_<model>_<path>`` with D added.
"""
from __future__ import annotations

import argparse
import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

from model_vs_koopman import ENV, TEST_SEEDS, _history, models_of  # noqa: E402

from controllers import run_episode  # noqa: E402
from controllers.assm_mpc import ASSMMPC  # noqa: E402
from controllers.mpc import closed_loop  # noqa: E402
from controllers.mpc.model import fit_start, rollout  # noqa: E402

TAUS = (0.02, 0.05, 0.1, 0.2)   # [s]
#: the bending pairs above the kept one, at rest (benchmarks/results/arm_modes.txt) [1/s]
PAIRS = {"long_arm": (-1.941 + 8.814j, -4.00 + 24.5j, -6.79 + 47.1j),
         "short_arm": (-20.152 + 52.145j, -39.234 + 140.398j)}
#: the kept (first) pair [1/s]: its oscillator's states read the kept mode's input map
KEPT = {"long_arm": -0.586 + 1.335j, "short_arm": -3.548 + 8.649j}


def lagged(U: np.ndarray, dt: float, tau: float) -> np.ndarray:
    """U (T, n_u) through a first-order lag of time constant tau [s] (exact for
    piecewise-constant inputs), starting at rest at U[0]."""
    a = np.exp(-dt / tau)
    F = np.empty_like(U)
    F[0] = U[0]
    for k in range(1, len(U)):
        F[k] = a * F[k - 1] + (1 - a) * U[k]
    return F


def windows(pm, obs, U, dt: float, N: int, stride: int = 5):
    """Per start t: (best-start residuals (N+1, n_w), the start index t)."""
    out = []
    for t in range(1, len(U) - N, stride):
        loc, r0 = pm.localise(_history(obs, t, pm.n_history), None)
        rs = rollout(loc, r0, U[t:t + N], dt)
        if not np.all(np.isfinite(rs)):
            continue
        zt = obs[t:t + N + 1, :3]
        _, z = fit_start(loc, rs[0], U[t:t + N], zt, dt, tol=1e-12)
        if np.all(np.isfinite(z)):
            out.append((z - zt, t))
    return out


def oscillator(U: np.ndarray, dt: float, lam: complex) -> np.ndarray:
    """The states (T + 1, 2 n_u) of x'' - 2 Re(lam) x' + |lam|^2 x = u, one per input
    channel, driven by U (T, n_u) held over each step (zero-order hold), from rest: a
    linear stand-in for a bending pair the model leaves out (position and velocity)."""
    from scipy.linalg import expm
    Ac = np.array([[0.0, 1.0], [-abs(lam) ** 2, 2 * lam.real]])
    M = expm(np.block([[Ac, np.array([[0.0], [1.0]])], [np.zeros((1, 3))]]) * dt)
    Ad, Bd = M[:2, :2], M[:2, 2:]
    X = np.zeros((len(U) + 1, 2, U.shape[1]))
    for k in range(len(U)):
        X[k + 1] = Ad @ X[k] + Bd * U[k]
    return X.reshape(len(U) + 1, -1)


def paths(U: np.ndarray, dt: float, pairs, kept: complex) -> dict[str, np.ndarray]:
    """The input signals a feedthrough reads, one row per observation index j (the
    input applied over (j - 1, j]): the inputs, their lags, or the states of linear
    oscillators at the left-out pairs' eigenvalues (the first, the first two ...), at
    the kept pair's (a correction of the kept mode's input map), or all of them."""
    prev = np.vstack([U[:1], U])                  # obs j <- input j - 1
    out = {"direct": prev}
    for tau in TAUS:
        out[f"lag{tau:g}"] = lagged(prev, dt, tau)
    osc = [oscillator(U, dt, lam) for lam in pairs]
    for n in range(1, len(osc) + 1):
        out[f"pairs{n}"] = np.hstack(osc[:n])
    out["kept"] = oscillator(U, dt, kept)
    out["kept+pairs"] = np.hstack([out["kept"], *osc])
    return out


def design(ws, sig, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Stacked residuals E (M, n_w) and signal changes dS (M, n_s) since each window's start."""
    E = np.concatenate([e for e, _ in ws])
    dS = np.concatenate([sig[t:t + N + 1] - sig[t] for _, t in ws])
    return E, dS


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["long_arm"], choices=("short_arm", "long_arm"))
    ap.add_argument("--seeds", type=int, nargs=2, default=[101, 102], metavar=("FIT", "SCORE"),
                    help="the seed D is fitted on and the seed it is scored on (default: 101 102)")
    args = ap.parse_args(argv)
    if set(args.seeds) & set(TEST_SEEDS):
        ap.error("seeds 200-209 are the test set")
    heads = []
    for rb in args.robots:
        row, models = closed_loop(rb), models_of(rb)
        models = {m: models[m] for m in ("adiabatic", "koopman")}
        N = int(row.settings.cost.horizon)
        eps = [run_episode(ASSMMPC(models["adiabatic"].ssm, row.settings), ENV[rb], seed=s)
               for s in args.seeds]
        dt = float(eps[0].dt) if hasattr(eps[0], "dt") else float(np.diff(eps[0].t[:2])[0])
        print(f"== {rb}: horizon N = {N}, aSSM MPC ISE "
              + " / ".join(f"{r.metrics['ise']:.4g}" for r in eps) + f" (seeds {args.seeds})")
        for m, pm in models.items():
            ws = [windows(pm, r.observables, r.inputs, dt, N) for r in eps]
            sigs = [paths(r.inputs, dt, PAIRS[rb], KEPT[rb]) for r in eps]
            plain = np.mean([np.linalg.norm(e[N]) for e, _ in ws[1]])
            line = [f"plain {1e3 * plain:.3f}"]
            heads.append(f"bestN_{rb}_{m}={1e3 * plain:.4g}")
            for name in sigs[0]:
                E, dS = design(ws[0], sigs[0][name], N)
                D = -np.linalg.lstsq(dS, E, rcond=None)[0].T        # (n_w, n_u)
                E2, dS2 = design(ws[1], sigs[1][name], N)
                res = (E2 + dS2 @ D.T).reshape(len(ws[1]), N + 1, -1)
                err = np.mean(np.linalg.norm(res[:, N], axis=1))
                line.append(f"{name} {1e3 * err:.3f}")
                heads.append(f"bestN_{rb}_{m}_{name}={1e3 * err:.4g}")
            print(f"  {m}: best-start k={N} tip error [mm], {len(ws[1])} windows: "
                  + " | ".join(line))
    print("\n".join(heads))


if __name__ == "__main__":
    main()
