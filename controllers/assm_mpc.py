"""The aSSM model-predictive controller (seed eq. aSSM_mpc), solved by GuSTO-style SCP.

At every control step the observed delay vector y picks the static point the robot is
attributed to (the inverse chart), the local SSM-reduced model is frozen there for the
horizon (``model.local(y)``), r0 = V^T (y - y_s), and

    min  sum_{k=1..N} ||z_k - Gamma(t + k dt)||^2_Qz + ||u_k||^2_Ru
    s.t. r_0 = r0,  r_k = A_d,k r_{k-1} + B_d,k u_k + c_d,k   (backward Euler of the
         model linearised along the previous iterate), z_k = H_k r_k + g_k,
         u_low <= u_k <= u_high,  ||r_k - rbar_k||_inf <= Delta + s,  s >= 0,

with the trust-region slack s penalised by omega s (methods.md, "The aSSM MPC"), and the
task's spherical obstacles linearised at the previous iterate (soft, penalised). GuSTO:
a step leaving the trust region raises omega (x5), a step whose model-error ratio is
above 0.1 shrinks Delta (x0.5), a small change of r stops; the first solve of an episode
iterates, later ones do one QP from the shifted previous solution. The first input u_1
is applied; the shifted plan is the next step's reference.

The convex subproblem is built once per episode, so a solve is a data update and a
warm-started OSQP call: either assembled for OSQP directly on a fixed sparsity pattern
(``backend="direct"``, the default) or as one cvxpy problem with Parameters
(``backend="cvxpy"``, the same solutions, a few ms of canonicalisation per solve).

Departures from the paper's cost, both options: ``input_cost`` ("total" is the paper's
||u||_Ru; "static" and "target" centre it on a static input) and ``Rdu`` (an input-rate
weight, 0 by default). Settings per robot: :data:`PRESETS`; :func:`pretrained_mpc`.
"""
from __future__ import annotations

from collections import deque

import numpy as np

from .base import Controller, EpisodeSpec
from .ssm.models import SSMModel, ZerothOrderSSM


def _weight_root(w, n: int, what: str) -> np.ndarray:
    """L with L^T L = W, for a weight given as a scalar, a diagonal (n,) or a matrix (n, n)."""
    w = np.asarray(w, float)
    if w.ndim == 0:
        w = np.full(n, float(w))
    if w.ndim == 1:
        if w.shape != (n,) or np.any(w < 0):
            raise ValueError(f"{what} must be >= 0, a scalar or {n} diagonal entries, got {w}")
        return np.diag(np.sqrt(w))
    if w.shape != (n, n) or not np.allclose(w, w.T):
        raise ValueError(f"{what} must be a symmetric ({n}, {n}) matrix, got shape {w.shape}")
    vals, vecs = np.linalg.eigh(w)
    if vals.min() < -1e-12 * max(1.0, vals.max()):
        raise ValueError(f"{what} must be positive semi-definite")
    return (vecs * np.sqrt(np.clip(vals, 0.0, None))).T


