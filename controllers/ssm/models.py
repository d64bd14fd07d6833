"""The aSSM-reduced model and its zeroth- and first-order approximations (the paper's
sections "Adiabatic SSM reduction" and "Learning higher-order aSSM-reduced models from
data"; docs/methods.md, "Interpolation").

All three share one interface (:class:`SSMModel`):

- ``local(y)`` -> :class:`LocalSSM`: the model frozen at the static point the observed
  delay vector y points to (eq. aSSM_mpc's constraint): r = V^T (y - y_s),
  dr/dt = R phi_r(r) + B (u - u_s), y = y_s + W phi_w(r), z = C y;
- ``simulate(y0, U)``: predict from a delay vector under an input sequence (held over
  each step), frozen at ``local(y0)``, or scheduled along given grid coordinates (the
  adiabatic model of eq. perturbed_assm), or re-anchored on the predicted state;
- the Jacobians an MPC needs, analytic: ``LocalSSM.jacobians``, ``output_jacobian``,
  ``linearise`` (and a backward-Euler discretisation).

Variants (what is interpolated over the static points):

- :class:`AdiabaticSSM` (aSSM): V, W, R, B, u_s, y_s of the static SSMs, by MIDW or QPR;
- :class:`FirstOrderSSM`: the origin's V_0, W_0, R_0 translated to the interpolated
  static state y_s(q); B calibrated per point with R_0 fixed, interpolated with u_s;
- :class:`ZerothOrderSSM`: the origin's SSM alone with B(0) fitted on large inputs.

Tangent-basis alignment (``alignment``): "global" (default) fits every static SSM in the
origin's chart V_0 (one chart for all points, as the reference code); "procrustes"
gives each point its own SVD basis rotated onto V_0 by orthogonal Procrustes and refits
W, R in the rotated basis.

The local model is :mod:`.local`, the static fits :mod:`.fitting`, the file format
:mod:`.model_io`.
"""
from __future__ import annotations

import inspect
import time

import numpy as np

from . import kernels, model_io
from .features import _evaluator, current_selector, monomial_exponents, rk4
from .fitting import StaticFits, StaticSettings, fit_static
from .interp import MIDW, make_interpolant
from .local import LocalSSM, Prediction

VARIANTS = ("adiabatic", "first", "zeroth")


