"""Koopman static pregain (Haggerty et al. 2023), as the seed's appendix A.2 builds it.

Observable: the tip and one delay, y(t) = (z(t - tau), z(t)) in R^{2 n_w}, tau = one
control step (the paper's {z(t), z(t + tau)} shifted by one step, so that it is
measurable now). Model (the "dynamic Koopman operator"), continuous time:

    y_dot = A y + B u,       {A, B} = argmin ||Y_dot - A Y - B U||^2     (appendix A.2)

fitted by least squares on the controlled runs that the aSSM's control calibration uses
(the probing data file's runs about every static point and the large-input run about the
origin), with Y_dot by the same central finite difference (order 8) and the same input
sample convention (the mean of the two steps a sample joins) as ``calibrate_B``.
The static map ("Koopman static operator") u_s = G z_s is fitted on the file's static
points by ridge regression, G = U Z^T (Z Z^T + lam I)^-1 (methods.md, Baselines).

Controllers (:class:`KoopmanLQR`, the paper's form): u = -K (y - Gamma_y) + G Gamma(t),
clipped to the input box, Gamma_y = (Gamma(t - tau), Gamma(t)) the target lifted as y is.
K is the *discrete-time* LQR gain of the zero-order-hold discretisation of (A, B) at the
control period (``solve_discrete_are``): the controller is sampled and holds u over each
step, which is the Riccati-difference setting of the appendix; Q = C^T Qz C with
z(t) = C y, R = Ru. ``koopman-mpc`` plans with the same linear model on the shared MPC
core (:class:`KoopmanModel` is a ``PlanningModel``), with G Gamma as the input-cost
centre (the core's "target" input cost).

Command line (``assm-koopman``)::

    python -m baselines.koopman data/trunk_s0.npz -o baselines/models/trunk_koopman.npz
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from controllers.base import Controller, EpisodeSpec
from controllers.ssm import SSMFileError, finite_difference, load_dataset
from controllers.ssm.fileio import atomic_write_npz, read_npz, to_jsonable
from controllers.mpc.qp import weight_root

KIND = "koopman_model"
VERSION = 1
MODELS = Path(__file__).parent / "models"

# LQR weights per robot: the paper's where it has them (trunk Qz = I, Ru = 1e-3 I;
# short arm Qz = 10 I, Ru = 1.5 I; long arm Qz = 100 I, Ru = 0.01 I), the aSSM MPC's
# preset for the pendulum (the paper runs no Koopman on it).
LQR_PRESETS: dict[str, dict] = {
    "double_pendulum": dict(Qz=10.0, Ru=1e-2),
    "trunk": dict(Qz=1.0, Ru=1e-3),
    "short_arm": dict(Qz=10.0, Ru=1.5),
    "long_arm": dict(Qz=100.0, Ru=0.01),
}



# -- fitting ---------------------------------------------------------------------------------
def lift(z: np.ndarray) -> np.ndarray:
    """Delay pairs y_k = (z_{k-1}, z_k) of a tip sequence z (T, n_w) -> (T - 1, 2 n_w)."""
    z = np.asarray(z, float)
    return np.concatenate([z[:-1], z[1:]], axis=1)


def samples_of_run(z: np.ndarray, u: np.ndarray, dt: float, fd_order: int = 8):
    """(Y, Y_dot, U) regression samples of one run: tips z (T + 1, n_w) at the steps,
    inputs u (T, n_u) held over each step. The input at a sample is the mean of the two
    steps it joins (as ``calibrate_B``); Y_dot a central difference of order ``fd_order``."""
    u = np.asarray(u, float)
    u_at = np.empty((len(z), u.shape[1]))
    u_at[1:-1] = 0.5 * (u[:-1] + u[1:])
    u_at[0], u_at[-1] = u[0], u[-1]
    Y = lift(z)                      # sample k = j + 1
    m = fd_order // 2
    Yd = finite_difference(Y, dt, fd_order)
    return Y[m:len(Y) - m], Yd, u_at[1:][m:len(Y) - m]


def fit_lti(Y: np.ndarray, Yd: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least squares [A B] = argmin ||Y_dot - A Y - B U||^2 over the rows of Y (N, n),
    Y_dot (N, n), U (N, n_u); columns are scaled to unit RMS before the solve."""
    X = np.concatenate([Y, U], axis=1)
    scale = np.sqrt(np.mean(X ** 2, axis=0))
    scale[scale == 0] = 1.0
    W, *_ = np.linalg.lstsq(X / scale, Yd, rcond=None)
    AB = (W / scale[:, None]).T
    n = Y.shape[1]
    return AB[:, :n], AB[:, n:]


