"""The aSSM-reduced model and its zeroth- and first-order approximations (seed sec. 2.2-3).

All three share one interface (:class:`SSMModel`):

- ``local(y)`` -> :class:`LocalSSM`: the model frozen at the static point the observed
  delay vector y points to (eq. aSSM_mpc's constraint): r = V^T (y - y_s),
  dr/dt = R phi_r(r) + B (u - u_s), y = y_s + W phi_w(r), z = C y;
- ``simulate(y0, U)``: predict from a delay vector under an input sequence (held over
  each step), frozen at ``local(y0)``, or scheduled along given grid coordinates (the
  adiabatic model of eq. perturbed_assm), or re-anchored on the predicted state;
- the Jacobians an MPC needs, analytic: ``LocalSSM.jacobians``, ``output_jacobian``,
  ``linearise`` (and a backward-Euler discretisation).

Variants (what is interpolated over the static points, methods.md):

- :class:`AdiabaticSSM` (aSSM): V, W, R, B, u_s, y_s of the static SSMs, by MIDW or QPR;
- :class:`FirstOrderSSM`: the origin's V_0, W_0, R_0 translated to the interpolated
  static state y_s(q); B calibrated per point with R_0 fixed, interpolated with u_s;
- :class:`ZerothOrderSSM`: the origin's SSM alone with B(0) fitted on large inputs.

Tangent-basis alignment (``alignment``): "global" (default) fits every static SSM in the
origin's chart V_0 (one chart for all points, as the reference code); "procrustes"
gives each point its own SVD basis rotated onto V_0 by orthogonal Procrustes and refits
W, R in the rotated basis.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .features import _evaluator, current_selector, monomial_exponents, nmte, nmte_each
from .fileio import SSMFileError, atomic_write_npz, read_npz, to_jsonable
from .interp import make_interpolant, procrustes
from .static import StaticSSM, calibrate_B

MODEL_KIND = "assm_model"
MODEL_VERSION = 1
VARIANTS = ("adiabatic", "first", "zeroth")


# -- the local model ------------------------------------------------------------------------------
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
        """Discrete r_{k+1} = A_d r_k + B_d u_{k+1} + c_d with A_d = (I - h A)^-1,
        B_d = h (I - h A)^-1 B, c_d = h (I - h A)^-1 c (methods.md, GuSTO)."""
        d = self.A.shape[-1]
        M = np.linalg.inv(np.eye(d) - h * self.A)
        return M, h * M @ self.B, h * np.einsum("nij,nj->ni", M, self.c)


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

    @property
    def dim(self) -> int:
        return self.V.shape[-1]

    def reduce(self, y) -> np.ndarray:
        """r = V^T (y - y_s) for delay vectors y (..., p)."""
        return np.einsum("...pd,...p->...d", self.V, np.asarray(y, float) - self.y_s)

    def rhs(self, r, u) -> np.ndarray:
        """dr/dt = R phi_r(r) + B (u - u_s)."""
        return (np.einsum("...dm,...m->...d", self.R, self._ev_r(np.asarray(r, float)))
                + np.einsum("...du,...u->...d", self.B, np.asarray(u, float) - self.u_s))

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
        A, Bm = self.jacobians(r_ref)
        f = self.rhs(r_ref, u_ref)
        c = f - np.einsum("nij,nj->ni", A, r_ref) - np.einsum("nij,nj->ni", Bm, u_ref)
        H = self.output_jacobian(r_ref)
        g = self.output(r_ref) - np.einsum("nij,nj->ni", H, r_ref)
        return Linearisation(A, np.array(Bm), c, H, g)

    def step(self, r, u, h: float) -> np.ndarray:
        """One classical RK4 step of length h with u held."""
        k1 = self.rhs(r, u)
        k2 = self.rhs(r + 0.5 * h * k1, u)
        k3 = self.rhs(r + 0.5 * h * k2, u)
        k4 = self.rhs(r + h * k3, u)
        return r + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

    def simulate(self, y0, U, substeps: int = 1, r0=None) -> Prediction:
        """Predict from the delay vector y0 (..., p) (or r0) under inputs U (..., T, n_u)."""
        U = np.asarray(U, float)
        r = self.reduce(y0) if r0 is None else np.asarray(r0, float)
        T = U.shape[-2]
        rs = np.empty(np.broadcast_shapes(r.shape[:-1], U.shape[:-2]) + (T + 1, r.shape[-1]))
        rs[..., 0, :] = r
        h = self.dt / substeps
        with np.errstate(over="ignore", invalid="ignore"):
            for k in range(T):
                for _ in range(substeps):
                    r = self.step(r, U[..., k, :], h)
                rs[..., k + 1, :] = r
        ys = self.lift_trajectory(rs)
        return Prediction(np.arange(T + 1) * self.dt, rs, ys, ys @ self.C.T)

    def lift_trajectory(self, rs) -> np.ndarray:
        """y along trajectories rs (..., T+1, d), coefficients batched over ``...``."""
        phi = self._ev_w(np.asarray(rs, float))
        y_s = self.y_s[..., None, :] if self.y_s.ndim > 1 else self.y_s
        if self.W.ndim == 2:
            return y_s + phi @ self.W.T
        return y_s + np.einsum("...pm,...tm->...tp", self.W, phi)


# -- the static fits shared by all variants -------------------------------------------------------
@dataclass
class StaticFits:
    """Everything learned per static point from one data set (shared by the variants)."""

    settings: dict
    ssms: list            # StaticSSM per static point (in the aligned basis)
    origin: int
    B: np.ndarray         # (N, d, n_u) aSSM control matrices
    B_first: np.ndarray   # (N, d, n_u) first-order control matrices (R_0, V_0 fixed)
    B0: np.ndarray        # (d, n_u) zeroth-order B(0) on large inputs
    test_nmte: np.ndarray  # (N,) static-SSM test NMTE [%]
    fit_s: float
    data_hash: str
    meta: dict


def fit_static(data, dim: int, n_w: int, n_r: int, n_copies: int = 1, t_trunc: float = 0.0,
               t_max: float | None = None, fd_order: int = 8, ridge: float = 0.0,
               alignment: str = "global", stride: int = 1) -> StaticFits:
    """Learn the static SSMs and control matrices of every static point of ``data``."""
    if alignment not in ("global", "procrustes"):
        raise ValueError("alignment must be 'global' or 'procrustes'")
    t0 = time.perf_counter()
    kw = dict(n_copies=n_copies, t_trunc=t_trunc, t_max=t_max, fd_order=fd_order, ridge=ridge,
              stride=stride)
    o = data.origin
    origin = StaticSSM(dim, n_w, n_r, **kw).fit(data.decays[o])
    V0 = origin.V_
    ssms = []
    for i, d in enumerate(data.decays):
        if i == o:
            ssms.append(origin)
        elif alignment == "global":
            ssms.append(StaticSSM(dim, n_w, n_r, V=V0, **kw).fit(d))
        else:
            own = StaticSSM(dim, n_w, n_r, **kw).fit(d)
            Vi = own.V_ @ procrustes(own.V_, V0)
            ssms.append(StaticSSM(dim, n_w, n_r, V=Vi, **kw).fit(d))
    B, B1 = [], []
    for i, s in enumerate(ssms):
        run = data.controlled[i]
        B.append(s.calibrate(run))
        B1.append(calibrate_B(run.obs, run.u, run.dt, V0, origin.R_, origin.exps_r_, s.y_s_,
                              s.u_s_, n_copies, fd_order, stride))
    L = data.large
    B0 = calibrate_B(L.obs, L.u, L.dt, V0, origin.R_, origin.exps_r_, origin.y_s_,
                     origin.u_s_, n_copies, fd_order, stride)
    test = decay_scores(ssms, data.decays)
    settings = dict(dim=dim, n_w=n_w, n_r=n_r, n_copies=n_copies, t_trunc=t_trunc,
                    t_max=t_max, fd_order=fd_order, ridge=ridge, alignment=alignment,
                    stride=stride)
    meta = dict(robot=data.robot, robot_kwargs=data.robot_kwargs, dt=data.dt, n_u=data.n_u,
                n_w=data.n_w, n_obs=data.n_obs, tip_index=np.asarray(data.tip_index).tolist(),
                u_low=np.asarray(data.u_low).tolist(), u_high=np.asarray(data.u_high).tolist(),
                data_seed=data.seed)
    return StaticFits(settings, ssms, o, np.array(B), np.array(B1), B0, test,
                      time.perf_counter() - t0, data.hash, meta)


def decay_scores(ssms, decaysets, which: str = "test") -> np.ndarray:
    """Test NMTE [%] of each static SSM on its own decays, integrated in one batch
    (``inf`` where a prediction diverges; NaN only where a point has no test decays)."""
    Ys, owner = [], []
    for i, (s, d) in enumerate(zip(ssms, decaysets)):
        for traj in (d.test if which == "test" else d.train):
            Ys.append(s.embed(traj))
            owner.append(i)
    out = np.full(len(ssms), np.nan)
    if not Ys:
        return out
    owner = np.array(owner)
    errs = np.empty(len(Ys))
    for n in sorted({len(y) for y in Ys}):
        idx = np.array([j for j, y in enumerate(Ys) if len(y) == n])
        S = [ssms[o] for o in owner[idx]]
        loc = LocalSSM(np.stack([s.V_ for s in S]), np.stack([s.W_ for s in S]),
                       np.stack([s.R_ for s in S]), np.zeros((len(S), S[0].dim, 1)),
                       np.zeros((len(S), 1)), np.zeros((len(S), S[0].V_.shape[0])),
                       np.eye(S[0].V_.shape[0]), S[0].exps_w_, S[0].exps_r_, S[0].dt_)
        Y = np.stack([Ys[j] for j in idx])
        with np.errstate(all="ignore"):
            pred = loc.simulate(Y[:, 0], np.zeros((len(S), n - 1, 1))).y
            e = nmte_each(pred, Y)
        errs[idx] = np.where(np.isfinite(e), e, np.inf)     # a diverged prediction is inf
    for i in range(len(ssms)):
        if np.any(owner == i):
            out[i] = np.mean(errs[owner == i])
    return out


# -- the models --------------------------------------------------------------------------------------
class SSMModel:
    """Common machinery of the three variants (see module docstring).

    Args:
        dim, n_w, n_r, n_copies, t_trunc, t_max, fd_order, ridge: the static-SSM settings
            (see :class:`StaticSSM`).
        alignment: "global" (chart V_0 for all points) or "procrustes".
        interpolation: "midw" or "qpr" (ignored by the zeroth order).
        grid: grid coordinates q: "tip" (the static tip z_s, e.g. the pendulum's angles,
            the trunk's MIDW grid) or "reduced" (the first ``grid_dim`` coordinates of
            V_0^T (y_s - y_s0), the trunk's QPR grid).
        midw_k, midw_l: MIDW neighbours and exponent; qpr_degree: QPR degree.
        anchor: "grid" (with grid "tip": the static delay vector's tip entries are q
            itself, since q is by definition the static tip; the rest is interpolated)
            or "interpolated" (y_s interpolated like every other coefficient).
        forcing: "taylor" (default) takes u_s = B(q)^+ f(q), f the interpolation of each
            static point's forcing that holds the local static state y_s(q) under its own
            linear dynamics, f_i = B_i u_s,i - A_i V_i^T (y_s(q) - y_s,i) (A_i the linear
            part of R_i); "interpolated" interpolates u_s like the other coefficients
            (methods.md), which averages unlike static inputs of a redundant robot (the
            trunk's 8 cables hold one tip in many ways) into a biased forcing.

    Fitted attributes: ``V0_``, ``W0_``, ``R0_``, ``B0_``, ``y_s0_``, ``u_s0_``, ``C_``,
    ``exps_w_``, ``exps_r_``, ``q_nodes_``, ``Z_nodes_`` (flattened interpolated
    coefficients), ``static_nmte_`` (test NMTE per static point [%]), ``data_hash_``.
    """

    variant = "base"
    _keys: tuple = ()

    def __init__(self, dim: int = 2, n_w: int = 3, n_r: int = 3, n_copies: int = 1,
                 t_trunc: float = 0.0, t_max: float | None = None, fd_order: int = 8,
                 ridge: float = 0.0, alignment: str = "global", interpolation: str = "qpr",
                 grid: str = "tip", grid_dim: int = 2, midw_k: int = 8, midw_l: float = 2.0,
                 qpr_degree: int = 2, anchor: str = "grid", stride: int = 1,
                 forcing: str = "taylor") -> None:
        self.dim, self.n_w, self.n_r, self.n_copies = dim, n_w, n_r, n_copies
        self.t_trunc, self.t_max, self.fd_order, self.ridge = t_trunc, t_max, fd_order, ridge
        self.alignment, self.interpolation, self.grid = alignment, interpolation, grid
        self.grid_dim, self.midw_k, self.midw_l, self.qpr_degree = grid_dim, midw_k, midw_l, qpr_degree
        self.anchor, self.stride = anchor, stride
        if forcing not in ("taylor", "interpolated"):
            raise ValueError("forcing must be 'taylor' or 'interpolated'")
        self.forcing = forcing

    def get_params(self) -> dict:
        return {k: getattr(self, k) for k in (
            "dim", "n_w", "n_r", "n_copies", "t_trunc", "t_max", "fd_order", "ridge",
            "alignment", "interpolation", "grid", "grid_dim", "midw_k", "midw_l", "qpr_degree",
            "anchor", "stride", "forcing")}

    # -- learning ----------------------------------------------------------------------------
    def fit(self, data, fits: StaticFits | None = None) -> "SSMModel":
        """Learn from a ProbeData (or reuse precomputed ``fits`` of the same settings)."""
        t0 = time.perf_counter()
        static_keys = ("dim", "n_w", "n_r", "n_copies", "t_trunc", "t_max", "fd_order",
                       "ridge", "alignment", "stride")
        want = {k: getattr(self, k) for k in static_keys}
        if fits is None:
            fits = fit_static(data, **want)
        elif {k: fits.settings.get(k, 1 if k == "stride" else None) for k in static_keys} != want:
            raise ValueError(f"static fits were made with {fits.settings}, not {want}")
        o = fits.ssms[fits.origin]
        m = fits.meta
        self.robot_, self.robot_kwargs_, self.dt_ = m["robot"], m["robot_kwargs"], float(m["dt"])
        self.n_u_, self.n_obs_ = int(m["n_u"]), int(m["n_obs"])
        self.tip_index_ = np.asarray(m["tip_index"], int)
        self.u_low_, self.u_high_ = np.asarray(m["u_low"], float), np.asarray(m["u_high"], float)
        self.C_ = current_selector(self.n_obs_, self.n_copies, self.tip_index_)
        self.exps_w_ = monomial_exponents(self.dim, self.n_w)
        self.exps_r_ = monomial_exponents(self.dim, self.n_r)
        self.V0_, self.W0_, self.R0_, self.B0_ = o.V_, o.W_, o.R_, fits.B0
        self.y_s0_, self.u_s0_ = o.y_s_, o.u_s_
        self.static_nmte_ = fits.test_nmte
        self.data_hash_ = fits.data_hash
        ys = np.stack([s.y_s_ for s in fits.ssms])
        self.q_nodes_ = self._grid(ys)
        parts = {"V": np.stack([s.V_ for s in fits.ssms]), "W": np.stack([s.W_ for s in fits.ssms]),
                 "R": np.stack([s.R_ for s in fits.ssms]), "B": fits.B, "B1": fits.B_first,
                 "u_s": np.stack([s.u_s_ for s in fits.ssms]), "y_s": ys}
        N = ys.shape[0]
        self.Z_nodes_ = (np.concatenate([parts[k].reshape(N, -1) for k in self._keys], axis=1)
                         if self._keys else np.zeros((N, 0)))
        self.fit_s_ = fits.fit_s + time.perf_counter() - t0
        self._setup()
        return self

    def _grid(self, y) -> np.ndarray:
        """Grid coordinates q of delay vectors y (..., p)."""
        y = np.asarray(y, float)
        if self.grid == "tip":
            return y @ self.C_.T
        if self.grid == "reduced":
            return ((y - self.y_s0_) @ self.V0_)[..., :self.grid_dim]
        raise ValueError(f"unknown grid {self.grid!r} (tip or reduced)")

    def grid_coords(self, y) -> np.ndarray:
        """The grid coordinates q of observed delay vectors y (..., p) (the inverse chart
        I: the static point the observation is attributed to)."""
        return self._grid(y)

    def _setup(self) -> None:
        p, d, n_u = self.V0_.shape[0], self.dim, self.n_u_
        shapes = {"V": (p, d), "W": (p, self.exps_w_.shape[0]), "R": (d, self.exps_r_.shape[0]),
                  "B": (d, n_u), "B1": (d, n_u), "u_s": (n_u,), "y_s": (p,)}
        self._slices, start = {}, 0
        for k in self._keys:
            size = int(np.prod(shapes[k]))
            self._slices[k] = (slice(start, start + size), shapes[k])
            start += size
        self._interp = None
        if self._keys:
            kw = {"midw": {"k": self.midw_k, "l": self.midw_l},
                  "qpr": {"degree": self.qpr_degree}}.get(self.interpolation, {})
            self._interp = make_interpolant(self.interpolation, **kw).fit(self.q_nodes_, self.Z_nodes_)
            if self.forcing == "taylor" and "u_s" in self._keys:
                self._setup_taylor(make_interpolant(self.interpolation, **kw))

    def _setup_taylor(self, weights) -> None:
        """Per-node pieces of the Taylor-corrected static forcing (see :meth:`coefficients`)."""
        N, d = self.Z_nodes_.shape[0], self.dim
        node = {k: self.Z_nodes_[:, sl].reshape((N,) + shp) for k, (sl, shp) in self._slices.items()}
        B = node["B"] if "B" in node else node["B1"]
        self._t_V = node["V"] if "V" in node else np.broadcast_to(self.V0_, (N,) + self.V0_.shape)
        R = node["R"] if "R" in node else np.broadcast_to(self.R0_, (N,) + self.R0_.shape)
        self._t_A = R[:, :, :d]                                   # linear part of each R_i
        self._t_f = np.einsum("ndu,nu->nd", B, node["u_s"])       # B_i u_s,i
        self._t_y = node["y_s"]
        self._t_weights = weights.fit(self.q_nodes_, np.eye(N))   # q -> interpolation weights

    def _fixed(self) -> dict:
        return {"V": self.V0_, "W": self.W0_, "R": self.R0_, "B": self.B0_, "u_s": self.u_s0_,
                "y_s": self.y_s0_}

    def coefficients(self, q) -> dict:
        """The local coefficients at grid coordinates q (g,) or (K, g)."""
        q = np.asarray(q, float)
        out = self._fixed()
        if self._keys:
            Z = self._interp(q)
            batch = Z.shape[:-1]
            for k, (sl, shp) in self._slices.items():
                out["B" if k == "B1" else k] = Z[..., sl].reshape(batch + shp)
            if self.grid == "tip" and self.anchor == "grid" and "y_s" in self._slices:
                ys = out["y_s"].copy()
                for c in range(self.n_copies):
                    ys[..., c * self.n_obs_ + self.tip_index_] = q
                out["y_s"] = ys
            if self.forcing == "taylor" and "u_s" in self._slices:
                # each node's forcing that would hold the local static state y_s(q),
                # f_i = B_i u_s,i - A_i V_i^T (y_s(q) - y_s,i), interpolated; u_s = B(q)^+ f(q).
                # Interpolating u_s itself mixes static inputs of unlike (redundant) points.
                dr = np.einsum("npd,...np->...nd", self._t_V, out["y_s"][..., None, :] - self._t_y)
                f = np.einsum("...n,...nd->...d", self._t_weights(q),
                              self._t_f - np.einsum("nde,...ne->...nd", self._t_A, dr))
                B = out["B"]
                ok = np.isfinite(B).all(axis=(-2, -1)) & np.isfinite(f).all(axis=-1)
                Binv = np.linalg.pinv(np.where(ok[..., None, None], B, 0.0))
                u_s = np.einsum("...ud,...d->...u", Binv, np.where(ok[..., None], f, 0.0))
                out["u_s"] = np.where(ok[..., None], u_s, np.nan)   # a diverged query stays NaN
        elif self.anchor not in ("grid", "interpolated"):
            raise ValueError("anchor must be 'grid' or 'interpolated'")
        return out

    def local_at(self, q) -> LocalSSM:
        """The local model at grid coordinates q (g,) (or a batch (K, g))."""
        c = self.coefficients(q)
        return LocalSSM(c["V"], c["W"], c["R"], c["B"], c["u_s"], c["y_s"], self.C_,
                        self.exps_w_, self.exps_r_, self.dt_)

    def local(self, y) -> LocalSSM:
        """The local model frozen at the static point of the observed delay vector y
        (p,) (or a batch (K, p)): eq. aSSM_mpc's constraint."""
        return self.local_at(self.grid_coords(y))

    # -- prediction ----------------------------------------------------------------------------
    def simulate(self, y0, U, schedule=None, substeps: int = 1, reanchor: int = 1) -> Prediction:
        """Predict from delay vector(s) y0 (p,) / (K, p) under inputs U (T, n_u) / (K, T, n_u).

        ``schedule``: None freezes the model at ``local(y0)`` over the whole input
        sequence (the MPC's model); an array q (T, g) of grid coordinates per step runs
        the adiabatic model along a known slow path (eq. perturbed_assm); "state"
        re-anchors the local model on the predicted delay vector every ``reanchor`` steps.
        """
        y0, U = np.asarray(y0, float), np.asarray(U, float)
        if schedule is None:
            return self.local(y0).simulate(y0, U, substeps)
        T = U.shape[-2]
        h = self.dt_ / substeps
        if isinstance(schedule, str):
            if schedule != "state":
                raise ValueError("schedule must be None, 'state' or an array of grid coordinates")
            ys = np.empty(y0.shape[:-1] + (T + 1, y0.shape[-1]))
            ys[..., 0, :] = y = y0
            k = 0
            while k < T:
                loc = self.local(y)
                r = loc.reduce(y)
                n = min(reanchor, T - k)
                for j in range(n):
                    for _ in range(substeps):
                        r = loc.step(r, U[..., k + j, :], h)
                    ys[..., k + j + 1, :] = loc.lift(r)
                y = ys[..., k + n, :]
                k += n
            rs = np.full(ys.shape[:-1] + (self.dim,), np.nan)   # r is re-anchored: not one chart
            return Prediction(np.arange(T + 1) * self.dt_, rs, ys, ys @ self.C_.T)
        q = np.asarray(schedule, float)
        if q.shape[0] != T:
            raise ValueError(f"schedule has {q.shape[0]} rows, expected {T}")
        c = self.coefficients(np.concatenate([q, q[-1:]]))       # coefficients per step
        tv = self._interpolated()
        per = lambda key, nd: c[key] if key in tv else np.broadcast_to(c[key], (T + 1,) + c[key].shape)  # noqa: E731
        Vk, Wk, Rk, Bk = per("V", 2), per("W", 2), per("R", 2), per("B", 2)
        usk, ysk = per("u_s", 1), per("y_s", 1)
        ev_r, ev_w = _evaluator(self.exps_r_), _evaluator(self.exps_w_)
        r = np.einsum("pd,...p->...d", Vk[0], y0 - ysk[0])
        rs = np.empty(r.shape[:-1] + (T + 1, self.dim))
        rs[..., 0, :] = r
        with np.errstate(over="ignore", invalid="ignore"):
            for k in range(T):
                Rt, Bt = Rk[k].T, Bk[k].T
                bu = (U[..., k, :] - usk[k]) @ Bt
                for _ in range(substeps):
                    k1 = ev_r(r) @ Rt + bu
                    k2 = ev_r(r + 0.5 * h * k1) @ Rt + bu
                    k3 = ev_r(r + 0.5 * h * k2) @ Rt + bu
                    k4 = ev_r(r + h * k3) @ Rt + bu
                    r = r + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
                rs[..., k + 1, :] = r
        ys = ysk + np.einsum("tpm,...tm->...tp", Wk, ev_w(rs))
        return Prediction(np.arange(T + 1) * self.dt_, rs, ys, ys @ self.C_.T)

    def _interpolated(self) -> set:
        return {"B" if k == "B1" else k for k in self._keys}

    @property
    def delay_span(self) -> int:
        """Samples of history a delay vector needs beyond the current one: (p - 1) stride."""
        return (self.n_copies - 1) * self.stride

    def delay_vector(self, obs_history) -> np.ndarray:
        """The current delay vector from the observable history (oldest first), which must
        hold at least ``delay_span + 1`` samples (T, n_obs)."""
        h = np.asarray(obs_history, float)
        return h[len(h) - 1 - self.delay_span::self.stride][:self.n_copies].reshape(-1)

    def score(self, run, horizon: float = 0.05, fraction: float = 0.5, seed: int = 0) -> float:
        """Mean open-loop NMTE [%] over start points of a controlled run (seed sec. 4.3)."""
        from .validate import open_loop_validation
        return float(np.mean(open_loop_validation(self, run, horizon, fraction, seed).nmte))

    # -- files ------------------------------------------------------------------------------------
    def save(self, path, extra: dict | None = None) -> str:
        """Write the model atomically to ``path`` (npz); returns the content hash."""
        meta = {"kind": MODEL_KIND, "format_version": MODEL_VERSION, "variant": self.variant,
                "settings": to_jsonable(self.get_params()), "robot": self.robot_,
                "robot_kwargs": to_jsonable(self.robot_kwargs_), "dt": self.dt_,
                "n_u": self.n_u_, "n_obs": self.n_obs_, "data_hash": self.data_hash_,
                "extra": to_jsonable(extra or {}), "info": {"fit_s": round(float(self.fit_s_), 3)}}
        arrays = {"tip_index": self.tip_index_, "u_low": self.u_low_, "u_high": self.u_high_,
                  "V0": self.V0_, "W0": self.W0_, "R0": self.R0_, "B0": self.B0_,
                  "y_s0": self.y_s0_, "u_s0": self.u_s0_, "q_nodes": self.q_nodes_,
                  "Z_nodes": self.Z_nodes_, "static_nmte": self.static_nmte_}
        return atomic_write_npz(path, meta, arrays)

    @classmethod
    def load(cls, path) -> "SSMModel":
        """Read a model file; raises SSMFileError for another kind, variant or a bad file."""
        meta, a = read_npz(path, MODEL_KIND, (MODEL_VERSION,))
        variant = meta.get("variant")
        klass = _CLASSES.get(variant)
        if klass is None:
            raise SSMFileError(f"{path}: unknown model variant {variant!r}")
        if cls is not SSMModel and klass is not cls:
            raise SSMFileError(f"{path}: holds a {variant!r} model, not {cls.variant!r} "
                               f"(use controllers.ssm.load_model to load any variant)")
        try:
            self = klass(**meta["settings"])
            self.robot_, self.robot_kwargs_, self.dt_ = meta["robot"], meta["robot_kwargs"], float(meta["dt"])
            self.n_u_, self.n_obs_ = int(meta["n_u"]), int(meta["n_obs"])
            self.tip_index_, self.u_low_, self.u_high_ = a["tip_index"], a["u_low"], a["u_high"]
            self.V0_, self.W0_, self.R0_, self.B0_ = a["V0"], a["W0"], a["R0"], a["B0"]
            self.y_s0_, self.u_s0_ = a["y_s0"], a["u_s0"]
            self.q_nodes_, self.Z_nodes_, self.static_nmte_ = a["q_nodes"], a["Z_nodes"], a["static_nmte"]
            self.data_hash_, self.fit_s_ = meta["data_hash"], meta.get("info", {}).get("fit_s", 0.0)
            self.file_meta_ = meta
            self.C_ = current_selector(self.n_obs_, self.n_copies, self.tip_index_)
            self.exps_w_ = monomial_exponents(self.dim, self.n_w)
            self.exps_r_ = monomial_exponents(self.dim, self.n_r)
            self._setup()
        except (KeyError, TypeError, ValueError) as e:
            raise SSMFileError(f"{path}: inconsistent {variant} model file ({e})") from None
        return self

    def __repr__(self) -> str:
        fitted = " (fitted)" if hasattr(self, "V0_") else ""
        return (f"{type(self).__name__}(dim={self.dim}, n_w={self.n_w}, n_r={self.n_r}, "
                f"n_copies={self.n_copies}, interpolation={self.interpolation!r}, "
                f"alignment={self.alignment!r}, grid={self.grid!r}){fitted}")


class AdiabaticSSM(SSMModel):
    """The aSSM-reduced model: V, W, R, B, u_s, y_s interpolated over the static points."""

    variant = "adiabatic"
    _keys = ("V", "W", "R", "B", "u_s", "y_s")


class FirstOrderSSM(SSMModel):
    """First-order approximation: the origin's SSM translated to the static state y_s(q);
    B (calibrated with R_0 fixed) and u_s interpolated."""

    variant = "first"
    _keys = ("B1", "u_s", "y_s")


class ZerothOrderSSM(SSMModel):
    """Zeroth-order approximation: the origin's SSM with B(0) from large inputs."""

    variant = "zeroth"
    _keys = ()

    def local(self, y) -> LocalSSM:
        """The origin's model, whatever y (it broadcasts over a batch of delay vectors)."""
        return self.local_at(np.zeros(self.grid_dim))


_CLASSES = {"adiabatic": AdiabaticSSM, "first": FirstOrderSSM, "zeroth": ZerothOrderSSM}


def load_model(path) -> SSMModel:
    """Load a model file of any variant (see :meth:`SSMModel.load`)."""
    return SSMModel.load(path)


def make_model(variant: str, **settings) -> SSMModel:
    """An unfitted model of ``variant`` ("adiabatic"/"assm", "first", "zeroth")."""
    v = {"assm": "adiabatic"}.get(variant, variant)
    if v not in _CLASSES:
        raise ValueError(f"unknown variant {variant!r}; one of {sorted(_CLASSES)}")
    return _CLASSES[v](**settings)


__all__ = ["LocalSSM", "Linearisation", "Prediction", "StaticFits", "fit_static", "SSMModel",
           "AdiabaticSSM", "FirstOrderSSM", "ZerothOrderSSM", "load_model", "make_model",
           "VARIANTS", "nmte"]