class _CvxpyQP:
    """The convex subproblem as one cvxpy problem with Parameters (built once per episode)."""

    def __init__(self, N, d, n_u, w, LrS, Ldu, solver, opts, n_o: int = 0):
        import cvxpy as cp            # only this backend needs it (import takes ~1 s)
        self.cp = cp
        r = cp.Variable((N + 1, d), name="r")
        v = cp.Variable((N, n_u), name="v")
        s = cp.Variable(nonneg=True, name="slack")
        # per-step blocks stacked into a few Parameters (each assignment costs cvxpy time)
        P = {"A": cp.Parameter((N * d, d), name="A_d"), "B": cp.Parameter((N * d, n_u), name="B_d"),
             "c": cp.Parameter((N, d), name="c_d"), "H": cp.Parameter((N * w, d), name="H"),
             "g": cp.Parameter((N, w), name="g"),
             "r0": cp.Parameter(d, name="r0"), "rc": cp.Parameter((N, d), name="rc"),
             "delta": cp.Parameter(nonneg=True, name="delta"),
             "omega": cp.Parameter(nonneg=True, name="omega"),
             "ur": cp.Parameter((N, n_u), name="ur"), "v_prev": cp.Parameter(n_u, name="v_prev")}
        rate = bool(np.any(Ldu != 0))
        cost, cons = 0, [r[0] == P["r0"], v >= -1, v <= 1,
                         cp.abs(r[1:] - P["rc"]) <= P["delta"] + s]
        for k in range(N):
            bd, bw = slice(k * d, (k + 1) * d), slice(k * w, (k + 1) * w)
            cons.append(r[k + 1] == P["A"][bd] @ r[k] + P["B"][bd] @ v[k] + P["c"][k])
            cost += cp.sum_squares(P["H"][bw] @ r[k + 1] + P["g"][k])
            cost += cp.sum_squares(LrS @ v[k] + P["ur"][k])
            if rate:
                cost += cp.sum_squares(Ldu @ (v[k] - (v[k - 1] if k else P["v_prev"])))
        cost += P["omega"] * s
        self.n_o = n_o
        if n_o:        # linearised obstacles a^T r_k + sigma >= b, sigma >= 0 penalised
            sigma = cp.Variable(nonneg=True, name="sigma")
            P["Ao"] = cp.Parameter((N * n_o, d), name="Ao")
            P["bo"] = cp.Parameter((N, n_o), name="bo")
            P["omega_o"] = cp.Parameter(nonneg=True, name="omega_o")
            for k in range(N):
                cons.append(P["Ao"][k * n_o:(k + 1) * n_o] @ r[k + 1] + sigma >= P["bo"][k])
            cost += P["omega_o"] * sigma
        self.prob = cp.Problem(cp.Minimize(cost), cons)
        if not self.prob.is_dcp(dpp=True):
            raise RuntimeError("internal: the MPC subproblem is not DPP")
        self.r, self.v, self.s, self.P = r, v, s, P
        self.solver, self.opts = solver, opts

    def solve(self, q):
        P, cp = self.P, self.cp
        P["A"].value = q["A"].reshape(-1, q["A"].shape[-1])
        P["B"].value = q["B"].reshape(-1, q["B"].shape[-1])
        P["H"].value = q["H"].reshape(-1, q["H"].shape[-1])
        for k in ("c", "g", "r0", "rc", "delta", "omega", "ur", "v_prev"):
            P[k].value = q[k]
        if self.n_o:
            P["Ao"].value = q["Ao"].reshape(-1, q["Ao"].shape[-1])
            P["bo"].value, P["omega_o"].value = q["bo"], q["omega_o"]
        try:
            J = self.prob.solve(solver=self.solver, **self.opts)
        except cp.SolverError:
            return None
        if self.prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or self.v.value is None:
            return None
        return self.r.value.copy(), self.v.value.copy(), float(J), float(self.s.value)