def fit_static_gain(Z: np.ndarray, U: np.ndarray, ridge: float = 1e-8) -> np.ndarray:
    """G (n_u, n_w) of u_s = G z_s over static points Z (N, n_w), U (N, n_u):
    G = U^T Z (Z^T Z + lam I)^-1 with lam = ``ridge`` * trace(Z^T Z) / n_w."""
    Z, U = np.asarray(Z, float), np.asarray(U, float)
    ZZ = Z.T @ Z
    lam = float(ridge) * np.trace(ZZ) / Z.shape[1]
    return np.linalg.solve(ZZ + lam * np.eye(Z.shape[1]), Z.T @ U).T


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation (A_d, B_d) of x_dot = A x + B u over h [s]."""
    n, m = B.shape
    E = expm(h * np.block([[A, B], [np.zeros((m, n + m))]]))
    return E[:n, :n], E[:n, n:]


def lqr_gain(A, B, Q, R, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete LQR on the ZOH discretisation at h: K = (R + B_d^T P B_d)^-1 B_d^T P A_d,
    P from ``solve_discrete_are``. Returns (K, P)."""
    Ad, Bd = zoh(A, B, h)
    P = solve_discrete_are(Ad, Bd, Q, R)
    K = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    return K, P


def _weight(w, n: int, what: str) -> np.ndarray:
    """The weight matrix W (n, n) of a scalar, a diagonal (n,) or a matrix (checked as the
    MPC core checks its weights)."""
    L = weight_root(w, n, what)
    return L.T @ L


# -- the model -------------------------------------------------------------------------------
class _LinearLocal:
    """The Koopman model as the MPC core's LocalModel: dy/dt = A y + B u, z = C y."""

    def __init__(self, model: "KoopmanModel") -> None:
        self.m = model
        self.u_s = np.full(model.n_u, np.nan)     # a linear model has no static point
        self._zoh: dict = {}

    def rhs(self, r, u):
        return np.asarray(r, float) @ self.m.A.T + np.asarray(u, float) @ self.m.B.T

    def step(self, r, u, h: float):
        if h not in self._zoh:
            self._zoh[h] = zoh(self.m.A, self.m.B, h)
        Ad, Bd = self._zoh[h]
        return np.asarray(r, float) @ Ad.T + np.asarray(u, float) @ Bd.T

    def linearise(self, r_ref, u_ref):
        from controllers.mpc.model import Linearisation
        N, m = len(r_ref), self.m
        rep = lambda a: np.broadcast_to(a, (N,) + a.shape).copy()   # noqa: E731
        return Linearisation(A=rep(m.A), B=rep(m.B), c=np.zeros((N, m.dim)), H=rep(m.C),
                             g=np.zeros((N, m.n_w)))


