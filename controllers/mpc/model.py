"""What the MPC core plans with: a small local-model protocol, independent of the method.

At every control step the core hands a :class:`PlanningModel` the observable history and
gets back a :class:`LocalModel` in reduced coordinates r (d,) with the current r0. The
core only ever asks the local model for its vector field, one integration step and its
affine :class:`Linearisation` along a plan; the aSSM (controllers/assm_mpc.py), Koopman
and TPWL (baselines/) are such models.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Linearisation", "LocalModel", "PlanningModel", "backward_euler", "fit_start",
           "rollout", "tips_along"]


@dataclass
class Linearisation:
    """Affine model along a reference (r_k, u_k), k = 0..N-1:

    dr/dt ~ A_k r + B_k u + c_k,   z ~ H_k r + g_k  (u the total input).
    """

    A: np.ndarray   # (N, d, d)
    B: np.ndarray   # (N, d, n_u)
    c: np.ndarray   # (N, d)
    H: np.ndarray   # (N, n_w, d)
    g: np.ndarray   # (N, n_w)

    def backward_euler(self, h: float):
        """The discrete model of each step, :func:`backward_euler`."""
        return backward_euler(self.A, self.B, self.c, h)


def backward_euler(A, B, c, h: float):
    """r_{k+1} = A_d r_k + B_d u_{k+1} + c_d, the backward-Euler step of dr/dt = A r + B u + c
    over h [s]: A_d = (I - h A)^-1, B_d = h A_d B, c_d = h A_d c; batched over leading axes."""
    M = np.linalg.inv(np.eye(A.shape[-1]) - h * A)
    return M, h * M @ B, h * np.einsum("...ij,...j->...i", M, c)


@runtime_checkable
class LocalModel(Protocol):
    """A model frozen at one control step (batched over a leading axis of N plan steps).

    ``u_s`` is its static input (n_u,) (NaN where it has none): the input that holds r = 0.
    """

    u_s: np.ndarray

    def rhs(self, r: np.ndarray, u: np.ndarray) -> np.ndarray:
        """dr/dt for r (N, d) under the total physical input u (N, n_u)."""

    def step(self, r: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
        """r after h [s] with u held."""

    def linearise(self, r_ref: np.ndarray, u_ref: np.ndarray) -> Linearisation:
        """The continuous-time affine model (A, B, c, H, g) at each (r_k, u_k)."""


@runtime_checkable
class PlanningModel(Protocol):
    """A reduced model the MPC core can plan with.

    Attributes:
        robot: the robot it was built for (``EpisodeSpec.robot_name``).
        dt: the control period it was built at [s].
        n_u, n_w, dim: inputs, workspace dimension, reduced dimension d.
        n_history: samples of ``info["observable"]`` the core keeps (oldest first).
        variant: a short label (leaderboard names, e.g. "adiabatic", "koopman").
        privileged: whether :meth:`localise` reads the simulator (``spec.robot``).
    """

    robot: str
    dt: float
    n_u: int
    n_w: int
    dim: int
    n_history: int
    variant: str
    privileged: bool

    def check(self, spec) -> None:
        """Raise ``ValueError`` if the model does not fit the episode's robot and env."""

    def localise(self, history: np.ndarray, spec) -> tuple[LocalModel, np.ndarray]:
        """(the local model at the current observation, its reduced state r0 (d,))."""

    def static_inputs(self, z: np.ndarray) -> np.ndarray | None:
        """The learned static inputs (N, n_u) whose static tips are the targets z (N, n_w)
        (NaN where unknown), or ``None`` if the model has no static map."""


def rollout(loc, r0, U, h: float) -> np.ndarray:
    """r (N+1, d) of the local model ``loc`` from r0 (d,) under the inputs U (N, n_u), each
    held over a step of h [s] (``loc.step``); overflow runs on to inf / NaN silently (the
    callers check). The one roll-out of the MPC core, its diagnostics and benchmarks."""
    r0 = np.asarray(r0, float)
    rs = np.empty((len(U) + 1, r0.shape[0]))
    rs[0] = r = r0
    with np.errstate(all="ignore"):
        for k, u in enumerate(U):
            r = loc.step(r, u, h)
            rs[k + 1] = r
    return rs


def tips_along(loc, r0, U, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(r (N+1, d), tips z (N+1, n_w)) of the local model ``loc`` from r0 under the inputs
    U (N, n_u), each held over a step of h [s] (the tip by its linearisation, z = H r + g)."""
    rs = rollout(loc, r0, U, h)
    lin = loc.linearise(rs, np.concatenate([U[:1], U]))
    return rs, np.einsum("nij,nj->ni", lin.H, rs) + lin.g


def fit_start(loc, r0, U, Z, h: float, tol: float = 1e-10) -> tuple[np.ndarray, np.ndarray]:
    """The roll-out (r, tips) under U (N, n_u) from the start state whose tips fit Z
    (N+1, n_w) best in least squares (Levenberg-Marquardt from r0 where there are as many
    residuals as unknowns; a non-finite residual counts 1e6)."""
    from scipy.optimize import least_squares

    def residual(r):
        with np.errstate(all="ignore"):
            e = (tips_along(loc, r, U, h)[1] - Z).reshape(-1)
        return np.where(np.isfinite(e), e, 1e6)

    x0 = np.asarray(r0, float)
    method = "lm" if np.size(Z) >= x0.size else "trf"
    fit = least_squares(residual, x0, method=method, xtol=tol, ftol=tol)
    with np.errstate(all="ignore"):
        return tips_along(loc, fit.x, U, h)