class _DirectQP:
    """The same subproblem assembled for OSQP directly on a fixed sparsity pattern: a solve
    is a data update (``Px``, ``Ax``, ``q``, ``l``, ``u``) and a warm-started OSQP call,
    without cvxpy's per-solve canonicalisation (a few ms).

    x = (r_1..r_N, v_1..v_N, s[, sigma]); cost 1/2 x^T P x + q^T x + const, equal to the
    cvxpy one. ``n_o`` linearised obstacle rows per step share the slack sigma.
    """

    def __init__(self, N, d, n_u, w, LrS, Ldu, opts, n_o: int = 0):
        import osqp
        from scipy import sparse
        self.N, self.d, self.n_u, self.n_o = N, d, n_u, n_o
        nr, nv = N * d, N * n_u
        self.i_s = nr + nv                        # trust-region slack
        self.i_o = nr + nv + 1                    # obstacle slack (if any)
        self.n = n = nr + nv + 1 + (1 if n_o else 0)
        self.ir = lambda k: slice(k * d, (k + 1) * d)                 # r_{k+1}
        self.iv = lambda k: slice(nr + k * n_u, nr + (k + 1) * n_u)    # v_{k+1}
        # constant input part of the cost: ||G v + ur||^2 + ||L (D v - e)||^2
        G = np.kron(np.eye(N), LrS)
        D = np.eye(nv) - np.eye(nv, k=-n_u)
        LD = np.kron(np.eye(N), Ldu) @ D
        self.G, self.LD, self.Ldu = G, LD, Ldu
        Pm = np.zeros((n, n), bool)
        for k in range(N):
            Pm[self.ir(k), self.ir(k)] = True
        Pm[nr:nr + nv, nr:nr + nv] = True
        self.P_v = 2.0 * (G.T @ G + LD.T @ LD)
        # rows: dynamics (N d), input box (N n_u), trust region (2 N d), s >= 0,
        # obstacles (N n_o), sigma >= 0
        no = N * n_o
        m = nr + nv + 2 * nr + 1 + (no + 1 if n_o else 0)
        Am = np.zeros((m, n), bool)
        A0 = np.zeros((m, n))
        for k in range(N):
            rows = slice(k * d, (k + 1) * d)
            Am[rows, self.ir(k)] = True
            if k:
                Am[rows, self.ir(k - 1)] = True
            Am[rows, self.iv(k)] = True
        A0[nr:nr + nv, nr:nr + nv] = np.eye(nv)
        t0, t1 = nr + nv, nr + nv + nr
        self.t0 = t0
        A0[t0:t1, :nr] = np.eye(nr)
        A0[t0:t1, self.i_s] = -1.0                      # r - s <= rc + delta
        A0[t1:t1 + nr, :nr] = np.eye(nr)
        A0[t1:t1 + nr, self.i_s] = 1.0                  # r + s >= rc - delta
        A0[t1 + nr, self.i_s] = 1.0                     # s >= 0
        l0 = [np.zeros(nr), -np.ones(nv), np.full(nr, -np.inf), np.zeros(nr), [0.0]]
        u0 = [np.zeros(nr), np.ones(nv), np.zeros(nr), np.full(nr, np.inf), [np.inf]]
        if n_o:
            self.o0 = o0 = t1 + nr + 1
            for k in range(N):
                Am[o0 + k * n_o:o0 + (k + 1) * n_o, self.ir(k)] = True
            A0[o0:o0 + no, self.i_o] = 1.0              # a^T r + sigma >= b
            A0[o0 + no, self.i_o] = 1.0                 # sigma >= 0
            l0 += [np.zeros(no), [0.0]]
            u0 += [np.full(no, np.inf), [np.inf]]
        Am |= A0 != 0
        self.A0, self.m = A0, m
        self.P_idx = self._pattern(np.triu(Pm))
        self.A_idx = self._pattern(Am)
        self.l0, self.u0 = np.concatenate(l0), np.concatenate(u0)
        self.osqp, self.sparse, self.opts = osqp, sparse, opts
        self.solver = None

    def _pattern(self, mask):
        """(rows, cols, indptr) of a boolean mask in CSC order."""
        cols, rows = np.nonzero(mask.T)
        indptr = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=mask.shape[1]))])
        return rows, cols, indptr

    def _csc(self, dense, idx):
        rows, cols, indptr = idx
        return self.sparse.csc_matrix((dense[rows, cols], rows, indptr), shape=dense.shape)

    def solve(self, q):
        N, d, nr, nv = self.N, self.d, self.N * self.d, self.N * self.n_u
        n = self.n
        P = np.zeros((n, n))
        qv = np.zeros(n)
        const = float(np.sum(q["g"] ** 2) + np.sum(q["ur"] ** 2))
        for k in range(N):
            H, g = q["H"][k], q["g"][k]
            P[self.ir(k), self.ir(k)] = 2.0 * H.T @ H
            qv[self.ir(k)] = 2.0 * H.T @ g
        P[nr:nr + nv, nr:nr + nv] = self.P_v
        e = np.zeros(self.LD.shape[0])
        e[:self.n_u] = self.Ldu @ q["v_prev"]          # L (D v - e), e = (L v_0, 0, ...)
        qv[nr:nr + nv] = 2.0 * (self.G.T @ q["ur"].reshape(-1) - self.LD.T @ e)
        const += float(e @ e)
        qv[self.i_s] = q["omega"]
        A = self.A0.copy()
        l, u = self.l0.copy(), self.u0.copy()
        beq = q["c"].copy()
        beq[0] += q["A"][0] @ q["r0"]
        for k in range(N):
            rows = slice(k * d, (k + 1) * d)
            A[rows, self.ir(k)] = np.eye(d)
            if k:
                A[rows, self.ir(k - 1)] = -q["A"][k]
            A[rows, self.iv(k)] = -q["B"][k]
        l[:nr] = u[:nr] = beq.reshape(-1)
        rc = q["rc"].reshape(-1)
        t0 = self.t0
        u[t0:t0 + nr] = rc + q["delta"]
        l[t0 + nr:t0 + 2 * nr] = rc - q["delta"]
        if self.n_o:
            qv[self.i_o] = q["omega_o"]
            o0, n_o = self.o0, self.n_o
            for k in range(N):
                A[o0 + k * n_o:o0 + (k + 1) * n_o, self.ir(k)] = q["Ao"][k]
            l[o0:o0 + N * n_o] = q["bo"].reshape(-1)
        Ps, As = self._csc(np.triu(P), self.P_idx), self._csc(A, self.A_idx)
        if self.solver is None:
            self.solver = self.osqp.OSQP()
            self.solver.setup(Ps, qv, As, l, u, verbose=False, **self.opts)
        else:
            self.solver.update(q=qv, l=l, u=u, Px=Ps.data, Ax=As.data)
        if q.get("x0") is not None:
            self.solver.warm_start(x=np.concatenate([q["x0"], np.zeros(n - nr - nv)]))
        res = self.solver.solve(raise_error=False)
        if res.info.status_val not in (1, 2) or res.x is None or not np.all(np.isfinite(res.x)):
            return None
        x = res.x
        r = np.vstack([q["r0"], x[:nr].reshape(N, d)])
        return (r, x[nr:nr + nv].reshape(N, self.n_u), float(res.info.obj_val + const),
                float(max(x[self.i_s], 0.0)))