class SSMModel:
    """Common machinery of the three variants (see module docstring).

    Args:
        dim, n_w, n_r, n_copies, t_trunc, t_max, fd_order, ridge: the static-SSM settings
            (see :class:`StaticSSM`).
        alignment: "global" (chart V_0 for all points) or "procrustes".
        tangent: how the origin's chart V_0 is chosen: "svd" (by variance) or "spectral"
            (the slowest d modes of a linear fit of the decays; :mod:`.tangent`).
        control: how each static point's B_i (and the first order's) is learned:
            "calibrated" (least squares on its controlled run, eq. control_calib) or
            "static" (B_i = -A_i V_i^T dy_s/du from its measured static gain; the data
            must hold the gains, ``assm-probe --gain-step``).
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
            (docs/methods.md, "Interpolation"), which averages unlike static inputs of a redundant robot (the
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
                 forcing: str = "taylor", tangent: str = "svd",
                 control: str = "calibrated") -> None:
        self.dim, self.n_w, self.n_r, self.n_copies = dim, n_w, n_r, n_copies
        self.t_trunc, self.t_max, self.fd_order, self.ridge = t_trunc, t_max, fd_order, ridge
        self.alignment, self.interpolation, self.grid = alignment, interpolation, grid
        self.grid_dim, self.midw_k, self.midw_l, self.qpr_degree = grid_dim, midw_k, midw_l, qpr_degree
        self.anchor, self.stride, self.tangent, self.control = anchor, stride, tangent, control
        if forcing not in ("taylor", "interpolated"):
            raise ValueError("forcing must be 'taylor' or 'interpolated'")
        self.forcing = forcing

    @classmethod
    def param_names(cls) -> tuple[str, ...]:
        """The constructor's keyword names (the settings a model file stores)."""
        return tuple(p for p in inspect.signature(cls.__init__).parameters if p != "self")

    def get_params(self) -> dict:
        """The constructor's arguments, read from the signature (sklearn's convention)."""
        return {k: getattr(self, k) for k in self.param_names()}

    def _set_facts(self, robot, robot_kwargs, dt, n_u, n_obs, tip_index, u_low, u_high) -> None:
        """The robot's facts and the fixed tables derived from them and the settings."""
        self.robot_, self.robot_kwargs_, self.dt_ = robot, robot_kwargs, float(dt)
        self.n_u_, self.n_obs_ = int(n_u), int(n_obs)
        self.tip_index_ = np.asarray(tip_index, int)
        self.u_low_, self.u_high_ = np.asarray(u_low, float), np.asarray(u_high, float)
        self.C_ = current_selector(self.n_obs_, self.n_copies, self.tip_index_)
        self.exps_w_ = monomial_exponents(self.dim, self.n_w)
        self.exps_r_ = monomial_exponents(self.dim, self.n_r)

    # -- learning ----------------------------------------------------------------------------
    def fit(self, data, fits: StaticFits | None = None) -> "SSMModel":
        """Learn from a ProbeData (or reuse precomputed ``fits`` of the same settings)."""
        t0 = time.perf_counter()
        want = StaticSettings.of(self)
        if fits is None:
            fits = fit_static(data, want)
        elif StaticSettings.of(fits.settings) != want:
            raise ValueError(f"static fits were made with {fits.settings}, not {want}")
        o = fits.ssms[fits.origin]
        m = fits.meta
        self._set_facts(m["robot"], m["robot_kwargs"], m["dt"], m["n_u"], m["n_obs"],
                        m["tip_index"], m["u_low"], m["u_high"])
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
        # the tip entries of every copy in a delay vector (the anchor of y_s at q)
        self._tips = (self.n_obs_ * np.arange(self.n_copies)[:, None] + self.tip_index_).reshape(-1)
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
        V = node["V"] if "V" in node else np.broadcast_to(self.V0_, (N,) + self.V0_.shape)
        R = node["R"] if "R" in node else np.broadcast_to(self.R0_, (N,) + self.R0_.shape)
        self._t_V = np.ascontiguousarray(V)
        self._t_A = np.ascontiguousarray(R[:, :, :d])             # linear part of each R_i
        self._t_f = np.einsum("ndu,nu->nd", B, node["u_s"])       # B_i u_s,i
        self._t_y = np.ascontiguousarray(node["y_s"])
        self._t_weights = weights.fit(self.q_nodes_, np.eye(N))   # q -> interpolation weights

    def _fixed(self) -> dict:
        return {"V": self.V0_, "W": self.W0_, "R": self.R0_, "B": self.B0_, "u_s": self.u_s0_,
                "y_s": self.y_s0_}

    def coefficients(self, q) -> dict:
        """The local coefficients at grid coordinates q (g,) or (K, g)."""
        q = np.asarray(q, float)
        out = self._fixed()
        if self._keys:
            w = None
            if isinstance(self._interp, MIDW):   # linear in the node values: one set of
                w = self._interp.weights(q)       # weights serves Z and the static forcing
                Z = w @ self._interp.Z_
            else:
                Z = self._interp(q)
            batch = Z.shape[:-1]
            for k, (sl, shp) in self._slices.items():
                out["B" if k == "B1" else k] = Z[..., sl].reshape(batch + shp)
            if self.grid == "tip" and self.anchor == "grid" and "y_s" in self._slices:
                ys = out["y_s"].copy()
                ys[..., self._tips] = np.tile(q, self.n_copies)     # every copy's tip is q
                out["y_s"] = ys
            if self.forcing == "taylor" and "u_s" in self._slices:
                # each node's forcing that would hold the local static state y_s(q),
                # f_i = B_i u_s,i - A_i V_i^T (y_s(q) - y_s,i), interpolated; u_s = B(q)^+ f(q).
                # Interpolating u_s itself mixes static inputs of unlike (redundant) points.
                B, ys = out["B"], out["y_s"]
                w = self._t_weights(q) if w is None else w
                u_s = kernels.taylor_static_input(
                    self._t_V, self._t_y, self._t_A, self._t_f, B.reshape((-1,) + B.shape[-2:]),
                    w.reshape(-1, w.shape[-1]), ys.reshape(-1, ys.shape[-1]))
                out["u_s"] = u_s.reshape(B.shape[:-2] + (-1,))   # NaN for a diverged query
        elif self.anchor not in ("grid", "interpolated"):
            raise ValueError("anchor must be 'grid' or 'interpolated'")
        return out

    def local_at(self, q) -> LocalSSM:
        """The local model at grid coordinates q (g,) (or a batch (K, g))."""
        return self.local_from(self.coefficients(q))

    def local_from(self, c: dict) -> LocalSSM:
        """The local model of the coefficients ``c`` (:meth:`coefficients` of one query or
        a batch)."""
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
        if isinstance(schedule, str):
            if schedule != "state":
                raise ValueError("schedule must be None, 'state' or an array of grid coordinates")
            ys = np.empty(y0.shape[:-1] + (T + 1, y0.shape[-1]))
            ys[..., 0, :] = y = y0
            k = 0
            while k < T:
                loc = self.local(y)
                n = min(reanchor, T - k)
                r = rk4(lambda j, x: loc.rhs(x, U[..., k + j, :]), loc.reduce(y), n, self.dt_,
                        substeps)
                ys[..., k + 1:k + n + 1, :] = loc.lift_trajectory(r[..., 1:, :])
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
        r0 = np.einsum("pd,...p->...d", Vk[0], y0 - ysk[0])
        bu = np.einsum("...tu,tdu->...td", U - usk[:T], Bk[:T])          # B_k (u_k - u_s,k)
        rs = rk4(lambda k, x: ev_r(x) @ Rk[k].T + bu[..., k, :], r0, T, self.dt_, substeps)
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
        """Mean open-loop NMTE [%] over start points of a controlled run (the paper's
        open-loop validation; docs/methods.md, "Validation")."""
        from .validate import open_loop_validation
        return float(np.mean(open_loop_validation(self, run, horizon, fraction, seed).nmte))

    # -- files ------------------------------------------------------------------------------------
    def save(self, path, extra: dict | None = None) -> str:
        """Write the model atomically to ``path`` (npz); returns the content hash
        (:func:`.model_io.save_model`)."""
        return model_io.save_model(self, path, extra)

    @classmethod
    def load(cls, path) -> "SSMModel":
        """Read a model file (:func:`.model_io.load_model`); raises SSMFileError for another
        kind or variant, a bad file, or arrays that do not fit the header's dimensions."""
        return model_io.load_model(path, CLASSES, None if cls is SSMModel else cls)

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

CLASSES = {"adiabatic": AdiabaticSSM, "first": FirstOrderSSM, "zeroth": ZerothOrderSSM}


def load_model(path) -> SSMModel:
    """Load a model file of any variant (see :meth:`SSMModel.load`)."""
    return SSMModel.load(path)


def make_model(variant: str, **settings) -> SSMModel:
    """An unfitted model of ``variant`` ("adiabatic"/"assm", "first", "zeroth")."""
    v = {"assm": "adiabatic"}.get(variant, variant)
    if v not in CLASSES:
        raise ValueError(f"unknown variant {variant!r}; one of {sorted(CLASSES)}")
    return CLASSES[v](**settings)


__all__ = ["SSMModel", "AdiabaticSSM", "FirstOrderSSM", "ZerothOrderSSM", "load_model",
           "make_model", "VARIANTS", "CLASSES"]
