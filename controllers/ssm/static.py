"""One static SSM from the decays about one static point (SSMLearn-style; docs/methods.md, "Learning").

The steps, for decays z(t) about a static observable z_s:

1. delay embedding y_k = [z_{k-p+1}; ...; z_k] - y_s (oldest first), y_s = p copies of z_s;
2. tail truncation: drop the first ``t_trunc`` seconds of each decay;
3. tangent space V (dim y x d): the d leading left singular vectors of the truncated
   training snapshots (``tangent="svd"``), or the slowest d-dimensional spectral
   subspace of a linear fit of them (``"spectral"``, :mod:`.tangent`), or a given chart
   (e.g. the origin's V_0); r = V^T y;
4. parametrisation W: least squares y = W phi_w(r), monomials of degree 1..n_w;
5. reduced dynamics R: least squares dr/dt = R phi_r(r), degree 1..n_r, dr/dt by a
   central finite difference of order ``fd_order`` along each decay (ends trimmed);
6. score: NMTE [%] of the lifted predicted decays against the measured delay vectors.

Control calibration (docs/methods.md, "Control calibration"; the paper's eq. control_calib): B by least squares on a controlled
run, V^T dY/dt - R phi_r(V^T Y) = B (U - u_s).
"""
from __future__ import annotations

import numpy as np

from assm_gym.metrics import nmte

from .features import (_evaluator, delay_embed, finite_difference, monomial_exponents, monomials,
                       rk4, static_delay_vector)
from .tangent import spectral_tangent


def _lstsq(Phi: np.ndarray, Y: np.ndarray, ridge: float = 0.0) -> np.ndarray:
    """Coefficients C (n_out, m) of Y ~ Phi C^T, with columns scaled by their spread and
    an optional ridge on the scaled features."""
    scale = np.sqrt(np.mean(Phi ** 2, axis=0))
    scale[scale == 0] = 1.0
    A = Phi / scale
    if ridge > 0:
        m = A.shape[1]
        A = np.vstack([A, np.sqrt(ridge * A.shape[0]) * np.eye(m)])
        Y = np.vstack([Y, np.zeros((m, Y.shape[1]))])
    C, *_ = np.linalg.lstsq(A, Y, rcond=None)
    return (C / scale[:, None]).T