class ASSMMPC(Controller):
    """aSSM-reduced MPC on a fitted :class:`~controllers.ssm.models.SSMModel` (any variant:
    the aSSM, or its first- or zeroth-order approximation).

    Args:
        model: a fitted SSM model of the robot the env runs (its ``robot_``, ``dt_``,
            ``n_u_`` and observable size are checked at reset).
        horizon: N, the number of control steps planned (the horizon is N dt).
        Qz: workspace weight (scalar, diagonal (w,) or (w, w)), per workspace unit^2.
        Ru: input weight (scalar, diagonal (n_u,) or matrix), per input unit^2; it
            penalises the total input u, as eq. aSSM_mpc.
        trust_region: initial infinity-norm trust region Delta on r (reduced units).
        penalty: initial weight omega of the trust-region slack; x ``penalty_growth``
            whenever a solution leaves the trust region, up to ``penalty_max``.
        ratio: accept a step if the model-error ratio rho is at most this; else shrink
            Delta by ``shrink``.
        converge: stop the SCP when the mean step change of r is below this.
        first_iters: SCP iterations allowed on the first solve of an episode;
            ``iters`` on the later ones (warm-started from the shifted previous solution).
        input_cost: "total" penalises ||u||_Ru (eq. aSSM_mpc); "static" penalises the
            deviation ||u - u_s||_Ru from the frozen model's static input u_s (no steady
            offset from holding a deflected static state); "target" penalises
            ||u_k - u_s(Gamma_k)||_Ru, u_s(Gamma_k) the model's learned static input
            whose static tip is the target (a data-driven quasi-static feedforward;
            needs a model gridded over the static tip, ``grid="tip"``). A d-dimensional
            SSM moves the tip only along its slow directions within a horizon (the
            pendulum's 2D SSM along one mode shape); the feedforward carries the rest.
        Rdu: weight of the input rate ||u_k - u_{k-1}||^2 (u_0 the last applied input);
            0 (default, the paper) leaves it out.
        solver: cvxpy solver name ("OSQP"; "CLARABEL" also works, without warm start);
            the direct backend is OSQP only.
        backend: "direct" (default) assembles the QP for OSQP on a fixed sparsity pattern
            and updates its data in place; "cvxpy" builds one cvxpy problem with
            Parameters per episode (same problem, same solutions to the solver tolerance,
            a few ms of cvxpy work per solve).
        obstacles: whether to add the task's spherical obstacles ||z - c|| >= rho, each
            linearised at the previous iterate's tips z_k as n^T (z_k - c) >= rho + margin
            (n the unit vector from c to z_k), softened by one slack sigma >= 0 with cost
            ``obstacle_penalty`` sigma (per workspace unit); ``obstacle_margin`` pads rho.
        solver_opts: keyword arguments of the solver.
        name: the leaderboard name (default "assm-mpc" plus the model variant).
    """

    privileged = False

    def __init__(self, model: SSMModel, horizon: int = 2, Qz=1.0, Ru=1e-3,
                 trust_region: float = 1e4, penalty: float = 1.0, penalty_growth: float = 5.0,
                 penalty_max: float = 1e10, ratio: float = 0.1, shrink: float = 0.5,
                 converge: float = 1e-3, first_iters: int = 20, iters: int = 1,
                 input_cost: str = "total", Rdu=0.0, solver: str = "OSQP",
                 backend: str = "direct", obstacles: bool = True,
                 obstacle_penalty: float = 1e4, obstacle_margin: float = 0.0,
                 solver_opts: dict | None = None, name: str | None = None) -> None:
        if not isinstance(model, SSMModel):
            raise TypeError(f"ASSMMPC needs a fitted SSMModel (AdiabaticSSM, FirstOrderSSM, "
                            f"ZerothOrderSSM), got {type(model).__name__}")
        if not hasattr(model, "V0_"):
            raise ValueError("ASSMMPC needs a fitted model (call fit or load_model first)")
        if int(horizon) < 1:
            raise ValueError(f"horizon must be >= 1 control step, got {horizon}")
        self.model = model
        self.horizon = int(horizon)
        self.Qz, self.Ru = Qz, Ru
        self.trust_region, self.penalty = float(trust_region), float(penalty)
        self.penalty_growth, self.penalty_max = float(penalty_growth), float(penalty_max)
        self.ratio, self.shrink, self.converge = float(ratio), float(shrink), float(converge)
        self.first_iters, self.iters = int(first_iters), int(iters)
        if input_cost not in ("total", "static", "target"):
            raise ValueError(f"input_cost must be 'total', 'static' or 'target', got {input_cost!r}")
        if input_cost == "target" and model.grid != "tip":
            raise ValueError("input_cost='target' needs a model gridded over the static tip "
                             f"(grid='tip'), this one has grid={model.grid!r}")
        self.input_cost, self.Rdu = input_cost, Rdu
        self.obstacles, self.obstacle_penalty = bool(obstacles), float(obstacle_penalty)
        self.obstacle_margin = float(obstacle_margin)
        if backend not in ("direct", "cvxpy"):
            raise ValueError(f"backend must be 'direct' or 'cvxpy', got {backend!r}")
        if backend == "direct" and solver != "OSQP":
            raise ValueError(f"the direct backend solves with OSQP only (got solver {solver!r}); "
                             "use backend='cvxpy' for other solvers")
        if backend == "cvxpy":
            import cvxpy as cp
            if solver not in cp.installed_solvers():
                raise ValueError(f"solver {solver!r} is not installed; "
                                 f"available: {cp.installed_solvers()}")
        self.solver, self.backend = solver, backend
        default = {}
        if solver == "OSQP":
            default = {"eps_abs": 1e-6, "eps_rel": 1e-6, "max_iter": 10000, "polishing": True}
            default["warm_start" if backend == "cvxpy" else "warm_starting"] = True
        self.solver_opts = {**default, **(solver_opts or {})}
        self.name = name or ("assm-mpc" if model.variant == "adiabatic"
                             else f"assm-mpc-{model.variant}")
        self.stats: dict = {}

    # -- episode setup ---------------------------------------------------------------------
    def reset(self, spec: EpisodeSpec) -> None:
        super().reset(spec)
        m = self.model
        if m.robot_ != spec.robot_name:
            raise ValueError(f"model learned on robot {m.robot_!r}, env runs {spec.robot_name!r}")
        if not np.isclose(m.dt_, spec.dt):
            raise ValueError(f"model sampled at dt = {m.dt_} s, env steps at {spec.dt} s")
        if m.n_u_ != spec.n_u or len(m.tip_index_) != spec.n_w:
            raise ValueError(f"model has {m.n_u_} inputs and a {len(m.tip_index_)}-D tip, env "
                             f"{spec.n_u} inputs and a {spec.n_w}-D tip")
        N, d, n_u, w = self.horizon, m.dim, spec.n_u, spec.n_w
        self._Lq = _weight_root(self.Qz, w, "Qz")
        Lr = _weight_root(self.Ru, n_u, "Ru")
        lo, hi = np.asarray(spec.u_low, float), np.asarray(spec.u_high, float)
        # inputs scaled to [-1, 1]: u = u_c + S v (conditions OSQP for mN-sized inputs)
        self._u_c, self._S = 0.5 * (lo + hi), 0.5 * (hi - lo)
        S = self._S
        LrS = Lr * S
        self._Lr = Lr
        Ldu = _weight_root(self.Rdu, n_u, "Rdu") * S
        obs = tuple(spec.task.obstacles) if self.obstacles else ()
        self._obs_c = np.array([o.center for o in obs], float).reshape(len(obs), w)
        self._obs_rho = np.array([o.radius for o in obs], float) + self.obstacle_margin
        # the convex subproblem, built once per episode
        if self.backend == "cvxpy":
            self._qp = _CvxpyQP(N, d, n_u, w, LrS, Ldu, self.solver, self.solver_opts, len(obs))
        else:
            self._qp = _DirectQP(N, d, n_u, w, LrS, Ldu, self.solver_opts, len(obs))
        self._hist: deque = deque(maxlen=m.delay_span + 1)
        self._u_prev = None            # previous optimal inputs (N, n_u), physical units
        self._first = True
        self.stats = {"qp_solves": 0, "rejected": 0, "failed": 0, "iters": []}

    # -- the control law -------------------------------------------------------------------
    def _targets(self, t: float) -> np.ndarray:
        """Gamma(t + k dt), k = 1..N (N, w)."""
        return np.asarray(self.spec.task(t + self.spec.dt * np.arange(1, self.horizon + 1)), float)

    def _rollout(self, loc, r0, U) -> np.ndarray:
        """r along U (N, n_u) from r0 under the frozen local model (RK4), (N + 1, d)."""
        rs = np.empty((len(U) + 1, r0.shape[0]))
        rs[0] = r = r0
        with np.errstate(all="ignore"):
            for k, u in enumerate(U):
                r = loc.step(r, u, self.spec.dt)
                rs[k + 1] = r
        return rs

    def _solve_qp(self, loc, r0, r_ref, u_ref, gamma, delta, omega):
        """One convex subproblem along (r_ref (N+1, d), u_ref (N, n_u)); returns
        (r (N+1, d), u (N, n_u), J, slack, linearisation) or None if the solver failed."""
        h = self.spec.dt
        lin = loc.linearise(r_ref[1:], u_ref)       # at the end point of each step
        Ad, Bd, cd = lin.backward_euler(h)
        cd = cd + Bd @ self._u_c                     # u = u_c + S v
        BdS = Bd * self._S
        Hq = np.einsum("ij,njk->nik", self._Lq, lin.H)
        gq = (lin.g - gamma) @ self._Lq.T
        if not all(np.all(np.isfinite(a)) for a in (Ad, BdS, cd, Hq, gq, r0, r_ref)):
            return None
        if self.input_cost == "total":
            u_cost = np.zeros((self.horizon, len(self._u_c)))
        elif self.input_cost == "static":
            u_cost = np.tile(self._u_s_now, (self.horizon, 1))
        else:
            u_cost = self._u_target
        v_ref = (u_ref - self._u_c) / self._S
        q = {"A": Ad, "B": BdS, "c": cd, "H": Hq, "g": gq, "r0": r0, "rc": r_ref[1:],
             "delta": delta, "omega": omega, "ur": (self._u_c - u_cost) @ self._Lr.T,
             "v_prev": (self._u_applied - self._u_c) / self._S,
             "x0": np.concatenate([r_ref[1:].reshape(-1), v_ref.reshape(-1)])}
        if len(self._obs_rho):
            # n^T (H r + g - c) >= rho, n the unit normal at the reference tip
            z_ref = np.einsum("nij,nj->ni", lin.H, r_ref[1:]) + lin.g          # (N, w)
            diff = z_ref[:, None, :] - self._obs_c[None]                       # (N, n_o, w)
            dist = np.linalg.norm(diff, axis=-1, keepdims=True)
            away = gamma[:, None, :] - self._obs_c[None]                       # fallback
            nrm = np.where(dist > 1e-9, diff / np.maximum(dist, 1e-300),
                           away / np.maximum(np.linalg.norm(away, axis=-1, keepdims=True), 1e-300))
            q["Ao"] = np.einsum("now,nwd->nod", nrm, lin.H)
            q["bo"] = (self._obs_rho[None] + np.einsum("now,ow->no", nrm, self._obs_c)
                       - np.einsum("now,nw->no", nrm, lin.g))
            q["omega_o"] = self.obstacle_penalty
        self.stats["qp_solves"] += 1
        sol = self._qp.solve(q)
        if sol is None:
            return None
        r, v, J, slack = sol
        u = self._u_c + self._S * np.clip(v, -1.0, 1.0)
        return r, u, J, slack, lin

    def _accuracy(self, loc, lin, r_ref, u_ref, r, u, J) -> float:
        """GuSTO's model-error ratio rho = sum h ||f - f_lin|| / (J + sum h ||f_lin||) at the
        new iterate, f the local model's vector field, f_lin its linearisation."""
        h = self.spec.dt
        f = loc.rhs(r[1:], u)
        f_lin = (np.einsum("nij,nj->ni", lin.A, r[1:]) + np.einsum("nij,nj->ni", lin.B, u) + lin.c)
        err = h * np.sum(np.linalg.norm(f - f_lin, axis=1))
        approx = h * np.sum(np.linalg.norm(f_lin, axis=1))
        return float(err / max(J + approx, 1e-300))

    def act(self, obs, info):
        spec, m, N = self.spec, self.model, self.horizon
        y_obs = np.asarray(info["observable"], float)
        if y_obs.shape != (m.n_obs_,):
            raise ValueError(f"model observes {m.n_obs_} values per sample, env's observable "
                             f"has shape {y_obs.shape}")
        if not self._hist:
            self._hist.extend([y_obs] * self._hist.maxlen)   # pad with the first sample
        else:
            self._hist.append(y_obs)
        y = m.delay_vector(np.asarray(self._hist))
        loc = m.local(y)
        r0 = loc.reduce(y)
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
        if not np.all(np.isfinite(r_ref)):
            r_ref = np.tile(r0, (N + 1, 1))
        gamma = self._targets(float(info["time"]))
        if self.input_cost == "target":
            if isinstance(m, ZerothOrderSSM):
                u_t = np.tile(m.u_s0_, (N, 1))
            else:
                u_t = np.asarray(m.coefficients(gamma)["u_s"], float)
            ok = np.all(np.isfinite(u_t), axis=1)
            self._u_target = np.clip(np.where(ok[:, None], u_t, u_s), lo, hi)
        delta, omega = self.trust_region, self.penalty
        max_iters = self.first_iters if self._first else self.iters
        self._first = False
        it = 0
        while it < max_iters and omega <= self.penalty_max:
            it += 1
            sol = self._solve_qp(loc, r0, r_ref, u_ref, gamma, delta, omega)
            if sol is None:
                self.stats["failed"] += 1
                break
            r, u, J, slack, lin = sol
            if np.max(np.abs(r[1:] - r_ref[1:])) - delta > 1e-6:   # left the trust region
                omega *= self.penalty_growth
                self.stats["rejected"] += 1
                continue
            if self._accuracy(loc, lin, r_ref, u_ref, r, u, J) > self.ratio:
                delta *= self.shrink
                self.stats["rejected"] += 1
                continue
            change = np.mean(np.linalg.norm(r[1:] - r_ref[1:], axis=1))
            r_ref, u_ref = r, u
            if change <= self.converge:
                break
        self.stats["iters"].append(it)
        self._u_prev = u_ref
        self._u_applied = np.clip(u_ref[0], lo, hi)
        return self._u_applied.copy()