@dataclass
class KoopmanModel:
    """The fitted Koopman static-pregain model (see the module docstring).

    Attributes:
        robot, dt: the robot it is for and its control period [s] (= tau).
        A (2 n_w, 2 n_w) [1/s], B (2 n_w, n_u) [workspace units / (s input unit)]: the
            continuous-time model of y = (z(t - tau), z(t)).
        G (n_u, n_w): the static map u_s = G z_s [input units / workspace unit].
        tip_index: which observable entries are the tip.
        u_low, u_high: the robot's input box.
        settings: fit settings (fd_order, ridge); info: fit figures, data hash, times.
    """

    robot: str
    dt: float
    A: np.ndarray
    B: np.ndarray
    G: np.ndarray
    tip_index: np.ndarray
    u_low: np.ndarray
    u_high: np.ndarray
    settings: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    hash: str = ""

    variant = "koopman"
    privileged = False
    n_history = 2

    @property
    def n_w(self) -> int:
        return self.G.shape[1]

    @property
    def n_u(self) -> int:
        return self.G.shape[0]

    @property
    def dim(self) -> int:
        return self.A.shape[0]

    @property
    def C(self) -> np.ndarray:
        """z(t) = C y: the current copy."""
        return np.eye(self.dim)[self.n_w:]

    # -- PlanningModel protocol ------------------------------------------------------
    def check(self, spec: EpisodeSpec) -> None:
        """Raise ValueError unless the episode's robot, dt, n_u and n_w are this model's."""
        got = (spec.robot_name, float(spec.dt), int(spec.n_u), int(spec.n_w))
        want = (self.robot, float(self.dt), self.n_u, self.n_w)
        if got[0] != want[0] or abs(got[1] - want[1]) > 1e-12 or got[2:] != want[2:]:
            raise ValueError(f"Koopman model for (robot, dt, n_u, n_w) = {want}, episode has {got}")

    def lifted(self, history: np.ndarray) -> np.ndarray:
        """y now from the last two observables (oldest first); one sample counts as rest."""
        h = np.atleast_2d(np.asarray(history, float))[:, self.tip_index]
        if len(h) == 1:
            h = np.concatenate([h, h])
        return np.concatenate([h[-2], h[-1]])

    def localise(self, history: np.ndarray, spec=None):
        """(the linear model, y0 = (z(t - tau), z(t))) from the observable history."""
        if not hasattr(self, "_local"):
            self._local = _LinearLocal(self)
        return self._local, self.lifted(history)

    def static_inputs(self, z: np.ndarray) -> np.ndarray:
        """G Gamma for targets z (N, n_w) -> (N, n_u) (not clipped)."""
        return np.atleast_2d(np.asarray(z, float)) @ self.G.T

    # -- predictions ---------------------------------------------------------------------
    def simulate(self, y0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """y at the steps (T + 1, dim) from y0 under inputs u (T, n_u) held over each step."""
        Ad, Bd = zoh(self.A, self.B, self.dt)
        y = np.empty((len(u) + 1, self.dim))
        y[0] = y0
        for k, uk in enumerate(np.asarray(u, float)):
            y[k + 1] = Ad @ y[k] + Bd @ uk
        return y

    # -- files -----------------------------------------------------------------------------
    def save(self, path) -> str:
        """Write the model atomically (kind ``koopman_model``); returns its content hash."""
        meta = {"kind": KIND, "format_version": VERSION, "robot": self.robot, "dt": self.dt,
                "settings": to_jsonable(self.settings), "info": to_jsonable(self.info)}
        arrays = {"A": self.A, "B": self.B, "G": self.G, "tip_index": np.asarray(self.tip_index),
                  "u_low": self.u_low, "u_high": self.u_high}
        self.hash = atomic_write_npz(path, meta, arrays)
        return self.hash

    @classmethod
    def load(cls, path) -> "KoopmanModel":
        """Read a file written by :meth:`save`; raises SSMFileError if it is not one."""
        meta, a = read_npz(path, KIND, (VERSION,))
        try:
            return cls(meta["robot"], float(meta["dt"]), a["A"], a["B"], a["G"], a["tip_index"],
                       a["u_low"], a["u_high"], meta.get("settings", {}), meta.get("info", {}),
                       meta["hash"])
        except KeyError as e:
            raise SSMFileError(f"{path}: Koopman model lacks the field {e}") from None


def fit(data, fd_order: int = 8, ridge: float = 1e-8) -> KoopmanModel:
    """Fit a :class:`KoopmanModel` on a probing data set (a ProbeData or its path)."""
    if not hasattr(data, "controlled"):
        data = load_dataset(data)
    if not data.controlled:
        raise ValueError("the data set has no controlled runs to fit A, B on")
    t0 = time.perf_counter()
    idx = np.asarray(data.tip_index, int)
    runs = list(data.controlled) + ([data.large] if data.large is not None else [])
    parts = [samples_of_run(r.obs[:, idx], r.u, data.dt, fd_order) for r in runs]
    Y, Yd, U = (np.concatenate(p) for p in zip(*parts))
    A, B = fit_lti(Y, Yd, U)
    G = fit_static_gain(data.z_s, data.u_s, ridge)
    res = Yd - Y @ A.T - U @ B.T
    static_res = data.u_s - data.z_s @ G.T
    info = {"data_hash": data.hash, "n_samples": int(len(Y)), "n_runs": len(runs),
            "n_static": int(len(data.u_s)), "fit_s": round(time.perf_counter() - t0, 3),
            "ydot_rel_residual": float(np.linalg.norm(res) / np.linalg.norm(Yd)),
            "static_rel_residual": float(np.linalg.norm(static_res) /
                                         max(np.linalg.norm(data.u_s), 1e-300)),
            "max_real_eig": float(np.max(np.linalg.eigvals(A).real))}
    return KoopmanModel(data.robot, float(data.dt), A, B, G, idx, np.asarray(data.u_low, float),
                        np.asarray(data.u_high, float), {"fd_order": fd_order, "ridge": ridge},
                        info)


def load_koopman(what) -> KoopmanModel:
    """A Koopman model from a file path or the shipped one of a robot name."""
    p = Path(what)
    if not p.suffix and (MODELS / f"{what}_koopman.npz").is_file():
        p = MODELS / f"{what}_koopman.npz"
    return KoopmanModel.load(p)


# -- the paper's controller ------------------------------------------------------------------
class KoopmanLQR(Controller):
    """u = -K (y - Gamma_y) + G Gamma(t), clipped to the input box (appendix A.2).

    y = (z(t - dt), z(t)) from the observed tips, Gamma_y = (Gamma(t - dt), Gamma(t));
    at the first step both copies are the current ones. K: discrete LQR (:func:`lqr_gain`)
    for Q = C^T Qz C, R = Ru (scalars, diagonals or matrices; workspace and input units).
    """

    name = "koopman-lqr"

    def __init__(self, model: KoopmanModel, Qz=None, Ru=None) -> None:
        p = LQR_PRESETS.get(model.robot, {})
        self.model = model
        self.Qz = p.get("Qz", 1.0) if Qz is None else Qz
        self.Ru = p.get("Ru", 1e-3) if Ru is None else Ru
        m = model
        Q = m.C.T @ _weight(self.Qz, m.n_w, "Qz") @ m.C
        self.K, _ = lqr_gain(m.A, m.B, Q, _weight(self.Ru, m.n_u, "Ru"), m.dt)

    def reset(self, spec: EpisodeSpec) -> None:
        super().reset(spec)
        self.model.check(spec)
        self._prev = None

    def act(self, obs, info):
        z, target, _ = self.spec.split(obs)
        zp, tp = (z, target) if self._prev is None else self._prev
        self._prev = (z, target)
        e = np.concatenate([zp - tp, z - target])
        u = -self.K @ e + self.model.G @ target
        return np.clip(u, self.spec.u_low, self.spec.u_high)


def koopman_lqr(env_id: str, **overrides) -> KoopmanLQR:
    """The ``koopman-lqr`` entry: the shipped model of the env's robot, the LQR preset."""
    from controllers.mpc import env_family
    return KoopmanLQR(load_koopman(env_family(env_id)[0]), **overrides)


def koopman_mpc(env_id: str, preset: str = "paper", **overrides):
    """The ``koopman-mpc`` entry: the shipped linear model on the MPC core with the Koopman
    row of the closed-loop table for the env's (robot, task family)
    (``controllers.mpc.closed_loop(..., model="koopman")``). The default "paper" preset is
    the seed's comparison (the aSSM's Qz, Ru on the trunk; the paper's Koopman Ru on the
    arms: short 1.5, long 0.01) with G Gamma as the input-cost centre; ``preset="tuned"``
    is the Koopman MPC's own best setting of the recorded sweep
    (``benchmarks/mpc_sweep.py``)."""
    from controllers.mpc import MPC, closed_loop, env_family
    robot, family = env_family(env_id)
    settings = closed_loop(robot, family, preset, model="koopman").settings
    return MPC(load_koopman(robot), settings, name="koopman-mpc", **overrides)


# -- command line ------------------------------------------------------------------------------
def main(argv=None) -> int:
    """Entry point of ``assm-koopman``: learn a Koopman model from a probing data file."""
    ap = argparse.ArgumentParser(prog="assm-koopman", description="Fit the Koopman static-"
                                 "pregain model (y = tip and one delay; y_dot = A y + B u on the "
                                 "controlled runs; u_s = G z_s on the static points) from a "
                                 "probing data file and write a model file.")
    ap.add_argument("data", help="probing data file (assm-probe output)")
    ap.add_argument("-o", "--out", help="model file (default models/<robot>_koopman.npz in the "
                                        "current folder, untracked; the shipped ones are "
                                        "baselines/models/<robot>_koopman.npz, which only an "
                                        "explicit -o replaces)")
    ap.add_argument("--fd-order", type=int, default=8,
                    help="central-difference order for y_dot (default 8)")
    ap.add_argument("--ridge", type=float, default=1e-8,
                    help="ridge of G, relative to trace(Z^T Z) / n_w (default 1e-8)")
    args = ap.parse_args(argv)
    try:
        data = load_dataset(args.data)
        model = fit(data, args.fd_order, args.ridge)
    except (SSMFileError, ValueError) as e:
        print(f"assm-koopman: {e}", file=sys.stderr)
        return 2
    out = Path(args.out or Path("models") / f"{data.robot}_koopman.npz")
    model.info["data_file"] = Path(args.data).name
    h = model.save(out)
    i = model.info
    print(f"{data.robot}: A {model.A.shape}, B {model.B.shape}, G {model.G.shape} from "
          f"{i['n_samples']} samples of {i['n_runs']} runs and {i['n_static']} static points "
          f"in {i['fit_s']:.2f} s")
    print(f"relative residuals: y_dot {i['ydot_rel_residual']:.3g}, static "
          f"{i['static_rel_residual']:.3g}; max Re eig(A) {i['max_real_eig']:.3g} 1/s")
    print(f"wrote {out} (hash {h[:12]}); score it: assm-leaderboard --quick --model {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