class StaticSSM:
    """A d-dimensional SSM learned from decays about one static point.

    Args:
        dim: d, the SSM dimension.
        n_w: polynomial degree of the parametrisation W (1..n_w).
        n_r: polynomial degree of the reduced dynamics R (1..n_r).
        n_copies: p, copies of the observable in the delay vector (1 = no delays).
        stride: samples between delay copies (tau = stride * dt).
        t_trunc: seconds dropped at the start of each decay (transient).
        t_max: seconds kept at most after the release (None: all).
        fd_order: accuracy order of the central difference for dr/dt.
        ridge: ridge on the spread-scaled features (0 = plain least squares).
        V: a fixed chart (dim y x d) instead of the SVD (e.g. the origin's V_0).
        dt: sampling step [s] when ``fit`` gets plain arrays.
        tangent: how V is chosen when none is given: ``"svd"`` (the d directions of
            largest variance) or ``"spectral"`` (the slowest d modes of a DMD of the
            decays, :func:`.tangent.spectral_tangent`).

    Fitted attributes: ``V_``, ``W_`` (p x m_w), ``R_`` (d x m_r), ``exps_w_``,
    ``exps_r_``, ``y_s_`` (static delay vector), ``obs_s_``, ``z_s_``, ``u_s_``, ``dt_``,
    ``sigma_`` (singular values), ``B_`` after :meth:`calibrate`.
    """

    def __init__(self, dim: int, n_w: int, n_r: int, n_copies: int = 1, t_trunc: float = 0.0,
                 t_max: float | None = None, fd_order: int = 8, ridge: float = 0.0,
                 V: np.ndarray | None = None, dt: float | None = None, stride: int = 1,
                 tangent: str = "svd") -> None:
        if tangent not in ("svd", "spectral"):
            raise ValueError(f"tangent must be 'svd' or 'spectral', got {tangent!r}")
        self.tangent = tangent
        self.dim, self.n_w, self.n_r, self.n_copies = int(dim), int(n_w), int(n_r), int(n_copies)
        self.t_trunc, self.t_max, self.fd_order = float(t_trunc), t_max, int(fd_order)
        self.ridge, self.V, self.dt, self.stride = float(ridge), V, dt, int(stride)

    # -- data handling ----------------------------------------------------------------
    def _unpack(self, decays, which: str):
        if hasattr(decays, "trajectories"):
            trajs = decays.train if which == "train" else decays.test
            return trajs, np.asarray(decays.obs_s, float), decays.dt, decays
        trajs = [np.asarray(t, float) for t in decays]
        if self.dt is None:
            raise ValueError("StaticSSM.fit on plain arrays needs dt in the constructor")
        return trajs, np.zeros(trajs[0].shape[1]), float(self.dt), None

    def embed(self, traj: np.ndarray) -> np.ndarray:
        """The truncated, centred delay vectors of one decay (observable (T, n_obs))."""
        y = delay_embed(traj, self.n_copies, self.stride) - self.y_s_
        k0 = int(round(self.t_trunc / self.dt_))
        k1 = None if self.t_max is None else int(round(self.t_max / self.dt_)) + 1
        return y[k0:k1]

    # -- learning -------------------------------------------------------------------------
    def fit(self, decays) -> "StaticSSM":
        """Learn V, W, R from the training decays of a :class:`DecaySet` (or a list of
        arrays (T, n_obs) about the origin). Returns self."""
        trajs, obs_s, dt, ds = self._unpack(decays, "train")
        self.dt_ = float(dt)
        self.obs_s_ = obs_s
        self.y_s_ = static_delay_vector(obs_s, self.n_copies)
        self.u_s_ = None if ds is None else np.asarray(ds.u_s, float)
        self.z_s_ = None if ds is None else np.asarray(ds.z_s, float)
        Ys = [self.embed(t) for t in trajs]
        Y = np.concatenate(Ys)
        if self.V is None and self.tangent == "spectral":
            V, self.tangent_spectrum_ = spectral_tangent(Ys, self.dt_, self.dim)
            self.sigma_ = np.linalg.svd(Y.T, compute_uv=False)
        elif self.V is None:
            U, s, _ = np.linalg.svd(Y.T, full_matrices=False)
            V = U[:, :self.dim]
            # a deterministic orientation: the largest entry of each column positive
            V = V * np.sign(V[np.argmax(np.abs(V), axis=0), np.arange(self.dim)])
            self.sigma_ = s
        else:
            V = np.asarray(self.V, float)
            if V.shape != (Y.shape[1], self.dim):
                raise ValueError(f"chart V must be {(Y.shape[1], self.dim)}, got {V.shape}")
            self.sigma_ = np.linalg.svd(Y.T, compute_uv=False)
        self.V_ = V
        self.exps_w_ = monomial_exponents(self.dim, self.n_w)
        self.exps_r_ = monomial_exponents(self.dim, self.n_r)
        r = Y @ V
        self.W_ = _lstsq(monomials(r, self.exps_w_), Y, self.ridge)
        m = self.fd_order // 2
        rs, drs = [], []
        for y in Ys:
            ri = y @ V
            drs.append(finite_difference(ri, self.dt_, self.fd_order))
            rs.append(ri[m:len(ri) - m])
        self.R_ = _lstsq(monomials(np.concatenate(rs), self.exps_r_), np.concatenate(drs),
                         self.ridge)
        return self

    def calibrate(self, run, V: np.ndarray | None = None, R: np.ndarray | None = None,
                  y_s: np.ndarray | None = None, u_s: np.ndarray | None = None) -> np.ndarray:
        """B (d x n_u) by least squares on a controlled run (eq. control_calib); sets B_.

        ``run``: a :class:`ControlledRun` (obs (T+1, n_obs), u (T, n_u)). ``V``, ``R``,
        ``y_s``, ``u_s`` default to this SSM's (the first-order variant passes the
        origin's V_0, R_0 with its own static point). The input at sample k is the mean
        of the inputs held on the steps before and after it.
        """
        V = self.V_ if V is None else V
        R = self.R_ if R is None else R
        y_s = self.y_s_ if y_s is None else y_s
        u_s = (np.asarray(run.u_s, float) if u_s is None else u_s)
        B = calibrate_B(run.obs, run.u, run.dt, V, R, self.exps_r_, y_s, u_s, self.n_copies,
                        self.fd_order, self.stride)
        if V is self.V_ and R is self.R_:
            self.B_ = B
        return B

    # -- prediction and score ----------------------------------------------------------------
    def predict(self, y0: np.ndarray, n_steps: int) -> np.ndarray:
        """Predicted centred delay vectors (..., n+1, dim y) from centred delay vectors
        y0 (..., dim y)."""
        ev, RT = _evaluator(self.exps_r_), np.ascontiguousarray(self.R_.T)
        r = rk4(lambda k, x: ev(x) @ RT, np.asarray(y0) @ self.V_, n_steps, self.dt_)
        return monomials(r, self.exps_w_) @ self.W_.T

    def score(self, decays, which: str = "test") -> float:
        """NMTE [%] of the predicted decays (truncated, centred delay vectors) on the
        ``which`` split of a DecaySet (or on a list of arrays)."""
        trajs, *_ = self._unpack(decays, which)
        Ys = [self.embed(t) for t in trajs]
        preds: list = [None] * len(Ys)
        for n in {len(y) for y in Ys}:          # one batched integration per length
            idx = [i for i, y in enumerate(Ys) if len(y) == n]
            P = self.predict(np.stack([Ys[i][0] for i in idx]), n - 1)
            for i, pi in zip(idx, P):
                preds[i] = pi
        with np.errstate(all="ignore"):
            e = nmte(preds, Ys)
        return e if np.isfinite(e) else float("inf")

    def linear_spectrum(self) -> np.ndarray:
        """Eigenvalues of the linear part of R [1/s]."""
        lin = monomial_exponents(self.dim, 1)
        return np.linalg.eigvals(self.R_[:, :lin.shape[0]])

    def reconstruction_error(self, decays, which: str = "test") -> float:
        """NMTE [%] of y ~ W(V^T y) over the ``which`` split's delay vectors taken as one
        trajectory (the geometry alone)."""
        trajs, *_ = self._unpack(decays, which)
        Y = np.concatenate([self.embed(t) for t in trajs])
        return nmte(monomials(Y @ self.V_, self.exps_w_) @ self.W_.T, Y)