# Settings per robot, measured in closed loop (benchmarks/assm_mpc_closed_loop.py).
# The trunk's and the short arm's horizons and Qz are the paper's; Ru is lowered from the
# paper's (1e-3 for the trunk, 0.8 for the short arm), which on this suite's input units
# (mN, N m) holds the inputs so far below what the targets need that the tip lags: trunk
# figure-8 ISE 46% of zero input's at the paper's Ru, 4-5% at 1e-5; short arm 99.8% at
# 0.8, 41% at 1e-3. The pendulum (no paper setting) needs the learned static map as
# feedforward (input_cost="target"): its 2D SSM moves the tip along one mode shape only.
PRESETS: dict[str, dict] = {
    "double_pendulum": dict(horizon=10, Qz=10.0, Ru=1e-2, input_cost="target"),
    "trunk": dict(horizon=2, Qz=1.0, Ru=1e-5),
    "short_arm": dict(horizon=5, Qz=10.0, Ru=1e-3),
    "long_arm": dict(horizon=5, Qz=100.0, Ru=1e-3),    # untested in closed loop
}


def pretrained_mpc(recipe: str, variant: str = "adiabatic", interpolation: str = "qpr",
                   **overrides) -> ASSMMPC:
    """An :class:`ASSMMPC` on a shipped model (``load_pretrained(recipe, variant,
    interpolation)``, e.g. ``"trunk_5d"``) with its robot's :data:`PRESETS` settings."""
    from .ssm.pretrained import load_pretrained
    model = load_pretrained(recipe, variant, interpolation)
    settings = {**PRESETS.get(model.robot_, {}), **overrides}
    return ASSMMPC(model, **settings)
