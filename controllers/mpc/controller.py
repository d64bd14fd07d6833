"""The model-agnostic MPC (the paper's eq. aSSM_mpc with any reduced model), by GuSTO-style SCP.

At every control step the :class:`~controllers.mpc.model.PlanningModel` gives the local
model at the observation and r0; then

    min  sum_{k=1..N} ||z_k + d - Gamma(t + k dt)||^2_Qz + ||u_k - u_ref,k||^2_Ru
         (+ ||u_k - u_{k-1}||^2_Rdu)
    s.t. r_0 = r0,  r_k = A_d,k r_{k-1} + B_d,k u_k + c_d,k   (backward Euler of the local
         model linearised along the previous iterate), z_k = H_k r_k + g_k,
         u_low <= u_k <= u_high,  ||r_k - rbar_k||_inf <= Delta + s,  s >= 0,
         n_j^T (z_k - c_j) >= rho_j + margin for every spherical obstacle j,

with the trust-region slack s penalised by omega s (docs/methods.md, "The MPC") and d the
observed tip's offset from the model's tip at r0 (``tip_offset``, offset-free MPC; 0 when
switched off). Obstacles
are linearised at the previous iterate's tips (n_j the unit normal there); hard by default,
softened by one penalised slack only when a subproblem is infeasible (counted). GuSTO: a
step leaving the trust region raises omega (x ``penalty_growth``), a step whose
model-error ratio is above ``ratio`` shrinks Delta (x ``shrink``), a small change of r
stops; the first solve of an episode iterates, later ones start from the shifted previous
plan. The first input u_1 is applied.

The convex subproblem is built once per episode (controllers/mpc/qp.py), so a solve is a
data update and a warm-started OSQP call. A subproblem that fails gives a bounded input
(the shifted plan, else the static input of the local model) and is counted in
:meth:`MPC.diagnostics`; ``act()`` never raises for a solver problem.
"""
from __future__ import annotations

import dataclasses
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..base import Controller, EpisodeSpec
from .model import PlanningModel, fit_start, rollout
from .qp import INF, CvxpyQP, DirectQP, weight_root

INPUT_COSTS = ("total", "static", "target")
DATA_LIMIT = 1e12     # largest |entry| of a subproblem's data (NaN compares False)


@dataclass(frozen=True)
class CostSettings:
    """The tracking cost.

    Attributes:
        horizon: N, control steps planned (the horizon is N dt).
        Qz: workspace weight (scalar, diagonal (w,) or (w, w)), per workspace unit^2;
            only the task's scored axes count.
        Ru: input weight (scalar, diagonal (n_u,) or matrix), per input unit^2.
        Rdu: weight of the input rate ||u_k - u_{k-1}||^2 (u_0 the last applied input);
            0 leaves it out (the paper).
        input_cost: what Ru penalises: "total" ||u|| (eq. aSSM_mpc); "static" the deviation
            from the local model's static input u_s (no steady offset from holding a
            deflected static state); "target" the deviation from the model's learned
            static input at each target Gamma_k (a quasi-static feedforward).
        tip_offset: the cost sees the model's tips shifted by the observed offset
            d = z_observed - z_model(r0) of the current step (offset-free MPC): a reduced
            model's chart and lift do not return the observed tip off its manifold (the
            long arm's aSSM by 0.12 m along its closed loop, ``benchmarks/
            model_vs_koopman.py``); d = 0 for a model whose state holds the tip (Koopman).
            Off by default: on with the arms' rows; on the pendulum it tightens the
            tracking into its test obstacles (hard constraints violated by 18 mrad against
            under 2.7 without it), and the trunk's rows were not rerun with it.
    """

    horizon: int = 2
    Qz: float | tuple = 1.0
    Ru: float | tuple = 1e-3
    Rdu: float | tuple = 0.0
    input_cost: str = "total"
    tip_offset: bool = False


