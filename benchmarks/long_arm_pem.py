"""The long arm's 8D spectral aSSM with its input matrices refitted by multi-step
prediction error, the start states fitted jointly: held-out errors and closed loops.

    python -m controllers.ssm.probe long_arm -o data/long_arm_s0.npz --seed 0   # ~1.5 min
    python benchmarks/long_arm_pem.py                      # ~20 min on 1 core (12 of them closed loops)
    python benchmarks/long_arm_pem.py --closed-loop        # no closed loops: ~8 min
    python benchmarks/long_arm_pem.py --modes shared affine --out "$HOME/pem_models"   # affine: ~6 min more (+ its closed loops)
    python benchmarks/long_arm_pem.py --modes shared --dagger 3 --observers chart    # data from its own loops

Steps:

1. the 8D spectral model (``benchmarks/long_arm_models.py``'s ``8d_spectral``: the adiabatic
   aSSM with the long arm's row interpolation), learned from ``--data``;
2. the runs: the shipped aSSM MPC's episodes on ``LongArm-Random-v0`` at training seeds 101,
   102, 103 (cl101, cl102, cl103) and ``controlled_test_run(robot, 8, 10, 0.1, seed)`` at
   seeds 7 and 8 (fast7, fast8: random inputs |u_d| <= 10 N m, knots every 0.1 s);
3. the fit on cl101, cl102 and fast7: windows of N = ``--fit-horizon`` steps every
   ``--stride`` steps, each with the local model frozen at the static point of its first
   delay vector (as the MPC and ``kstep_errors`` plan), and the summed squared tip error over
   the window minimised jointly over a correction Theta of the input matrices and every
   window's start state (Levenberg-Marquardt, the start states eliminated by Schur complement:
   Gauss-Newton variable projection). Modes (``--modes``):

   - ``shared``: every static point's B_i becomes B_i + Theta (Theta d x n_u, from 0);
   - ``replace``: every B_i becomes Theta (from B(q_rest) + the shared Theta);
   - ``affine``: B_i + Theta_0 + sum_a (q_i - q_0)_a Theta_a (from the shared Theta_0).

   With the package's Taylor forcing u_s = B(q)^+ f(q) (B square) these are exactly what the
   package computes from the modified model file, checked on a few windows against
   ``tips_along`` (the max tip difference printed);
4. the held-out scores on cl103 and fast8, for the model before (``orig``), after, and the
   shipped Koopman model: the best-start k = N errors at N = 5, 10, 20
   (``benchmarks/model_vs_koopman.py:kstep_errors``) and the window forecast (the start fitted
   to the past M = 5 steps, rolled N = 5 on: ``benchmarks/long_arm_models.py:window_errors``)
   [mm];
5. the aSSM MPC with each refitted model on ``LongArm-Random-v0`` at the ``--closed-loop``
   training seeds, with the row's settings and each of ``--observers`` (``chart`` is the
   row's own) [ISE, m^2 s]; ``--orig-closed-loop`` runs the model before the refit too;
6. with ``--dagger K``, K rounds of data taken with the refitted model in the loop (DAgger-
   style): its MPC on seeds 101 and 102 for ``--dagger-steps`` steps, those windows added to
   the fitting set, the shared correction refitted from the last; each round's model
   (``dagger<k>``) is scored and run in closed loop as the modes are.

The model files (``model8d_<orig|mode>.npz``) and the corrections (``theta_<mode>.npy``)
are written to ``--out`` (default: a temporary directory, removed at the end), each DAgger
round's in ``dagger<k>/``.

Ends with ``name=value`` lines: ``<mode>_fit_cost_before`` and ``<mode>_fit_cost`` (half the
summed squared tip error over the fitting windows [m^2]), ``<mode>_fit_kN_mm`` (their mean
k = N error after the fit), ``<model>_best<N>_<run>_mm`` and ``<model>_window5_<run>_mm`` for
the models orig, the modes and koopman on the runs cl103 and fast8,
``<mode>_best5_<run>_over_koopman``, and with closed loops ``<mode>_ise_<seed>_<observer>``
(inf where it diverged; ``orig_ise_...`` with ``--orig-closed-loop``); each DAgger round's
figures under the name ``dagger<k>``, as a mode's.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE)]

import numpy as np
from long_arm_models import MODELS, check_args, window_errors
from model_vs_koopman import _history, kstep_errors

import assm_gym  # noqa: F401
from assm_gym.robots import make_robot
from baselines.koopman import load_koopman
from controllers import load_pretrained, run_episode
from controllers.assm_mpc import ASSMMPC, SSMPlanningModel
from controllers.cli import at_least
from controllers.mpc import closed_loop
from controllers.mpc.controller import OBSERVERS
from controllers.mpc.model import tips_along
from controllers.ssm import load_dataset, load_model
from controllers.ssm.learning import learn
from controllers.ssm.validate import controlled_test_run

ENV = "assm_gym/LongArm-Random-v0"
MODES = ("shared", "replace", "affine")
FIT_RUNS = ("cl101", "cl102", "fast7")
HELD_OUT = ("cl103", "fast8")
HORIZONS = (5, 10, 20)


def say(s: str = "") -> None:
    print(s, flush=True)


# --- the fit ------------------------------------------------------------------------------

def node_arrays(model) -> dict:
    """Each static point's coefficients by name: (n_nodes, *shape)."""
    n = model.Z_nodes_.shape[0]
    return {k: model.Z_nodes_[:, sl].reshape((n,) + shp) for k, (sl, shp) in model._slices.items()}