def calibrate_B(obs, u, dt, V, R, exps_r, y_s, u_s, n_copies, fd_order=8, stride=1) -> np.ndarray:
    """Least-squares B: V^T dY/dt - R phi(V^T (Y - y_s)) = B (U - u_s) (eq. control_calib).

    ``obs`` (T+1, n_obs) sampled at the steps, ``u`` (T, n_u) held over each step.
    """
    Y = delay_embed(obs, n_copies, stride) - y_s   # sample k = j + (p - 1) stride
    span = (n_copies - 1) * stride
    u = np.asarray(u, float)
    # input "at" sample k: mean of the steps k-1 and k (the one ending and the one starting)
    u_at = np.empty((obs.shape[0], u.shape[1]))
    u_at[1:-1] = 0.5 * (u[:-1] + u[1:])
    u_at[0], u_at[-1] = u[0], u[-1]
    u_at = u_at[span:]
    r = Y @ V
    m = fd_order // 2
    dr = finite_difference(r, dt, fd_order)
    rc = r[m:len(r) - m]
    lhs = dr - monomials(rc, exps_r) @ R.T
    dU = u_at[m:len(r) - m] - u_s
    B, *_ = np.linalg.lstsq(dU, lhs, rcond=None)
    return B.T


def static_B(A, V, gain, n_copies: int) -> np.ndarray:
    """B (d x n_u) from a static point's static gain (``control="static"``).

    At rest under u_s + du the linear part dr/dt = A r + B du holds r = -A^-1 B du, and
    the settled delay vector moves by p copies of gain du (``gain`` = d obs_s / d u,
    (n_obs, n_u)), so r = V^T dy_s: B = -A V^T dy_s/du. Exact for linear dynamics in a
    chart that projects along the modes it does not keep; it fixes the model's static
    response to the robot's measured one, where a least-squares fit on a controlled run
    (:func:`calibrate_B`) also fits directions the run barely excites.
    """
    dy = np.tile(np.asarray(gain, dtype=float), (int(n_copies), 1))     # (p, n_u)
    return -np.asarray(A) @ np.asarray(V).T @ dy


__all__ = ["StaticSSM", "calibrate_B", "static_B"]