@dataclass(frozen=True)
class SCPSettings:
    """GuSTO's sequential convex programming (trust region on r, in reduced units)."""

    trust_region: float = 1e4      # initial inf-norm trust region Delta
    penalty: float = 1.0           # initial weight omega of the trust-region slack
    penalty_growth: float = 5.0    # omega *= this when a solution leaves the trust region
    penalty_max: float = 1e10      # stop raising omega beyond this
    ratio: float = 0.1             # accept a step if the model-error ratio is at most this
    shrink: float = 0.5            # else Delta *= this
    converge: float = 1e-3         # stop when the mean change of r is below this
    first_iters: int = 20          # SCP iterations on an episode's first solve
    iters: int = 1                 # on later solves (warm-started from the shifted plan)


@dataclass(frozen=True)
class ObstacleSettings:
    """The task's spherical obstacles ||z - c|| >= rho, linearised at the previous iterate.

    ``obstacle_mode`` "hard" keeps n^T (z_k - c) >= rho + ``obstacle_margin`` as a
    constraint (the margin absorbs the linearisation error along the arc between the
    linearisation point and the solution) and falls back to "soft" for a subproblem that
    is infeasible; "soft" always allows one slack sigma >= 0 at cost
    ``obstacle_penalty`` sigma (per workspace unit). ``obstacle_offset``: the constraints
    see the model's tips shifted by the observed offset d = z_observed - z_model(r0) of the
    current step (a reduced model's chart and lift do not return the observed tip
    exactly; on the trunk the offset is of the order of the violations it causes).
    """

    obstacles: bool = True
    obstacle_mode: str = "hard"
    obstacle_penalty: float = 1e4
    obstacle_margin: float = 0.0
    obstacle_offset: bool = True


@dataclass(frozen=True)
class QPSettings:
    """The QP backend: "direct" (the subproblem assembled once on a fixed sparsity pattern,
    data updated in place; ``solver`` "OSQP", warm-started ADMM with polishing and Clarabel
    for a solve it does not finish, or "Clarabel", the interior point alone, for models
    whose subproblems OSQP stalls on: TPWL's) or "cvxpy" (one Parameter problem per
    episode; any installed cvxpy solver)."""

    backend: str = "direct"
    solver: str = "OSQP"
    solver_opts: dict = field(default_factory=dict)


@dataclass(frozen=True)
class EstimateSettings:
    """How r0 is estimated at each control step.

    ``observer`` "chart": r0 is the model's own estimate from the observable history (the
    aSSM's chart r0 = V^T (y - y_s), the paper's eq. aSSM_mpc). "ekf": an extended Kalman
    filter on the local model: the previous estimate is stepped under the applied input,
    carried into the new local model's coordinates and corrected by the observed tip
    alone (the freshest sample; the chart's delay vector spans 0.4 s on the long arm and
    carries no velocity at the control rate). Process covariance ``observer_q`` I per step
    against a unit tip covariance (r is in tip units for the SSMs: V is orthonormal);
    the first step starts from the chart with covariance ``observer_p0`` I. "mhe": a
    moving-horizon fit: the start of the last ``observer_window`` steps whose roll-out
    under the applied inputs (current local model) fits the observed tips of those steps
    best (Levenberg-Marquardt, about 3x the act() time of the chart), rolled to now; the
    chart until the window is full. Local models with a ``carry(other, r)`` method (the
    SSMs') map states between static points; others share one coordinate system
    (Koopman, TPWL). Neither observer beat the chart on the arms (docs/mpc.md,
    *Diagnosis*).
    """

    observer: str = "chart"
    observer_q: float = 1e-2
    observer_p0: float = 1.0
    observer_window: int = 5


OBSERVERS = ("chart", "ekf", "mhe")
DIRECT_SOLVERS = ("OSQP", "Clarabel")

_GROUPS = {"cost": CostSettings, "scp": SCPSettings, "obstacles": ObstacleSettings,
           "qp": QPSettings, "estimate": EstimateSettings}