def make_windows(model, obs, U, N: int, stride: int) -> dict:
    """The windows t = 0, stride, ... of a run (obs (T + 1, n_obs) [m], U (T, n_u) [N m]),
    each with the local model frozen at the static point of the delay vector at t:
    dr/dt = A r + F(u), tips Cy + CW phi_w(r) [m], chart start states r0, and the terms of
    each mode's forcing (``forcing``). Time step: the model's dt_ [s]."""
    assert model.n_r == 1, "the fit assumes linear reduced dynamics (n_r = 1)"
    starts = np.arange(0, len(U) - N, stride)
    Y = np.stack([model.delay_vector(_history(obs, t, model.delay_span + 1)) for t in starts])
    q = model.grid_coords(Y)
    c = model.coefficients(q)
    w = model._t_weights(q)                                   # interpolation weights (K, n_nodes)
    nodes = node_arrays(model)
    J1 = model.local_at(q[0])._ev_r.jacobian(np.zeros(model.dim))   # dphi_r/dr at 0 (exact: n_r = 1)
    # the affine mode's basis over the nodes: 1, q_i - q_0
    phi_n = np.concatenate([np.ones((len(model.q_nodes_), 1)), model.q_nodes_ - model.q_nodes_[0]], axis=1)
    return {
        "starts": starts, "Y": Y,
        "A": np.einsum("kdm,mj->kdj", c["R"], J1), "B": c["B"], "u_s": c["u_s"],
        "ubar": w @ nodes["u_s"],
        "cvec": np.einsum("kn,ndu,nu->kd", w, nodes["B"], nodes["u_s"]) - np.einsum("kdu,ku->kd", c["B"], c["u_s"]),
        "s_aff": w @ phi_n, "v_aff": np.einsum("kn,nb,nu->kbu", w, phi_n, nodes["u_s"]),
        "r0": np.einsum("kpd,kp->kd", c["V"], Y - c["y_s"]),
        "U": np.stack([U[t:t + N] for t in starts]),
        "Z": np.stack([obs[t:t + N + 1, :len(model.tip_index_)] for t in starts]),
        "CW": np.einsum("wp,kpm->kwm", model.C_, c["W"]), "Cy": c["y_s"] @ model.C_.T,
        "dt": float(model.dt_), "ev_w": model.local_at(q[0])._ev_w}


def concat_windows(ws: list[dict]) -> dict:
    """The windows of several runs as one set."""
    return {k: ws[0][k] if k in ("dt", "ev_w") else np.concatenate([w[k] for w in ws]) for k in ws[0]}


