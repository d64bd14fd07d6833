"""Open-loop validation of the learned models.

- :func:`open_loop_validation`: the paper's open-loop validation (docs/methods.md,
  "Validation"): from a controlled test response
  never used for training, start predictions at a random half of its samples, simulate
  ``horizon`` seconds (0.05 s) under the recorded inputs with the model frozen at the
  start point (the MPC's model), NMTE per start point; mean wall time per prediction.
- :func:`plot_nmte_maps`: PNG scatter maps of the start points coloured by NMTE
  (x-y and z-x views for a 3-D tip, the single plane for a 2-D one).
- :func:`adiabatic_test_run` / :func:`pendulum_adiabatic_test`: the paper's double
  pendulum adiabatic test (docs/methods.md, "Validation"): a slow Perlin path of static angles traversed with
  epsilon = 0.005 (200 s), the static torques that hold it plus a chaotic Lorenz
  deviation delta * x(t) on the top-joint torque, predicted from rest over the whole run
  by each model (aSSM and first order scheduled on the known slow path, the zeroth order
  at the origin).

Tips are measured from the rest tip (the zero-input static tip: the arms' tip rests at
(0, 0, L)). NMTE normalisation of the open-loop maps: by default ``normalise="response"`` divides
each start point's mean error by the largest tip norm of the whole test response (so the
colours of different start points are comparable, and start points near the origin are
not penalised by a tiny scale); ``"window"`` uses the literal per-window definition.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from assm_gym.metrics import nmte, nmte_each

from .features import delay_embed
from .signals import lhs_signal, lorenz_signal


@dataclass
class OpenLoopResult:
    """Per-start-point open-loop errors: sample indices ``starts``, start tips ``z0``
    (K, n_w), ``nmte`` (K,) [%], ``mean_ms`` wall time per single prediction [ms]."""

    starts: np.ndarray
    z0: np.ndarray
    nmte: np.ndarray
    mean_ms: float
    horizon: float

    @property
    def mean(self) -> float:
        return float(np.mean(self.nmte))


def controlled_test_run(robot, duration: float, delta, knot_dt: float, seed: int,
                        u_center=None):
    """A controlled response from rest: u = u_center + u_d(t), u_d Latin-hypercube random
    (|u_d| <= delta), clipped to the box. Returns a ControlledRun."""
    from .data import ControlledRun

    rng = np.random.default_rng([seed, 99])
    uc = np.zeros(robot.n_u) if u_center is None else np.asarray(u_center, float)
    n = int(round(duration / robot.dt))
    U = np.stack([robot.check_input(u)[0] for u in
                  uc + lhs_signal(n, robot.dt, delta, knot_dt, rng, robot.n_u)])
    robot.reset()
    robot.state = robot.equilibrium(uc)
    z0 = robot.tip().copy()
    obs = robot.record(U)
    return ControlledRun(uc, obs[0].copy(), z0, obs, U, robot.dt, float(np.max(np.atleast_1d(delta))))


def open_loop_validation(model, run, horizon: float = 0.05, fraction: float = 0.5,
                         seed: int = 0, normalise: str = "response",
                         n_timing: int = 50) -> OpenLoopResult:
    """The open-loop validation (docs/methods.md, "Validation") of ``model`` on ``run``."""
    span = model.delay_span
    obs, U = np.asarray(run.obs, float), np.asarray(run.u, float)
    Y = delay_embed(obs, model.n_copies, model.stride)    # row j: sample k = j + span
    n_h = max(int(round(horizon / run.dt)), 1)
    cand = np.arange(span, U.shape[0] - n_h + 1)
    rng = np.random.default_rng(seed)
    K = max(int(round(fraction * cand.size)), 1)
    starts = np.sort(rng.choice(cand, size=K, replace=False))
    y0 = Y[starts - span]
    Ub = np.stack([U[k:k + n_h] for k in starts])
    rest = model.y_s0_ @ model.C_.T            # tips are measured from the rest tip
    tip = obs[:, model.tip_index_] - rest
    truth = np.stack([tip[k:k + n_h + 1] for k in starts])
    pred = model.simulate(y0, Ub).z - rest
    if normalise == "window":
        err = nmte_each(pred, truth)
    elif normalise == "response":
        err = nmte_each(pred, truth, scale=np.max(np.linalg.norm(tip, axis=1)))
    else:
        raise ValueError("normalise must be 'response' or 'window'")
    err = np.where(np.isfinite(err), err, np.inf)
    # wall time of one prediction (local model + simulation), as an MPC would call it
    sel = starts[rng.choice(K, size=min(n_timing, K), replace=False)]
    t0 = time.perf_counter()
    for k in sel:
        model.simulate(Y[k - span], U[k:k + n_h])
    mean_ms = 1e3 * (time.perf_counter() - t0) / len(sel)
    return OpenLoopResult(starts, tip[starts] + rest, err, mean_ms, horizon)


def plot_nmte_maps(results: dict, path, title: str = "", vmax: float | None = None,
                   units: str = "") -> str:
    """Scatter the start points of each OpenLoopResult coloured by NMTE; write a PNG.

    One column per model; rows: the x-y view and, for a 3-D tip, the z-x view.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(results)
    w = results[names[0]].z0.shape[1]
    views = [(0, 1)] + ([(2, 0)] if w >= 3 else [])
    allv = np.concatenate([np.clip(r.nmte, 0, 1e6) for r in results.values()])
    vmax = float(np.percentile(allv, 95)) if vmax is None else vmax
    fig, axes = plt.subplots(len(views), len(names), figsize=(3.6 * len(names), 3.3 * len(views)),
                             squeeze=False, constrained_layout=True)
    labels = ["x", "y", "z"] if w >= 3 else ["theta1", "theta2"]
    sc = None
    for j, n in enumerate(names):
        r = results[n]
        order = np.argsort(r.nmte)
        for i, (a, b) in enumerate(views):
            ax = axes[i][j]
            sc = ax.scatter(r.z0[order, a], r.z0[order, b], c=np.clip(r.nmte[order], 0, vmax),
                            cmap="RdYlGn_r", vmin=0, vmax=vmax, s=6)
            ax.set_xlabel(f"{labels[a]} {units}")
            ax.set_ylabel(f"{labels[b]} {units}")
            if i == 0:
                ax.set_title(f"{n}\nmean NMTE {np.mean(r.nmte):.2f}%, {r.mean_ms:.2f} ms", fontsize=9)
    fig.colorbar(sc, ax=axes, label="NMTE [%]", shrink=0.8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


# -- the double pendulum's adiabatic test (docs/methods.md, "Validation") ----------------------------------
def adiabatic_test_run(robot, delta: float, eps: float = 0.005, seed: int = 0,
                       half_width: float = np.pi / 9, n_cells: int = 4, lorenz_rate: float = 1.0,
                       direction=(1.0, 0.0)):
    """Run the pendulum along a slow Perlin path of static angles plus a Lorenz deviation.

    Returns (q, U, obs): the static angles at step midpoints (T, 2) [rad], the applied
    torques (T, 2) [N m] and the observables (T+1, 4) from rest; T = 1 / (eps dt) steps.
    """
    from assm_gym.tasks import UnitSignals

    n = int(round(1.0 / eps / robot.dt))
    t_mid = (np.arange(n) + 0.5) * robot.dt
    path = UnitSignals(2, n_cells, seed)
    q = half_width * path(np.clip(eps * t_mid, 0.0, 1.0))
    u_s = np.stack([robot.static_input(qi) for qi in q])
    ud = 0.0 if delta == 0 else delta * lorenz_signal(n, robot.dt, np.random.default_rng([seed, 7]),
                                                      lorenz_rate)[:, None] * np.asarray(direction)
    U = np.stack([robot.check_input(u)[0] for u in u_s + ud])
    robot.reset()
    return q, U, robot.record(U)


def pendulum_adiabatic_test(models: dict, robot, deltas=(0.0, 1.2, 3.2), eps: float = 0.005,
                            seed: int = 0, **kw) -> dict:
    """NMTE [%] of the rod angles predicted over the whole run, per delta and model.

    Models with a non-zeroth variant are scheduled on the known slow path (eq.
    perturbed_assm); the zeroth order runs from the origin. Returns
    {delta: {"nmte": {name: %}, "t", "z_true", "z_pred": {name: (T+1, 2)}}}.
    """
    runs = [adiabatic_test_run(robot, dl, eps, seed, **kw) for dl in deltas]
    q = runs[0][0]                                   # the same slow path for every delta
    Y0 = np.stack([obs[0] for _, _, obs in runs])
    Ub = np.stack([U for _, U, _ in runs])
    preds = {}
    for name, m in models.items():
        preds[name] = m.simulate(Y0, Ub, schedule=None if m.variant == "zeroth" else q).z
    out = {}
    for i, dl in enumerate(deltas):
        obs = runs[i][2]
        z_true = obs[:, :2]
        zp = {name: z[i] for name, z in preds.items()}
        errs = {name: (nmte(z, z_true) if np.all(np.isfinite(z)) else float("inf"))
                for name, z in zp.items()}
        out[float(dl)] = {"nmte": errs, "t": np.arange(len(obs)) * robot.dt, "z_true": z_true,
                          "z_pred": zp, "q": q, "u": runs[i][1]}
    return out


def plot_adiabatic_test(res: dict, path, window=(50.0, 150.0)) -> str:
    """Time series of theta1 (true and predicted) per delta; write a PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    deltas = list(res)
    fig, axes = plt.subplots(len(deltas), 1, figsize=(10, 2.6 * len(deltas)), squeeze=False,
                             constrained_layout=True)
    for ax, dl in zip(axes[:, 0], deltas):
        r = res[dl]
        t = r["t"]
        sel = (t >= window[0]) & (t <= window[1]) if dl else slice(None)
        ax.plot(t[sel], r["z_true"][sel, 0], "k", lw=2.0, label="full model")
        for name, z in r["z_pred"].items():
            ax.plot(t[sel], z[sel, 0], lw=1.0, label=f"{name} ({r['nmte'][name]:.2f}%)")
        ax.set_ylabel("theta1 [rad]")
        ax.set_title(f"delta = {dl}", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("t [s]")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


def long_prediction(model, run, reanchor_s: float = 0.1) -> float:
    """NMTE [%] of the tip (from the rest tip) predicted over a whole controlled run from
    its start: the zeroth order runs free, the other variants re-anchor their local model
    on the predicted state every ``reanchor_s`` seconds (schedule="state")."""
    span = model.delay_span
    rest = model.y_s0_ @ model.C_.T
    y0 = model.delay_vector(run.obs[:span + 1])
    U = run.u[span:]
    truth = run.obs[span:, model.tip_index_] - rest
    sched = None if model.variant == "zeroth" else "state"
    z = model.simulate(y0, U, schedule=sched,
                       reanchor=max(1, int(round(reanchor_s / run.dt)))).z - rest
    return nmte(z, truth) if np.all(np.isfinite(z)) else float("inf")


__all__ = ["OpenLoopResult", "long_prediction", "open_loop_validation", "controlled_test_run", "plot_nmte_maps",
           "adiabatic_test_run", "pendulum_adiabatic_test", "plot_adiabatic_test"]