@dataclass(frozen=True)
class MPCSettings:
    """Every setting of :class:`MPC`, grouped; :meth:`replace` takes flat names."""

    cost: CostSettings = field(default_factory=CostSettings)
    scp: SCPSettings = field(default_factory=SCPSettings)
    obstacles: ObstacleSettings = field(default_factory=ObstacleSettings)
    qp: QPSettings = field(default_factory=QPSettings)
    estimate: EstimateSettings = field(default_factory=EstimateSettings)

    def replace(self, **flat) -> "MPCSettings":
        """A copy with settings given by their flat names (``horizon=5, Ru=1e-5, ...``)."""
        groups = {g: {} for g in _GROUPS}
        for key, value in flat.items():
            owner = [g for g, cls in _GROUPS.items() if key in cls.__dataclass_fields__]
            if not owner:
                raise TypeError(f"unknown MPC setting {key!r}; known: {sorted(self.names())}")
            groups[owner[0]][key] = value
        return MPCSettings(**{g: dataclasses.replace(getattr(self, g), **kw)
                              for g, kw in groups.items()})

    def flat(self) -> dict:
        """Every setting by its flat name."""
        return {k: v for g in _GROUPS for k, v in dataclasses.asdict(getattr(self, g)).items()}

    @staticmethod
    def names() -> set[str]:
        return {k for cls in _GROUPS.values() for k in cls.__dataclass_fields__}


def _check(s: MPCSettings) -> None:
    c, o, q = s.cost, s.obstacles, s.qp
    if int(c.horizon) < 1:
        raise ValueError(f"horizon must be >= 1 control step, got {c.horizon}")
    if c.input_cost not in INPUT_COSTS:
        raise ValueError(f"input_cost must be one of {INPUT_COSTS}, got {c.input_cost!r}")
    if s.estimate.observer not in OBSERVERS:
        raise ValueError(f"observer must be one of {OBSERVERS}, got {s.estimate.observer!r}")
    if not (s.estimate.observer_q > 0 and s.estimate.observer_p0 > 0):
        raise ValueError("observer_q and observer_p0 must be > 0")
    if int(s.estimate.observer_window) < 1:
        raise ValueError(f"observer_window must be >= 1 step, got {s.estimate.observer_window}")
    if o.obstacle_mode not in ("hard", "soft"):
        raise ValueError(f"obstacle_mode must be 'hard' or 'soft', got {o.obstacle_mode!r}")
    if q.backend not in ("direct", "cvxpy"):
        raise ValueError(f"backend must be 'direct' or 'cvxpy', got {q.backend!r}")
    if q.backend == "direct" and q.solver not in DIRECT_SOLVERS:
        raise ValueError(f"the direct backend solves with one of {DIRECT_SOLVERS} (got solver "
                         f"{q.solver!r}); use backend='cvxpy' for other solvers")
    if q.backend == "direct" and q.solver == "Clarabel" and q.solver_opts:
        raise ValueError("the direct backend runs Clarabel with its defaults; solver_opts "
                         f"{dict(q.solver_opts)} would be ignored")
    if q.backend == "cvxpy":
        import cvxpy as cp
        if q.solver not in cp.installed_solvers():
            raise ValueError(f"solver {q.solver!r} is not installed; "
                             f"available: {cp.installed_solvers()}")