def forcing(win: dict, Theta, mode: str):
    """The forcing F (K, N, d) per window and step, and du (K, N, p) with dF/dTheta_ab = e_a du_b:

    - shared:  F = B_j (u - u_s,j) + Theta (u - ubar_j)
    - replace: F = c_j + Theta (u - ubar_j),  c_j = sum_i w_ji B_i u_s,i - B_j u_s,j
    - affine:  F = B_j (u - u_s,j) + sum_b Theta_b (s_jb u - v_jb)

    (w_j the interpolation weights of q_j over the nodes, ubar_j = sum_i w_ji u_s,i; the affine
    basis s_jb = sum_i w_ji phi_b(q_i), v_jb = sum_i w_ji phi_b(q_i) u_s,i)."""
    U = win["U"]
    if mode == "replace":
        du = U - win["ubar"][:, None, :]
        return win["cvec"][:, None, :] + du @ Theta.T, du
    if mode == "shared":
        du = U - win["ubar"][:, None, :]
    elif mode == "affine":
        s_, v_ = win["s_aff"], win["v_aff"]
        du = (s_[:, None, :, None] * U[:, :, None, :] - v_[:, None, :, :]).reshape(U.shape[:2] + (-1,))
    else:
        raise ValueError(mode)
    return np.einsum("kdu,knu->knd", win["B"], U - win["u_s"][:, None, :]) + du @ Theta.T, du


def rollout_sens(win: dict, Theta, mode: str, R0, want_sens: bool = True):
    """RK4 (one step per dt, the input held: exact r+ = P r + Q F for the frozen linear A) from
    the start states R0 (K, d): rs (K, N + 1, d) and, with want_sens, dr/dr0 (K, N + 1, d, d)
    and dr/dTheta (K, N + 1, d, d p)."""
    A, h = win["A"], win["dt"]
    K, n_steps, _ = win["U"].shape
    d = A.shape[1]
    F, du = forcing(win, Theta, mode)
    p = du.shape[-1]
    I = np.eye(d)
    hA = h * A
    hA2 = hA @ hA
    hA3 = hA2 @ hA
    P = I + hA + hA2 / 2 + hA3 / 6 + hA3 @ hA / 24
    Q = h * (I + hA / 2 + hA2 / 6 + hA3 / 24)
    rs = np.empty((K, n_steps + 1, d))
    rs[:, 0] = r = R0
    if not want_sens:
        for k in range(n_steps):
            r = np.einsum("kij,kj->ki", P, r) + np.einsum("kij,kj->ki", Q, F[:, k])
            rs[:, k + 1] = r
        return rs, None, None
    Sr = np.empty((K, n_steps + 1, d, d))
    Sr[:, 0] = sr = np.broadcast_to(I, (K, d, d))
    St = np.zeros((K, n_steps + 1, d, d * p))
    st = np.zeros((K, d, d * p))
    for k in range(n_steps):
        r = np.einsum("kij,kj->ki", P, r) + np.einsum("kij,kj->ki", Q, F[:, k])
        rs[:, k + 1] = r
        sr = P @ sr
        Sr[:, k + 1] = sr
        st = P @ st + np.einsum("kia,kb->kiab", Q, du[:, k]).reshape(K, d, d * p)
        St[:, k + 1] = st
    return rs, Sr, St


def tips(win: dict, rs):
    """The tips (K, N + 1, n_w) [m] of the reduced states rs (K, N + 1, d)."""
    return win["Cy"][:, None, :] + np.einsum("kwm,ktm->ktw", win["CW"], win["ev_w"](rs))


def residuals(win: dict, Theta, mode: str, R0, jac: bool = True):
    """The tip errors [m]: (K, N + 1, n_w) without jac; with it flattened (K, (N + 1) n_w), with
    their Jacobians in the start states (K, ., d) and in Theta (K, ., d p)."""
    rs, Sr, St = rollout_sens(win, Theta, mode, R0, jac)
    e = tips(win, rs) - win["Z"]
    if not jac:
        return e, None, None
    H = np.einsum("kwm,ktmd->ktwd", win["CW"], win["ev_w"].jacobian(rs))
    Jr = np.einsum("ktwd,ktde->ktwe", H, Sr)
    Jt = np.einsum("ktwd,ktde->ktwe", H, St)
    K = e.shape[0]
    return e.reshape(K, -1), Jr.reshape(K, -1, Jr.shape[-1]), Jt.reshape(K, -1, Jt.shape[-1])


