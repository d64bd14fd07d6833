"""The local SSM-reduced model: the model frozen at one static point, and its Jacobians.

A :class:`LocalSSM` holds r = V^T (y - y_s), dr/dt = R phi_r(r) + B (u - u_s),
y = y_s + W phi_w(r), z = C y (the constraint of the paper's eq. aSSM_mpc), simulates it
(:func:`.features.rk4`) and linearises it along a reference (:class:`Linearisation`,
analytic Jacobians). Its coefficients may carry leading batch axes (one local model per
start point, integrated in one batch). An unbatched model (the MPC's) evaluates ``rhs`` on
rows of r, ``step`` and ``linearise`` by the numba kernels of :mod:`.kernels` (the same
equations without numpy's per-call overhead).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..mpc.model import Linearisation
from . import kernels
from .features import _evaluator, rk4


@dataclass
class Prediction:
    """A simulated response: times t (T+1,) [s], reduced r (..., T+1, d), delay vectors y
    (..., T+1, dim y), tips z (..., T+1, n_w)."""

    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    z: np.ndarray


@dataclass
class LocalSSM:
    """One frozen SSM-reduced model (coefficients may carry leading batch axes).

    V (p, d) chart, W (p, m_w) parametrisation, R (d, m_r) reduced dynamics, B (d, n_u)
    control matrix, u_s (n_u,) static input, y_s (p,) static delay vector, C (n_w, p)
    the tip selector; ``exps_w``, ``exps_r`` the monomial exponents of W and R.
    """

    V: np.ndarray
    W: np.ndarray
    R: np.ndarray
    B: np.ndarray
    u_s: np.ndarray
    y_s: np.ndarray
    C: np.ndarray
    exps_w: np.ndarray
    exps_r: np.ndarray
    dt: float
    _ev_w: object = field(default=None, repr=False)
    _ev_r: object = field(default=None, repr=False)

    def __post_init__(self):
        self._ev_w = _evaluator(self.exps_w)
        self._ev_r = _evaluator(self.exps_r)
        # one frozen model (no batch axes): the kernels' (R, B, u_s, first, steps) of rhs
        self._kernel = None
        if self.R.ndim == 2 and self.B.ndim == 2 and np.ndim(self.u_s) == 1:
            self._kernel = tuple(np.ascontiguousarray(a, float) for a in (self.R, self.B, self.u_s)
                                 ) + self._ev_r.tables[:2]

    @cached_property
    def _output_map(self):
        """(CW, Cy): z = Cy + CW phi_w(r), for the kernels."""
        return (np.ascontiguousarray(self.C @ self.W, float),
                np.ascontiguousarray(self.C @ self.y_s, float))

    @property
    def dim(self) -> int:
        return self.V.shape[-1]

    def reduce(self, y) -> np.ndarray:
        """r = V^T (y - y_s) for delay vectors y (..., p)."""
        return np.einsum("...pd,...p->...d", self.V, np.asarray(y, float) - self.y_s)

    def carry(self, other: "LocalSSM", r) -> np.ndarray:
        """A state r of the local model ``other`` in this one's coordinates: reduce(other.lift(r))."""
        return self.reduce(other.lift(r))

    def rhs(self, r, u) -> np.ndarray:
        """dr/dt = R phi_r(r) + B (u - u_s)."""
        r, u = np.asarray(r, float), np.asarray(u, float)
        if self._kernel is not None and r.ndim == 2 and u.shape == r.shape[:1] + self.u_s.shape:
            return kernels.rhs_batch(*self._kernel, np.ascontiguousarray(r), np.ascontiguousarray(u))
        return (np.einsum("...dm,...m->...d", self.R, self._ev_r(r))
                + np.einsum("...du,...u->...d", self.B, u - self.u_s))

    def jacobians(self, r) -> tuple[np.ndarray, np.ndarray]:
        """(d rhs / d r, d rhs / d u) = (R Dphi_r(r), B), shapes (..., d, d), (..., d, n_u)."""
        A = np.einsum("...dm,...mk->...dk", self.R, self._ev_r.jacobian(np.asarray(r, float)))
        return A, np.broadcast_to(self.B, A.shape[:-2] + self.B.shape[-2:])

    def lift(self, r) -> np.ndarray:
        """y = y_s + W phi_w(r)."""
        return self.y_s + np.einsum("...pm,...m->...p", self.W, self._ev_w(np.asarray(r, float)))

    def output(self, r) -> np.ndarray:
        """The tip z = C (y_s + W phi_w(r))."""
        return self.lift(r) @ self.C.T

    def output_jacobian(self, r) -> np.ndarray:
        """d z / d r = C W Dphi_w(r), shape (..., n_w, d)."""
        J = np.einsum("...pm,...mk->...pk", self.W, self._ev_w.jacobian(np.asarray(r, float)))
        return np.einsum("wp,...pk->...wk", self.C, J)

    def linearise(self, r_ref, u_ref) -> Linearisation:
        """The affine model along a reference r_ref (N, d), u_ref (N, n_u)."""
        r_ref, u_ref = np.atleast_2d(r_ref), np.atleast_2d(u_ref)
        if self._kernel is not None and self.W.ndim == 2 and np.ndim(self.y_s) == 1 and (
                r_ref.ndim == 2 and u_ref.shape == r_ref.shape[:1] + self.u_s.shape):
            A, c, H, g = kernels.linearise(*self._kernel[:3], self._ev_r.tables, *self._output_map,
                                           self._ev_w.tables, np.ascontiguousarray(r_ref, float),
                                           np.ascontiguousarray(u_ref, float))
            return Linearisation(A, np.array(np.broadcast_to(self.B, A.shape[:1] + self.B.shape)),
                                 c, H, g)
        A, Bm = self.jacobians(r_ref)
        f = self.rhs(r_ref, u_ref)
        c = f - np.einsum("nij,nj->ni", A, r_ref) - np.einsum("nij,nj->ni", Bm, u_ref)
        H = self.output_jacobian(r_ref)
        g = self.output(r_ref) - np.einsum("nij,nj->ni", H, r_ref)
        return Linearisation(A, np.array(Bm), c, H, g)

    def step(self, r, u, h: float) -> np.ndarray:
        """One classical RK4 step of length h [s] with u held."""
        if self._kernel is not None and np.ndim(r) == 1 and np.ndim(u) == 1:
            return kernels.rk4_step(*self._kernel, np.asarray(r, float), np.asarray(u, float), h)
        return rk4(lambda k, x: self.rhs(x, u), r, 1, h)[..., -1, :]

    def simulate(self, y0, U, substeps: int = 1, r0=None) -> Prediction:
        """Predict from the delay vector y0 (..., p) (or r0) under inputs U (..., T, n_u),
        each held over one step of ``dt``."""
        U = np.asarray(U, float)
        r = self.reduce(y0) if r0 is None else np.asarray(r0, float)
        rs = rk4(lambda k, x: self.rhs(x, U[..., k, :]), r, U.shape[-2], self.dt, substeps)
        ys = self.lift_trajectory(rs)
        return Prediction(np.arange(U.shape[-2] + 1) * self.dt, rs, ys, ys @ self.C.T)

    def lift_trajectory(self, rs) -> np.ndarray:
        """y along trajectories rs (..., T+1, d), coefficients batched over ``...``."""
        phi = self._ev_w(np.asarray(rs, float))
        y_s = self.y_s[..., None, :] if self.y_s.ndim > 1 else self.y_s
        if self.W.ndim == 2:
            return y_s + phi @ self.W.T
        return y_s + np.einsum("...pm,...tm->...tp", self.W, phi)


__all__ = ["Linearisation", "Prediction", "LocalSSM"]
