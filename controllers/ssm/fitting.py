"""The static fits shared by every model variant: one static SSM and control matrices per
static point of a probing data set (docs/methods.md, "Learning").

:class:`StaticSettings` is the one list of the static-SSM settings; :func:`fit_static`
learns, for every static point, the :class:`.static.StaticSSM` (in the origin's chart V_0,
or its own basis rotated onto V_0), the aSSM control matrix B_i, the first-order B_i (with
the origin's V_0, R_0) and the zeroth order's B(0) on large inputs, and scores every static
SSM on its test decays (:func:`decay_scores`).
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, fields

import numpy as np

from assm_gym.metrics import nmte_each

from .interp import procrustes
from .local import LocalSSM
from .static import StaticSSM, calibrate_B, static_B


#: how a static point's control matrix B_i is learned (``StaticSettings.control``)
CONTROLS = ("calibrated", "static")


@dataclass(frozen=True)
class StaticSettings:
    """The settings of the static SSMs (see :class:`.static.StaticSSM`): SSM dimension d,
    degrees n_w of W and n_r of R, delay copies p and their ``stride`` [samples], the
    truncation ``t_trunc`` and length ``t_max`` of each decay [s], the finite-difference
    order, the ridge, the tangent-basis ``alignment`` ("global": every point in the
    origin's chart V_0; "procrustes": each point's own basis rotated onto V_0) and how a
    basis is chosen, ``tangent`` ("svd": by variance; "spectral": the slowest modes), and
    how each point's control matrix is learned, ``control`` ("calibrated": least squares
    on its controlled run; "static": from its measured static gain, :func:`.static.static_B`)."""

    dim: int = 2
    n_w: int = 3
    n_r: int = 3
    n_copies: int = 1
    t_trunc: float = 0.0
    t_max: float | None = None
    fd_order: int = 8
    ridge: float = 0.0
    alignment: str = "global"
    stride: int = 1
    tangent: str = "svd"
    control: str = "calibrated"

    def __post_init__(self):
        if self.alignment not in ("global", "procrustes"):
            raise ValueError("alignment must be 'global' or 'procrustes'")
        if self.tangent not in ("svd", "spectral"):
            raise ValueError("tangent must be 'svd' or 'spectral'")
        if self.control not in CONTROLS:
            raise ValueError(f"control must be one of {CONTROLS}, got {self.control!r}")

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    @classmethod
    def of(cls, obj) -> "StaticSettings":
        """The settings read from the attributes of ``obj`` (a model) or a dict's keys."""
        get = obj.get if isinstance(obj, dict) else lambda k, d: getattr(obj, k, d)
        return cls(**{f.name: get(f.name, f.default) for f in fields(cls)})

    def ssm(self, V=None) -> StaticSSM:
        """An unfitted static SSM of these settings (in the chart V if given)."""
        kw = asdict(self)
        kw.pop("alignment")
        kw.pop("control")
        return StaticSSM(V=V, **kw)


@dataclass
class StaticFits:
    """Everything learned per static point from one data set (shared by the variants)."""

    settings: dict        # asdict(StaticSettings)
    ssms: list            # StaticSSM per static point (in the aligned basis)
    origin: int
    B: np.ndarray         # (N, d, n_u) aSSM control matrices
    B_first: np.ndarray   # (N, d, n_u) first-order control matrices (R_0, V_0 fixed)
    B0: np.ndarray        # (d, n_u) zeroth-order B(0) on large inputs
    test_nmte: np.ndarray  # (N,) static-SSM test NMTE [%]
    fit_s: float
    data_hash: str
    meta: dict


def fit_static(data, settings: StaticSettings | None = None, **kw) -> StaticFits:
    """Learn the static SSMs and control matrices of every static point of ``data`` (a
    ProbeData), with ``settings`` or the :class:`StaticSettings` fields given by keyword."""
    s = settings if settings is not None else StaticSettings(**kw)
    if settings is not None and kw:
        raise TypeError("give settings or keywords, not both")
    t0 = time.perf_counter()
    o = data.origin
    origin = s.ssm().fit(data.decays[o])
    V0 = origin.V_
    ssms = []
    for i, d in enumerate(data.decays):
        if i == o:
            ssms.append(origin)
        elif s.alignment == "global":
            ssms.append(s.ssm(V0).fit(d))
        else:
            own = s.ssm().fit(d)
            ssms.append(s.ssm(own.V_ @ procrustes(own.V_, V0)).fit(d))
    if s.control == "static" and any(d.static_gain is None for d in data.decays):
        raise ValueError("control='static' needs the static gains of every static point in "
                         "the data: probe with gain_step > 0 (assm-probe --gain-step 0.02)")
    B, B1 = [], []
    A0 = origin.R_[:, :s.dim]                       # the origin's linear part (first order)
    for i, ssm in enumerate(ssms):
        if s.control == "static":
            gain = data.decays[i].static_gain
            B.append(static_B(ssm.R_[:, :s.dim], ssm.V_, gain, s.n_copies))
            ssm.B_ = B[-1]
            B1.append(static_B(A0, V0, gain, s.n_copies))
            continue
        run = data.controlled[i]
        B.append(ssm.calibrate(run))
        B1.append(calibrate_B(run.obs, run.u, run.dt, V0, origin.R_, origin.exps_r_, ssm.y_s_,
                              ssm.u_s_, s.n_copies, s.fd_order, s.stride))
    L = data.large
    B0 = calibrate_B(L.obs, L.u, L.dt, V0, origin.R_, origin.exps_r_, origin.y_s_,
                     origin.u_s_, s.n_copies, s.fd_order, s.stride)
    test = decay_scores(ssms, data.decays)
    meta = dict(robot=data.robot, robot_kwargs=data.robot_kwargs, dt=data.dt, n_u=data.n_u,
                n_w=data.n_w, n_obs=data.n_obs, tip_index=np.asarray(data.tip_index).tolist(),
                u_low=np.asarray(data.u_low).tolist(), u_high=np.asarray(data.u_high).tolist(),
                data_seed=data.seed)
    return StaticFits(asdict(s), ssms, o, np.array(B), np.array(B1), B0, test,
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


__all__ = ["StaticSettings", "StaticFits", "fit_static", "decay_scores"]