def cost_of(e) -> float:
    """Half the summed squared tip error [m^2], a non-finite entry counted as 1 km."""
    e = np.where(np.isfinite(e), e, 1e3)
    return 0.5 * float(np.sum(e * e))


def fit_starts(win: dict, Theta, mode: str, R0, iters: int = 20):
    """Every window's best start state (K, d) for a fixed Theta (damped Gauss-Newton from R0;
    a window keeps its step only where it lowers its error)."""
    R0 = R0.copy()
    lam = 1e-3
    e, Jr, _ = residuals(win, Theta, mode, R0)
    c_win = np.sum(e ** 2, axis=1)
    for _ in range(iters):
        H = np.einsum("kri,krj->kij", Jr, Jr)
        g = np.einsum("kri,kr->ki", Jr, e)
        D = np.einsum("kii->ki", H)
        I = np.eye(H.shape[-1])
        step = -np.linalg.solve(H + lam * D[:, :, None] * I + 1e-18 * I, g[..., None])[..., 0]
        Rn = R0 + step
        en, Jrn, _ = residuals(win, Theta, mode, Rn)
        cn = np.sum(np.where(np.isfinite(en), en, 1e3) ** 2, axis=1)
        better = cn < c_win
        R0[better], e[better], Jr[better], c_win[better] = Rn[better], en[better], Jrn[better], cn[better]
        if np.max(np.abs(step)) < 1e-12:
            break
    return R0


def lm_fit(win: dict, Theta0, mode: str, R0, iters: int, lam: float = 1e-2):
    """Levenberg-Marquardt over Theta (d x p) and the start states R0 (K, d) jointly, the
    start-state blocks eliminated by Schur complement. (Theta, R0, costs per iteration [m^2]).

    Written here, not taken from ``scipy.optimize.least_squares``: its LM (MINPACK) is dense,
    so with K = 1603 windows it would form a 101,000 x 12,900 Jacobian (10 GB), and its
    sparse trust-region method takes an iterative (LSMR) step; the block-arrow structure
    gives the exact damped Gauss-Newton step from K solves of d x d and one of d p x d p."""
    Theta, R0 = Theta0.copy(), R0.copy()
    d, p = Theta.shape
    e, Jr, Jt = residuals(win, Theta, mode, R0)
    cost = cost_of(e)
    hist = [cost]
    for it in range(iters):
        Hrr = np.einsum("kri,krj->kij", Jr, Jr)
        Hrt = np.einsum("kri,krj->kij", Jr, Jt)
        gr = np.einsum("kri,kr->ki", Jr, e)
        Htt = np.einsum("kri,krj->ij", Jt, Jt)
        gt = np.einsum("kri,kr->i", Jt, e)
        Dr = np.einsum("kii->ki", Hrr)
        Dt = np.diag(Htt).copy()
        while True:
            Hd = Hrr + lam * Dr[:, :, None] * np.eye(d) + 1e-20 * np.eye(d)
            X = np.linalg.solve(Hd, np.concatenate([Hrt, gr[..., None]], axis=2))   # Hrr^-1 [Hrt, gr]
            S = Htt + lam * np.diag(Dt) - np.einsum("kri,krj->ij", Hrt, X[:, :, :-1])
            step_t = -np.linalg.solve(S, gt - np.einsum("kri,kr->i", Hrt, X[:, :, -1]))
            step_r = -(X[:, :, -1] + np.einsum("kij,j->ki", X[:, :, :-1], step_t))
            Tn, Rn = Theta + step_t.reshape(d, p), R0 + step_r
            en, Jrn, Jtn = residuals(win, Tn, mode, Rn)
            cn = cost_of(en)
            if cn < cost:
                lam = max(lam / 3, 1e-9)
                break
            lam *= 4
            if lam > 1e8:
                break
        if not cn < cost:
            say(f"  LM stalled at it {it}")
            break
        rel = (cost - cn) / cost
        Theta, R0, e, Jr, Jt, cost = Tn, Rn, en, Jrn, Jtn, cn
        hist.append(cost)
        say(f"  it {it:2d}: cost {cost:.6e} (rel drop {rel:.2e}, lam {lam:.1e}) |Theta| {np.linalg.norm(Theta):.4g}")
        if rel < 1e-7:
            break
    return Theta, R0, hist