class MPC(Controller):
    """MPC on any :class:`~controllers.mpc.model.PlanningModel`.

    Args:
        model: the planning model (checked against the env at reset).
        settings: an :class:`MPCSettings` (default: its defaults).
        name: the leaderboard name (default ``"mpc-" + model.variant``).
        **overrides: settings by flat name, applied over ``settings``.
    """

    def __init__(self, model: PlanningModel, settings: MPCSettings | None = None,
                 name: str | None = None, **overrides) -> None:
        if not isinstance(model, PlanningModel):
            raise TypeError(f"MPC needs a PlanningModel (controllers.mpc.model), got "
                            f"{type(model).__name__}")
        self.model = model
        self.settings = (settings or MPCSettings()).replace(**overrides)
        _check(self.settings)
        if (self.settings.cost.input_cost == "target"
                and model.static_inputs(np.zeros((1, model.n_w))) is None):
            raise ValueError(f"input_cost='target' needs a model with a static map; this "
                             f"{model.variant} model has none (an SSM model needs grid='tip')")
        qp = self.settings.qp
        default = {}
        if qp.solver == "OSQP" and qp.backend == "cvxpy":
            default = {"eps_abs": 1e-6, "eps_rel": 1e-6, "max_iter": 10000, "polishing": True,
                       "warm_start": True}
        elif qp.solver == "OSQP":
            # ADMM to 1e-3, then polishing (an active-set solve) gives the exact solution:
            # the same inputs as ADMM to 1e-6 on the trunk (|du| = 0 over 200 steps) at a
            # tenth of the iterations; a failed polish re-solves to 1e-6 (``tight``). OSQP
            # runs without its Ruiz scaling first, scaled only where that does not polish
            # (``unscaled_first``, :class:`.qp.DirectQP`; issue 29)
            default = {"eps_abs": 1e-3, "eps_rel": 1e-3, "max_iter": 10000, "polishing": True,
                       "warm_starting": True, "tight": {"eps_abs": 1e-6, "eps_rel": 1e-6},
                       "unscaled_first": True}
        self._solver_opts = {**default, **(qp.solver_opts or {})}
        self.privileged = bool(model.privileged)
        self.name = name or f"mpc-{model.variant}"
        self.stats: dict = {}

    @property
    def horizon(self) -> int:
        return int(self.settings.cost.horizon)

    # -- episode setup ---------------------------------------------------------------------
    def reset(self, spec: EpisodeSpec) -> None:
        super().reset(spec)
        self.model.check(spec)
        s = self.settings
        N, d, n_u, w = self.horizon, self.model.dim, spec.n_u, spec.n_w
        Lq = weight_root(s.cost.Qz, w, "Qz")
        axes = getattr(spec.task, "scored_axes", None)
        if axes is not None:                      # unscored workspace axes cost nothing
            mask = np.zeros(w)
            mask[list(axes)] = 1.0
            Lq = Lq * mask
        self._Lq = Lq
        Lr = weight_root(s.cost.Ru, n_u, "Ru")
        lo, hi = np.asarray(spec.u_low, float), np.asarray(spec.u_high, float)
        # inputs scaled to [-1, 1]: u = u_c + S v (conditions OSQP for mN-sized inputs)
        self._u_c, self._S = 0.5 * (lo + hi), 0.5 * (hi - lo)
        LrS = Lr * self._S
        self._Lr = Lr
        Ldu = weight_root(s.cost.Rdu, n_u, "Rdu") * self._S
        o = s.obstacles
        obs = tuple(spec.task.obstacles) if o.obstacles else ()
        self._obs_c = np.array([ob.center for ob in obs], float).reshape(len(obs), w)
        self._obs_rho = np.array([ob.radius for ob in obs], float) + o.obstacle_margin
        if s.qp.backend == "cvxpy":
            self._qp = CvxpyQP(N, d, n_u, w, LrS, Ldu, s.qp.solver, self._solver_opts, len(obs))
        else:
            self._qp = DirectQP(N, d, n_u, w, LrS, Ldu, self._solver_opts, len(obs),
                                solver=s.qp.solver)
        self._hist: deque = deque(maxlen=int(self.model.n_history))
        self._u_prev = None            # previous optimal inputs (N, n_u), physical units
        self._first = True
        self._estimate = None   # "ekf": (local model, r, P) of the last step; "mhe": (tips, inputs)
        self._mhe_start = None
        self.stats = {"qp_solves": 0, "rejected": 0, "failed": 0, "obstacle_softened": 0,
                      "iters": []}

    def diagnostics(self) -> dict:
        """The episode's solver counts: failed subproblems, SCP steps rejected by GuSTO,
        subproblems solved, hard obstacle constraints softened because infeasible."""
        st = self.stats
        return {"solver_failures": st.get("failed", 0), "scp_rejected": st.get("rejected", 0),
                "qp_solves": st.get("qp_solves", 0),
                "obstacle_softened": st.get("obstacle_softened", 0)}

    # -- the control law -------------------------------------------------------------------
    def _targets(self, t: float) -> np.ndarray:
        """Gamma(t + k dt), k = 1..N (N, w)."""
        return np.asarray(self.spec.task(t + self.spec.dt * np.arange(1, self.horizon + 1)), float)

    def _rollout(self, loc, r0, U) -> np.ndarray:
        """r along U (N, n_u) from r0 under the local model, (N + 1, d)."""
        return rollout(loc, r0, U, self.spec.dt)

    def _qp_data(self, lin, r0, r_ref, u_ref, gamma, delta, omega) -> dict | None:
        """The subproblem's data along (r_ref (N+1, d), u_ref (N, n_u)), or None if not finite."""
        h = self.spec.dt
        Ad, Bd, cd = lin.backward_euler(h)
        cd = cd + Bd @ self._u_c                     # u = u_c + S v
        BdS = Bd * self._S
        Hq = np.einsum("ij,njk->nik", self._Lq, lin.H)
        g_cost = lin.g + self._z_offset if self.settings.cost.tip_offset else lin.g
        gq = (g_cost - gamma) @ self._Lq.T
        # a diverging local model gives finite but absurd data that overflows in the QP
        data = np.concatenate([a.reshape(-1) for a in (Ad, BdS, cd, Hq, gq, r0, r_ref)])
        if not np.all(np.abs(data) < DATA_LIMIT):
            return None
        cost = self.settings.cost.input_cost
        if cost == "total":
            u_cost = np.zeros((self.horizon, len(self._u_c)))
        elif cost == "static":
            u_cost = np.tile(self._u_s_now, (self.horizon, 1))
        else:
            u_cost = self._u_target
        v_ref = (u_ref - self._u_c) / self._S
        q = {"A": Ad, "B": BdS, "c": cd, "H": Hq, "g": gq, "r0": r0, "rc": r_ref[1:],
             "delta": delta, "omega": omega, "ur": (self._u_c - u_cost) @ self._Lr.T,
             "v_prev": (self._u_applied - self._u_c) / self._S,
             "x0": np.concatenate([r_ref[1:].reshape(-1), v_ref.reshape(-1)])}
        if len(self._obs_rho):
            # n^T (H r + g + d - c) >= rho, n the unit normal at the reference tip, d the
            # observed offset of the model's tip
            g = lin.g + self._z_offset
            z_ref = np.einsum("nij,nj->ni", lin.H, r_ref[1:]) + g              # (N, w)
            diff = z_ref[:, None, :] - self._obs_c[None]                       # (N, n_o, w)
            dist = np.linalg.norm(diff, axis=-1, keepdims=True)
            away = gamma[:, None, :] - self._obs_c[None]                       # fallback
            nrm = np.where(dist > 1e-9, diff / np.maximum(dist, 1e-300),
                           away / np.maximum(np.linalg.norm(away, axis=-1, keepdims=True), 1e-300))
            q["Ao"] = np.einsum("now,nwd->nod", nrm, lin.H)
            q["bo"] = (self._obs_rho[None] + np.einsum("now,ow->no", nrm, self._obs_c)
                       - np.einsum("now,nw->no", nrm, g))
            q["omega_o"] = self.settings.obstacles.obstacle_penalty
            q["sigma_max"] = 0.0 if self.settings.obstacles.obstacle_mode == "hard" else INF
        return q

    def _solve_qp(self, loc, r0, r_ref, u_ref, gamma, delta, omega):
        """One convex subproblem; (r (N+1, d), u (N, n_u), J, slack, linearisation) or None."""
        lin = loc.linearise(r_ref[1:], u_ref)       # at the end point of each step
        q = self._qp_data(lin, r0, r_ref, u_ref, gamma, delta, omega)
        if q is None:
            return None
        sol = self._call_solver(q)
        if sol is None and q.get("sigma_max") == 0.0:
            q["sigma_max"] = INF                      # infeasible with hard obstacles: soften
            sol = self._call_solver(q)
            if sol is not None:
                self.stats["obstacle_softened"] += 1
        if sol is None:
            return None
        u = self._u_c + self._S * np.clip(sol.v, -1.0, 1.0)
        return sol.r, u, sol.J, sol.slack, lin

    def _call_solver(self, q):
        self.stats["qp_solves"] += 1
        try:
            return self._qp.solve(q)
        except (ValueError, ArithmeticError, RuntimeError):   # a solver fault is a failed solve
            return None

    def _accuracy(self, loc, lin, r, u, J) -> float:
        """GuSTO's model-error ratio rho = sum h ||f - f_lin|| / (J + sum h ||f_lin||) at the
        new iterate, f the local model's vector field, f_lin its linearisation."""
        h = self.spec.dt
        f = loc.rhs(r[1:], u)
        f_lin = (np.einsum("nij,nj->ni", lin.A, r[1:]) + np.einsum("nij,nj->ni", lin.B, u) + lin.c)
        err = h * np.sum(np.linalg.norm(f - f_lin, axis=1))
        approx = h * np.sum(np.linalg.norm(f_lin, axis=1))
        return float(err / max(J + approx, 1e-300))

    def _filter(self, loc, r_chart, z_obs):
        """The EKF's estimate of r0 in ``loc``'s coordinates (:class:`EstimateSettings`)."""
        e = self.settings.estimate
        d = r_chart.shape[0]
        if self._estimate is None or not np.all(np.isfinite(z_obs)):
            self._estimate = (loc, r_chart, e.observer_p0 * np.eye(d))
            return r_chart
        loc_p, r_p, P = self._estimate
        u, h = self._u_applied, self.spec.dt
        with np.errstate(all="ignore"):
            r_pred = loc_p.step(r_p, u, h)
            A = loc_p.linearise(r_pred[None], u[None]).A[0]
            F = np.linalg.inv(np.eye(d) - h * A)         # the step's Jacobian (backward Euler)
            carry = getattr(loc, "carry", None)
            if carry is not None and loc is not loc_p:
                r_pred = carry(loc_p, r_pred)
            P = F @ P @ F.T + e.observer_q * np.eye(d)
            lin = loc.linearise(r_pred[None], u[None])
            H = lin.H[0]
            S = H @ P @ H.T + np.eye(H.shape[0])
            K = np.linalg.solve(S, H @ P).T
            r = r_pred + K @ (z_obs - H @ r_pred - lin.g[0])
            P = (np.eye(d) - K @ H) @ P
        if not (np.all(np.isfinite(r)) and np.all(np.abs(r) < DATA_LIMIT)):
            r, P = r_chart, e.observer_p0 * np.eye(d)     # the filter diverged: restart
            self.stats["observer_restarts"] = self.stats.get("observer_restarts", 0) + 1
        self._estimate = (loc, r, 0.5 * (P + P.T))
        return r

    def _mhe(self, loc, r_chart, z_obs):
        """r0 from the start of the last M steps that fits their observed tips best."""
        M = int(self.settings.estimate.observer_window)
        if self._estimate is None:
            self._estimate = ([], [])
        zs, us = self._estimate
        if len(zs):
            us.append(self._u_applied.copy())
        zs.append(np.asarray(z_obs, float))
        del zs[:-M - 1], us[:-M]
        if len(zs) < M + 1 or not np.all(np.isfinite(zs)):
            return r_chart
        # the last fit's second state (the previous local model's coordinates) starts it
        x0 = self._mhe_start
        if x0 is None or x0.shape != r_chart.shape:
            x0 = r_chart
        rs, _ = fit_start(loc, x0, np.array(us), np.array(zs), self.spec.dt)
        self._mhe_start = rs[1]
        r = rs[-1]
        return r if np.all(np.isfinite(r)) and np.all(np.abs(r) < DATA_LIMIT) else r_chart

    def act(self, obs, info):
        spec, m, N, scp = self.spec, self.model, self.horizon, self.settings.scp
        y_obs = np.asarray(info["observable"], float)
        if not self._hist:
            self._hist.extend([y_obs] * self._hist.maxlen)   # pad with the first sample
        else:
            self._hist.append(y_obs)
        gamma = self._targets(float(info["time"]))
        target_cost = self.settings.cost.input_cost == "target"
        u_t = None
        if target_cost and hasattr(m, "localise_and_static"):
            # the local model and the static inputs at the targets from one evaluation of
            # the model's interpolated coefficients
            loc, r0, u_t = m.localise_and_static(np.asarray(self._hist), spec, gamma)
            u_t = None if u_t is None else np.asarray(u_t, float)
        else:
            loc, r0 = m.localise(np.asarray(self._hist), spec)
        if self.settings.estimate.observer == "ekf":
            r0 = self._filter(loc, r0, spec.split(obs)[0])
        elif self.settings.estimate.observer == "mhe":
            r0 = self._mhe(loc, r0, spec.split(obs)[0])
        lo, hi = spec.u_low, spec.u_high
        u_s = np.asarray(loc.u_s, float)
        u_s = np.clip(u_s if np.all(np.isfinite(u_s)) else np.zeros(spec.n_u), lo, hi)
        self._u_s_now = u_s
        if self._u_prev is None:
            self._u_applied = np.clip(np.zeros(spec.n_u), lo, hi)
            u_ref = np.tile(u_s, (N, 1))
        else:
            u_ref = np.concatenate([self._u_prev[1:], self._u_prev[-1:]])
        r_ref = self._rollout(loc, r0, u_ref)
        if not np.all(np.abs(r_ref) < DATA_LIMIT):     # the local model diverged along the plan
            r_ref = np.tile(r0, (N + 1, 1))
        self._z_offset = np.zeros(spec.n_w)
        if (len(self._obs_rho) and self.settings.obstacles.obstacle_offset) or (
                self.settings.cost.tip_offset):
            lin0 = loc.linearise(r0[None], u_ref[:1])
            z0 = lin0.H[0] @ r0 + lin0.g[0]
            d = spec.split(obs)[0] - z0
            if np.all(np.isfinite(d)):
                self._z_offset = d
        if target_cost:
            if u_t is None:
                u_t = np.asarray(m.static_inputs(gamma), float)
            ok = np.all(np.isfinite(u_t), axis=1)
            self._u_target = np.clip(np.where(ok[:, None], u_t, u_s), lo, hi)
        delta, omega = scp.trust_region, scp.penalty
        max_iters = scp.first_iters if self._first else scp.iters
        self._first = False
        it = 0
        while it < max_iters and omega <= scp.penalty_max:
            it += 1
            sol = self._solve_qp(loc, r0, r_ref, u_ref, gamma, delta, omega)
            if sol is None:
                self.stats["failed"] += 1
                break
            r, u, J, slack, lin = sol
            if np.max(np.abs(r[1:] - r_ref[1:])) - delta > 1e-6:   # left the trust region
                omega *= scp.penalty_growth
                self.stats["rejected"] += 1
                continue
            if self._accuracy(loc, lin, r, u, J) > scp.ratio:
                delta *= scp.shrink
                self.stats["rejected"] += 1
                continue
            change = np.mean(np.linalg.norm(r[1:] - r_ref[1:], axis=1))
            r_ref, u_ref = r, u
            if change <= scp.converge:
                break
        self.stats["iters"].append(it)
        self._u_prev = u_ref
        self._u_applied = np.clip(u_ref[0], lo, hi)
        return self._u_applied.copy()
