"""The convex subproblem of the MPC core (one per episode), in two backends.

Variables: the plan r_1..r_N (d each), the scaled inputs v_1..v_N in [-1, 1] (u = u_c + S v),
the trust-region slack s >= 0 and, with obstacles, one obstacle slack 0 <= sigma <=
sigma_max (0: hard constraints; a large bound: soft, penalised by omega_o sigma). The data
of a solve (dict ``q``): A, B, c (backward-Euler dynamics, (N, d, d), (N, d, n_u), (N, d)),
H, g (the weighted output map, (N, w, d), (N, w)), r0, rc (the reference plan), delta,
omega, ur (the input-cost offset), v_prev (the last applied input, scaled), x0 (a warm
start) and, with obstacles, Ao, bo, omega_o, sigma_max.
"""
from __future__ import annotations

from types import SimpleNamespace
from typing import NamedTuple

import numpy as np

# OSQP's infinity: a bound at or above it is no bound
INF = 1e30


class QPSolution(NamedTuple):
    """One solved subproblem: plan r (N + 1, d) from r0, scaled inputs v (N, n_u), the
    cost J, the trust-region slack s and the obstacle slack sigma (0 without obstacles)."""

    r: np.ndarray
    v: np.ndarray
    J: float
    slack: float
    sigma: float


def weight_root(w, n: int, what: str) -> np.ndarray:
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


class CvxpyQP:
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
        if n_o:        # linearised obstacles a^T r_k + sigma >= b, 0 <= sigma <= sigma_max
            sigma = cp.Variable(nonneg=True, name="sigma")
            P["Ao"] = cp.Parameter((N * n_o, d), name="Ao")
            P["bo"] = cp.Parameter((N, n_o), name="bo")
            P["omega_o"] = cp.Parameter(nonneg=True, name="omega_o")
            P["sigma_max"] = cp.Parameter(nonneg=True, name="sigma_max")
            for k in range(N):
                cons.append(P["Ao"][k * n_o:(k + 1) * n_o] @ r[k + 1] + sigma >= P["bo"][k])
            cons.append(sigma <= P["sigma_max"])
            cost += P["omega_o"] * sigma
            self.sigma = sigma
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
            P["sigma_max"].value = min(q["sigma_max"], INF)
        try:
            J = self.prob.solve(solver=self.solver, **self.opts)
        except cp.SolverError:
            return None
        if self.prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or self.v.value is None:
            return None
        sigma = float(self.sigma.value) if self.n_o else 0.0
        return QPSolution(self.r.value.copy(), self.v.value.copy(), float(J),
                          float(self.s.value), sigma)


STALL_SWITCH = 5     # OSQP stalls in a row after which an episode's QPs go to Clarabel alone


def _extension(solver):
    """osqp 1.x's extension object behind an ``osqp.OSQP`` (its private ``_solver``), or
    None where this osqp has no such object with the methods :class:`DirectQP` calls."""
    ext = getattr(solver, "_solver", None)
    need = ("update_data_vec", "update_data_mat", "warm_start", "solve", "info", "solution")
    return ext if all(hasattr(ext, a) for a in need) else None