def window_stats(win: dict, Theta, mode: str, R0) -> dict:
    """Mean tip error over the windows' steps, its rms and the mean k = N error [m]."""
    e, _, _ = residuals(win, Theta, mode, R0, jac=False)
    en = np.linalg.norm(e, axis=2)
    return {"mean_tip": float(np.mean(en)), "rms": float(np.sqrt(np.mean(np.sum(e ** 2, axis=2)))),
                "endpoint": float(np.mean(en[:, -1]))}


def apply(mode: str, Theta, path):
    """The model file at ``path`` with every node's B_i replaced by B_i + Theta (shared),
    Theta (replace) or B_i + Theta_0 + sum_a (q_i - q_0)_a Theta_a (affine)."""
    m = load_model(path)
    Z = m.Z_nodes_.copy()
    sl, shp = m._slices["B"]
    n = Z.shape[0]
    B = Z[:, sl].reshape((n,) + shp)
    if mode == "affine":
        phi_n = np.concatenate([np.ones((n, 1)), m.q_nodes_ - m.q_nodes_[0]], axis=1)
        Th = Theta.reshape(Theta.shape[0], phi_n.shape[1], -1)      # (d, nb, n_u)
        B = B + np.einsum("nb,dbu->ndu", phi_n, Th)
        m.B0_ = m.B0_ + Th[:, 0]
    elif mode == "shared":
        B = B + Theta
        m.B0_ = m.B0_ + Theta
    else:
        B = np.broadcast_to(Theta, B.shape).copy()
        m.B0_ = Theta.copy()
    Z[:, sl] = B.reshape(n, -1)
    m.Z_nodes_ = Z
    m._setup()
    return m


def check_against_package(model, win: dict, Theta, mode: str, R0, idx) -> float:
    """Max tip difference [m] between ``rollout_sens`` and the package's ``tips_along`` on the
    modified model, over the windows idx."""
    rs, _, _ = rollout_sens(win, Theta, mode, R0, want_sens=False)
    z = tips(win, rs)
    err = 0.0
    for j in idx:
        _, zp = tips_along(model.local(win["Y"][j]), R0[j], win["U"][j], win["dt"])
        err = max(err, float(np.max(np.abs(zp - z[j]))))
    return err


def svs(B) -> str:
    return " ".join(f"{x:.3g}" for x in np.linalg.svd(B, compute_uv=False))


def fit_mode(mode: str, m, win: dict, Theta0, iters: int, orig_path: Path, out: Path) -> dict:
    """Fit one mode from Theta0, print its figures, save the refitted model and Theta."""
    t0 = time.time()
    R0 = fit_starts(win, Theta0, mode, win["r0"])
    s0 = window_stats(win, Theta0, mode, R0)
    c0 = cost_of(residuals(win, Theta0, mode, R0, jac=False)[0])
    say(f"before (best starts, Theta0): cost {c0:.6e}; mean tip err over window {1e3 * s0['mean_tip']:.4f} mm, "
        f"rms {1e3 * s0['rms']:.4f} mm, k=N {1e3 * s0['endpoint']:.4f} mm ({time.time() - t0:.1f} s)")
    Theta, R0, _ = lm_fit(win, Theta0, mode, R0, iters)
    s1 = window_stats(win, Theta, mode, R0)
    c1 = cost_of(residuals(win, Theta, mode, R0, jac=False)[0])
    say(f"after: cost {c1:.6e}; mean tip err over window {1e3 * s1['mean_tip']:.4f} mm, "
        f"rms {1e3 * s1['rms']:.4f} mm, k=N {1e3 * s1['endpoint']:.4f} mm ({time.time() - t0:.1f} s)")
    s2 = window_stats(win, Theta, mode, fit_starts(win, Theta, mode, R0))
    say(f"after (starts refitted for final Theta): mean {1e3 * s2['mean_tip']:.4f} mm, k=N {1e3 * s2['endpoint']:.4f} mm")
    mm = apply(mode, Theta, orig_path)
    K = len(win["starts"])
    chk = check_against_package(mm, win, Theta, mode, R0, np.arange(0, K, max(1, K // 25)))
    say(f"check against the package's roll-out (modified model file): max tip diff {chk:.3e} m")
    rest = m.q_nodes_[0]
    say(f"B(q_rest) sv before: {svs(m.coefficients(rest)['B'])}")
    say(f"B(q_rest) sv after:  {svs(mm.coefficients(rest)['B'])}")
    say(f"u_s at rest [N m] before {np.round(m.coefficients(rest)['u_s'], 3)} "
        f"after {np.round(mm.coefficients(rest)['u_s'], 3)}")
    np.save(out / f"theta_{mode}.npy", Theta)
    path = out / f"model8d_{mode}.npz"
    mm.save(path)
    say(f"saved {path} ({time.time() - t0:.0f} s)")
    return {"Theta": Theta, "path": path, "cost0": c0, "cost": c1, "endpoint": s1["endpoint"]}


# --- the benchmark ------------------------------------------------------------------------

def record_runs(row) -> dict:
    """The fitting and held-out runs: name -> (obs [m], U [N m], dt [s])."""
    robot = make_robot("long_arm")
    runs = {}
    for s in (7, 8):
        r = controlled_test_run(robot, 8.0, 10.0, 0.1, seed=s)
        runs[f"fast{s}"] = (np.asarray(r.obs), np.asarray(r.u), r.dt)
    for s in (101, 102, 103):
        t0 = time.time()
        r = run_episode(ASSMMPC(load_pretrained(row.recipe, "adiabatic", row.interpolation), row.settings),
                        ENV, seed=s)
        runs[f"cl{s}"] = (np.asarray(r.observables), np.asarray(r.inputs), robot.dt)
        say(f"shipped aSSM MPC, seed {s}: ISE {r.metrics['ise']:.4g} diverged {r.diverged} "
            f"({time.time() - t0:.0f} s, {len(r.inputs)} steps)")
    return runs


def dagger(args, row, m, win: dict, shared: dict, orig_path: Path, out: Path) -> dict:
    """DAgger-style rounds: the shared model's MPC on the fitting seeds records its own
    closed loops (the first ``--dagger-steps`` steps), their windows join the fitting set and
    the shared correction is refitted from the last one. Round name -> fit_mode's dict."""
    rounds, f = {}, shared
    for k in range(1, args.dagger + 1):
        ws = [win]
        for seed in (101, 102):
            t0 = time.time()
            r = run_episode(ASSMMPC(load_model(f["path"]), row.settings), ENV, seed=seed,
                            env_kwargs={"max_episode_steps": args.dagger_steps})
            obs, U = np.asarray(r.observables), np.asarray(r.inputs)
            ws.append(make_windows(m, obs, U, args.fit_horizon, args.stride))
            say(f"-- dagger round {k}: own loop seed {seed}, {len(U)} steps, ISE {r.metrics['ise']:.4g} "
                f"diverged {r.diverged}, {len(ws[-1]['starts'])} windows ({time.time() - t0:.0f} s)")
        win = concat_windows(ws)
        sub = out / f"dagger{k}"
        sub.mkdir(exist_ok=True)
        say(f"-- dagger round {k}: shared refit on {len(win['starts'])} windows, from the last Theta")
        f = rounds[f"dagger{k}"] = fit_mode("shared", m, win, f["Theta"], args.iters, orig_path, sub)
    return rounds


def score(name: str, pm, runs: dict) -> dict:
    """Best-start k = N errors (N in HORIZONS) and the window forecast (M = 5, N = 5) [m] on
    the held-out runs."""
    out = {}
    for rk in HELD_OUT:
        obs, U, dt = runs[rk]
        t0 = time.time()
        s = {f"best{N}": float(kstep_errors(pm, obs, U, dt, N)["best"][N]) for N in HORIZONS}
        s["window_fit"], s["window5"] = window_errors(pm, obs, U, dt, 5, 5)
        out[rk] = s
        say(f"{name:>8s} {rk:>6s}: best-start k=N " + " ".join(f" N={N} {1e3 * s[f'best{N}']:8.3f}" for N in HORIZONS)
            + f" mm | window (M=5,N=5) fit {1e3 * s['window_fit']:7.3f} k=5 {1e3 * s['window5']:8.3f} mm"
            f"  ({time.time() - t0:.0f} s)")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="data/long_arm_s0.npz", help="probing data file (default data/long_arm_s0.npz)")
    ap.add_argument("--modes", nargs="+", choices=MODES, default=["shared", "replace"],
                    help="the corrections to fit (default: shared replace; replace and affine start "
                         "from the shared fit, which is fitted for them where not asked)")
    ap.add_argument("--fit-horizon", type=at_least(1), default=20, metavar="N",
                    help="steps per fitting window (default 20)")
    ap.add_argument("--stride", type=at_least(1), default=5, help="steps between fitting windows (default 5)")
    ap.add_argument("--iters", type=at_least(1), default=60,
                    help="Levenberg-Marquardt iterations at most (default 60)")
    ap.add_argument("--closed-loop", type=int, nargs="*", default=[101, 103], metavar="SEED",
                    help="training seeds of LongArm-Random-v0 to run the aSSM MPC on with each "
                         "refitted model (default 101 103; none: give the option alone)")
    ap.add_argument("--observers", nargs="+", choices=OBSERVERS, default=["chart", "mhe"],
                    help="the closed loops' observers (default: chart mhe; chart is the row's)")
    ap.add_argument("--orig-closed-loop", action="store_true",
                    help="also the closed loops of the model before the refit (default off)")
    ap.add_argument("--dagger", type=at_least(0), default=0, metavar="K",
                    help="rounds of data from the refitted model's own closed loops (DAgger-style): "
                         "each runs the shared model's MPC on the fitting seeds 101 and 102 for "
                         "--dagger-steps steps, adds those windows to the fit, refits the shared "
                         "correction and scores it again (default 0)")
    ap.add_argument("--dagger-steps", type=at_least(10), default=250, metavar="N",
                    help="control steps of each own closed loop a DAgger round records (default "
                         "250: the first 5 s; 5000: whole episodes)")
    ap.add_argument("--out", default=None, metavar="DIR",
                    help="where the model files and corrections go (default: a temporary directory)")
    args = ap.parse_args(argv)
    check_args(ap, args.data, args.closed_loop)
    modes = [m for m in MODES if m in args.modes]
    fitted = ["shared"] + [m for m in modes if m != "shared"]       # shared: the others' start
    t_start = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out or tmp)
        out.mkdir(parents=True, exist_ok=True)
        row = closed_loop("long_arm")
        t0 = time.time()
        model = learn(load_dataset(args.data), ["adiabatic"], [row.interpolation],
                      **MODELS["8d_spectral"])[f"adiabatic_{row.interpolation}"]
        orig_path = out / "model8d_orig.npz"
        model.save(orig_path)
        say(f"== 8D spectral model ({MODELS['8d_spectral']}) learned in {time.time() - t0:.1f} s: {orig_path}")
        runs = record_runs(row)

        m = load_model(orig_path)
        N, stride = args.fit_horizon, args.stride
        ws = [make_windows(m, runs[k][0], runs[k][1], N, stride) for k in FIT_RUNS]
        win = concat_windows(ws)
        say(f"== fit: {len(win['starts'])} windows (N={N}, stride {stride}; "
            + ", ".join(f"{k} {len(w['starts'])}" for k, w in zip(FIT_RUNS, ws)) + ")")
        say("interpolated B(q) over the windows: median sv " + " ".join(
            f"{x:.3g}" for x in np.median(np.linalg.svd(win["B"], compute_uv=False), 0)))
        d, n_u = win["B"].shape[1:]
        fits = {}
        for mode in fitted:
            if mode == "shared":
                Theta0 = np.zeros((d, n_u))
                start = "from 0"
            elif mode == "replace":
                Theta0 = m.coefficients(m.q_nodes_[0])["B"] + fits["shared"]["Theta"]
                start = "from B(q_rest) + the shared dB"
            else:
                Theta0 = np.zeros((d, 1 + m.q_nodes_.shape[1], n_u))
                Theta0[:, 0] = fits["shared"]["Theta"]
                Theta0 = Theta0.reshape(d, -1)
                start = "from the shared dB"
            say(f"-- {mode} ({start}" + ("; the others' start" if mode not in modes else "") + ")")
            fits[mode] = fit_mode(mode, m, win, Theta0, args.iters, orig_path, out)

        rounds = dagger(args, row, m, win, fits["shared"], orig_path, out) if args.dagger else {}

        say("== held-out scores [mm]")
        scores = {"orig": score("orig", SSMPlanningModel(load_model(orig_path)), runs)}
        for mode in modes:
            scores[mode] = score(mode, SSMPlanningModel(load_model(fits[mode]["path"])), runs)
        for name, f in rounds.items():
            scores[name] = score(name, SSMPlanningModel(load_model(f["path"])), runs)
        scores["koopman"] = score("koopman", load_koopman("long_arm"), runs)

        ise = {}
        if args.closed_loop:
            say(f"== closed loops on {ENV} [ISE]")
            paths = (([("orig", orig_path)] if args.orig_closed_loop else [])
                     + [(k, fits[k]["path"]) for k in modes] + [(k, f["path"]) for k, f in rounds.items()])
            for name, path in paths:
                for seed in args.closed_loop:
                    for obs in args.observers:
                        settings = (row.settings if obs == row.settings.estimate.observer
                                    else row.settings.replace(observer=obs))
                        t0 = time.time()
                        r = run_episode(ASSMMPC(load_model(path), settings), ENV, seed=seed)
                        ise[name, seed, obs] = np.inf if r.diverged else r.metrics["ise"]
                        say(f"{name:>8s} seed {seed} observer {obs}: ISE {r.metrics['ise']:.5g} "
                            f"diverged {r.diverged} ({time.time() - t0:.0f} s)")
        if args.out is None:
            say(f"(model files in the temporary {out}, removed now)")

    say(f"== summary: best-start k=N [mm] N={'/'.join(map(str, HORIZONS))}, window forecast (M=5, N=5) [mm]")
    for rk in HELD_OUT:
        for name, s in scores.items():
            say(f" {rk:>6s} {name:>8s} " + " / ".join(f"{1e3 * s[rk][f'best{N}']:.4g}" for N in HORIZONS)
                + f"   win {1e3 * s[rk]['window5']:.4g}")
    for mode, f in [*((m_, fits[m_]) for m_ in fitted), *rounds.items()]:
        say(f" fit {mode:>8s}: cost {f['cost0']:.6e} -> {f['cost']:.6e} [m^2], k=N {1e3 * f['endpoint']:.4f} mm")
    for (name, seed, obs), v in ise.items():
        say(f" closed loop {name:>8s} seed {seed} {obs:>5s}: ISE {v:.5g}")
    say(f"(total {time.time() - t_start:.0f} s)")

    heads = []
    for mode, f in [*((m_, fits[m_]) for m_ in modes), *rounds.items()]:
        heads += [f"{mode}_fit_cost_before={f['cost0']:.7g}", f"{mode}_fit_cost={f['cost']:.7g}",
                  f"{mode}_fit_kN_mm={1e3 * f['endpoint']:.5g}"]
    for name, s in scores.items():
        for rk in HELD_OUT:
            heads += [f"{name}_best{N}_{rk}_mm={1e3 * s[rk][f'best{N}']:.4g}" for N in HORIZONS]
            heads.append(f"{name}_window5_{rk}_mm={1e3 * s[rk]['window5']:.4g}")
    for mode in [*modes, *rounds]:
        heads += [f"{mode}_best5_{rk}_over_koopman={scores[mode][rk]['best5'] / scores['koopman'][rk]['best5']:.4g}"
                  for rk in HELD_OUT]
    heads += [f"{name}_ise_{seed}_{obs}={v:.5g}" for (name, seed, obs), v in ise.items()]
    for h in heads:
        say(h)
    return 0


if __name__ == "__main__":
    sys.exit(main())