class DirectQP:
    """The same subproblem assembled for OSQP directly on a fixed sparsity pattern: a solve
    is a data update (``Px``, ``Ax``, ``q``, ``l``, ``u``) and a warm-started OSQP call,
    without cvxpy's per-solve canonicalisation (a few ms).

    x = (r_1..r_N, v_1..v_N, s[, sigma]); cost 1/2 x^T P x + q^T x + const, equal to the
    cvxpy one. ``n_o`` linearised obstacle rows per step share the slack sigma.
    """

    def __init__(self, N, d, n_u, w, LrS, Ldu, opts, n_o: int = 0, solver: str = "OSQP"):
        import osqp
        opts = dict(opts)           # "tight" is this class's, not OSQP's
        # "Clarabel": every solve by the interior point (opts unused). TPWL's 28-D
        # subproblems stall OSQP at 10000 ADMM iterations (123 ms) between solves it
        # finishes to 1e-3 only, and the closed loop turned those coarse solutions into
        # ISE changes of 2.5x under a 1e-9 change of the start state (docs/mpc.md, Rounding)
        self.interior_only = solver == "Clarabel"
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
        self.P_v = 2.0 * (G.T @ G + LD.T @ LD)
        Pm = np.zeros((n, n), bool)
        for k in range(N):
            Pm[self.ir(k), self.ir(k)] = True
        Pm[nr:nr + nv, nr:nr + nv] = self.P_v != 0       # diagonal unless Ru, Rdu are not
        # rows: dynamics (N d), input box (N n_u), trust region (2 N d), s >= 0,
        # obstacles (N n_o), sigma >= 0
        no = N * n_o
        m = nr + nv + 2 * nr + 1 + (no + 1 if n_o else 0)
        Am = np.zeros((m, n), bool)
        A0 = np.zeros((m, n))
        # the entries of A that change per solve, numbered in the order of the concatenated
        # (-A_d,k for k >= 1, -B_d,k, Ao_k); -1 where A0 holds the (constant) entry
        Ai = np.full((m, n), -1)
        nA, nB = (N - 1) * d * d, N * d * n_u
        for k in range(N):
            rows = slice(k * d, (k + 1) * d)
            Am[rows, self.ir(k)] = True
            A0[rows, self.ir(k)] = np.eye(d)
            if k:
                Am[rows, self.ir(k - 1)] = True
                Ai[rows, self.ir(k - 1)] = (k - 1) * d * d + np.arange(d * d).reshape(d, d)
            Am[rows, self.iv(k)] = True
            Ai[rows, self.iv(k)] = nA + k * d * n_u + np.arange(d * n_u).reshape(d, n_u)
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
                Ai[o0 + k * n_o:o0 + (k + 1) * n_o, self.ir(k)] = (
                    nA + nB + k * n_o * d + np.arange(n_o * d).reshape(n_o, d))
            A0[o0:o0 + no, self.i_o] = 1.0              # a^T r + sigma >= b
            A0[o0 + no, self.i_o] = 1.0                 # 0 <= sigma <= sigma_max
            l0 += [np.zeros(no), [0.0]]
            u0 += [np.full(no, np.inf), [np.inf]]
        Am |= A0 != 0
        self.A0, self.m = A0, m
        self.P_idx = self._pattern(np.triu(Pm))
        self.A_idx = self._pattern(Am)
        # the same for P: (2 H_k^T H_k, k = 0..N-1) change, P_v is constant
        Pi = np.full((n, n), -1)
        P0 = np.zeros((n, n))
        P0[nr:nr + nv, nr:nr + nv] = self.P_v
        for k in range(N):
            Pi[self.ir(k), self.ir(k)] = k * d * d + np.arange(d * d).reshape(d, d)
        self.P_gather = self._gather(P0, Pi, self.P_idx)
        self.A_gather = self._gather(A0, Ai, self.A_idx)
        self.l0, self.u0 = np.concatenate(l0), np.concatenate(u0)
        self.fallbacks = 0          # solves OSQP did not finish, handed to Clarabel
        self.stalls = 0             # OSQP solves in a row that did not finish
        self.tight_solves = 0       # solves re-run to the tight tolerance (polish failed)
        self.scaled_solves = 0      # solves the unscaled OSQP did not polish, re-run scaled
        self._unscaled_stalls = 0   # solves the unscaled OSQP did not finish
        # a coarse ADMM tolerance is enough where polishing succeeds (it returns the
        # active-set solution); ``tight`` is the tolerance of a re-solve where it does not
        tight = opts.pop("tight", None)
        # "unscaled_first": OSQP without its Ruiz scaling first (redone at every data
        # update, and on the long arm's problems 175 ADMM iterations against 25 unscaled),
        # the scaled OSQP (``opts`` as given) only for a solve the unscaled one does not
        # finish or polish; a polished solution is the active-set one either way. Not with
        # obstacles: their slack's linear cost can leave the optimum degenerate (the soft
        # Pacman's inputs moved by 2e-4 mN)
        unscaled = (bool(opts.pop("unscaled_first", False)) and "scaling" not in opts
                    and not n_o)
        self.coarse = {k: opts[k] for k in ("eps_abs", "eps_rel") if k in opts}
        self.tight = tight if (tight and opts.get("polishing")) else None
        self.osqp, self.sparse, self.opts = osqp, sparse, opts
        # the solver slots: [unscaled,] scaled; each [osqp.OSQP or None, extension, opts]
        self._slots = ([[None, None, {**opts, "scaling": 0}]] if unscaled else []) + [
            [None, None, opts]]

    def _pattern(self, mask):
        """(rows, cols, indptr) of a boolean mask in CSC order."""
        cols, rows = np.nonzero(mask.T)
        indptr = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=mask.shape[1]))])
        return rows, cols, indptr

    @staticmethod
    def _gather(const, src, idx):
        """(the constant nonzeros in CSC order, the positions that change per solve, where
        in the concatenated per-solve data each comes from)."""
        s = src[idx[0], idx[1]]
        var = np.flatnonzero(s >= 0)
        return const[idx[0], idx[1]], var, s[var]

    @staticmethod
    def _fill(gather, data):
        x = gather[0].copy()
        x[gather[1]] = data[gather[2]]
        return x

    @property
    def solver(self):
        """The (last) scaled osqp.OSQP, None before the first solve that used it."""
        return self._slots[-1][0]

    @property
    def _ext(self):
        return self._slots[-1][1]

    @staticmethod
    def _run(slot):
        """One OSQP solve of a solver slot: its info and solution x (osqp.OSQP.solve's
        fields)."""
        solver, ext, _ = slot
        if ext is None:
            return solver.solve(raise_error=False)
        ext.solve()
        return SimpleNamespace(info=ext.info, x=ext.solution.x)

    def _csc(self, data, idx, shape):
        rows, _, indptr = idx
        return self.sparse.csc_matrix((data, rows, indptr), shape=shape)

    def _osqp(self, Px, qv, Ax, l, u, x0):
        """The warm-started OSQP solve of the current data: (x, objective), or None where it
        did not finish. With an unscaled slot first, the scaled one runs only where the
        unscaled solve did not finish or did not polish."""
        for k, slot in enumerate(self._slots):
            last = k == len(self._slots) - 1
            res = self._solve_slot(slot, Px, qv, Ax, l, u, x0, tight=last)
            done = res.info.status_val in (1, 2) and res.x is not None and np.all(
                np.isfinite(res.x))
            if done and (last or res.info.status_polish == 1 or not self.opts.get("polishing")):
                return res.x, res.info.obj_val
            if not last:
                self.scaled_solves += 1
                if not done:
                    # a problem ADMM does not finish unscaled (TPWL's stall OSQP at every
                    # solve): after two, the episode's solves go to the scaled OSQP alone
                    self._unscaled_stalls += 1
                    if self._unscaled_stalls >= 2:
                        self._slots = self._slots[-1:]      # (this loop goes on to it)
        return None

    def _solve_slot(self, slot, Px, qv, Ax, l, u, x0, tight):
        """Set up or update one solver slot with the data, warm-start it and solve; with
        ``tight``, a solve whose polishing failed is re-run to the tight tolerance."""
        n, nr, nv = self.n, self.N * self.d, self.N * self.n_u
        solver, ext, opts = slot
        if solver is None:
            solver = self.osqp.OSQP()
            solver.setup(self._csc(Px, self.P_idx, (n, n)), qv,
                         self._csc(Ax, self.A_idx, (self.m, n)), l, u, verbose=False, **opts)
            # the per-solve calls go to the extension object where it is the one osqp 1.x
            # has: osqp.OSQP's update() and solve() add bookkeeping (a derivative cache, a
            # results namespace) of tens of us; otherwise the public methods
            slot[0], slot[1] = solver, _extension(solver)
            ext = slot[1]
        elif ext is None:
            solver.update(q=qv, l=l, u=u, Px=Px, Ax=Ax)
        else:           # the bounds clipped to OSQP's infinity as osqp.OSQP.update clips them
            ext.update_data_vec(q=qv, l=np.maximum(l, -INF), u=np.minimum(u, INF))
            ext.update_data_mat(P_x=Px, P_i=None, A_x=Ax, A_i=None)
        if x0 is not None:
            x0 = np.concatenate([x0, np.zeros(n - nr - nv)])
            if ext is None:
                solver.warm_start(x=x0)
            else:
                ext.warm_start(x0, None)
        res = self._run(slot)
        if tight and res.info.status_val in (1, 2) and res.info.status_polish != 1 and self.tight:
            # polishing (the active-set solve that makes a coarse ADMM solution exact) did
            # not succeed: the same problem to the tight tolerance
            solver.update_settings(**self.tight)
            res = self._run(slot)
            solver.update_settings(**self.coarse)
            self.tight_solves += 1
        return res

    def _interior(self, Px, qv, Ax, l, u):
        """The same data by Clarabel (counted in ``fallbacks`` unless Clarabel is the
        solver, ``interior_only``)."""
        if not self.interior_only:
            self.fallbacks += 1
        return interior_point(self._csc(Px, self.P_idx, (self.n, self.n)), qv,
                              self._csc(Ax, self.A_idx, (self.m, self.n)), l, u)

    def solve(self, q):
        N, d, nr, nv = self.N, self.d, self.N * self.d, self.N * self.n_u
        n = self.n
        qv = np.zeros(n)
        const = float(np.sum(q["g"] ** 2) + np.sum(q["ur"] ** 2))
        H2 = 2.0 * np.swapaxes(q["H"], 1, 2)             # the cost sum_k ||H_k r_k + g_k||^2
        HH = H2 @ q["H"]
        qv[:nr] = (H2 @ q["g"][..., None]).reshape(-1)
        e = np.zeros(self.LD.shape[0])
        e[:self.n_u] = self.Ldu @ q["v_prev"]          # L (D v - e), e = (L v_0, 0, ...)
        qv[nr:nr + nv] = 2.0 * (self.G.T @ q["ur"].reshape(-1) - self.LD.T @ e)
        const += float(e @ e)
        qv[self.i_s] = q["omega"]
        A_data = [-q["A"][1:].reshape(-1), -q["B"].reshape(-1)]
        l, u = self.l0.copy(), self.u0.copy()
        beq = q["c"].copy()
        beq[0] += q["A"][0] @ q["r0"]
        l[:nr] = u[:nr] = beq.reshape(-1)
        rc = q["rc"].reshape(-1)
        t0 = self.t0
        u[t0:t0 + nr] = rc + q["delta"]
        l[t0 + nr:t0 + 2 * nr] = rc - q["delta"]
        if self.n_o:
            qv[self.i_o] = q["omega_o"]
            o0, n_o = self.o0, self.n_o
            A_data.append(q["Ao"].reshape(-1))
            l[o0:o0 + N * n_o] = q["bo"].reshape(-1)
            u[o0 + N * n_o] = min(q["sigma_max"], INF)
        # the nonzeros in CSC order (P's pattern is upper)
        Px = self._fill(self.P_gather, HH.reshape(-1))
        Ax = self._fill(self.A_gather, np.concatenate(A_data))
        if self.interior_only or self.stalls >= STALL_SWITCH:
            # Clarabel alone: the solver asked, or OSQP stalled on this episode's last
            # STALL_SWITCH solves in a row
            sol = self._interior(Px, qv, Ax, l, u)
        else:
            sol = self._osqp(Px, qv, Ax, l, u, q.get("x0"))
            self.stalls = 0 if sol is not None else self.stalls + 1
            if sol is None:
                # ADMM can stall on these problems (large dual values from the slack
                # penalties): the same data once more by Clarabel's interior point
                sol = self._interior(Px, qv, Ax, l, u)
        if sol is None:
            return None
        x, obj = sol
        r = np.vstack([q["r0"], x[:nr].reshape(N, d)])
        return QPSolution(r, x[nr:nr + nv].reshape(N, self.n_u), float(obj + const),
                          float(max(x[self.i_s], 0.0)),
                          float(max(x[self.i_o], 0.0)) if self.n_o else 0.0)


def interior_point(P, q, A, l, u):
    """min 1/2 x^T P x + q^T x s.t. l <= A x <= u (P upper triangular, CSC) by Clarabel;
    (x, objective) or None if it does not solve."""
    import clarabel
    from scipy import sparse
    finite_l, finite_u = np.abs(l) < INF, np.abs(u) < INF
    eq = finite_l & finite_u & (l == u)
    up, lo = finite_u & ~eq, finite_l & ~eq
    A = sparse.csr_matrix(A)
    G = sparse.vstack([A[eq], A[up], -A[lo]]).tocsc()
    b = np.concatenate([u[eq], u[up], -l[lo]])
    cones = [clarabel.ZeroConeT(int(eq.sum())), clarabel.NonnegativeConeT(int(up.sum() + lo.sum()))]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    sol = clarabel.DefaultSolver(sparse.csc_matrix(P), np.asarray(q, float), G, b, cones,
                                 settings).solve()
    ok = (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved)
    x = np.asarray(sol.x, float)
    if sol.status not in ok or not np.all(np.isfinite(x)):
        return None
    return x, float(sol.obj_val)
