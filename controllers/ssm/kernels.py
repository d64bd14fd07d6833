"""numba kernels of one frozen (unbatched) :class:`~.local.LocalSSM` (its vector field, an RK4
step, its linearisation) and of the aSSM's static input, for the MPC's per-step calls on
arrays of a few entries, where numpy's per-call overhead is most of the work. The same
equations as the numpy methods of :class:`~.local.LocalSSM`, which remain the reference for
batched models (tests/test_ssm.py compares the two):

    dr/dt = R phi_r(r) + B (u - u_s),   z = C (y_s + W phi_w(r)) = Cy + CW phi_w(r),

phi evaluated by the tables of :class:`~.features._Evaluator` (``first``: degree-1 monomials
(index, variable); ``steps``: each higher monomial (index, parent, variable), parents first).
"""
from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def phi(r, first, steps, m):
    """The monomials phi(r) (m,) of r (d,)."""
    out = np.empty(m)
    for i in range(first.shape[0]):
        out[first[i, 0]] = r[first[i, 1]]
    for i in range(steps.shape[0]):
        out[steps[i, 0]] = out[steps[i, 1]] * r[steps[i, 2]]
    return out


@nb.njit(cache=True)
def dphi(r, first, steps, jidx, jcoef):
    """d phi / d r (m, d): E_mj phi(E_m - e_j), read from phi_ext = [1, phi]."""
    m, d = jidx.shape
    ext = np.empty(m + 1)
    ext[0] = 1.0
    ext[1:] = phi(r, first, steps, m)
    J = np.empty((m, d))
    for i in range(m):
        for j in range(d):
            J[i, j] = jcoef[i, j] * ext[jidx[i, j]]
    return J


@nb.njit(cache=True)
def rhs(R, B, u_s, first, steps, r, u):
    """dr/dt = R phi_r(r) + B (u - u_s) for one r (d,), u (n_u,)."""
    return R @ phi(r, first, steps, R.shape[1]) + B @ (u - u_s)


@nb.njit(cache=True)
def rhs_batch(R, B, u_s, first, steps, r, u):
    """:func:`rhs` at each row of r (N, d), u (N, n_u)."""
    out = np.empty_like(r)
    for n in range(r.shape[0]):
        out[n] = rhs(R, B, u_s, first, steps, r[n], u[n])
    return out


@nb.njit(cache=True)
def rk4_step(R, B, u_s, first, steps, r, u, h):
    """One classical RK4 step of length h with u held (as :func:`.features.rk4`)."""
    k1 = rhs(R, B, u_s, first, steps, r, u)
    k2 = rhs(R, B, u_s, first, steps, r + 0.5 * h * k1, u)
    k3 = rhs(R, B, u_s, first, steps, r + 0.5 * h * k2, u)
    k4 = rhs(R, B, u_s, first, steps, r + h * k3, u)
    return r + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


@nb.njit(cache=True)
def linearise(R, B, u_s, ev_r, CW, Cy, ev_w, r_ref, u_ref):
    """(A, c, H, g) of dr/dt ~ A r + B u + c, z ~ H r + g at each (r_k, u_k) (N, d), (N, n_u):
    A = R Dphi_r(r_k), c = f(r_k, u_k) - A r_k - B u_k, H = CW Dphi_w(r_k),
    g = z(r_k) - H r_k. ``ev_r``, ``ev_w``: (first, steps, jidx, jcoef) of phi_r, phi_w."""
    N, d = r_ref.shape
    A = np.empty((N, d, d))
    c = np.empty((N, d))
    H = np.empty((N, CW.shape[0], d))
    g = np.empty((N, CW.shape[0]))
    for n in range(N):
        r, u = r_ref[n], u_ref[n]
        A[n] = R @ dphi(r, ev_r[0], ev_r[1], ev_r[2], ev_r[3])
        f = rhs(R, B, u_s, ev_r[0], ev_r[1], r, u)
        c[n] = f - A[n] @ r - B @ u
        H[n] = CW @ dphi(r, ev_w[0], ev_w[1], ev_w[2], ev_w[3])
        g[n] = Cy + CW @ phi(r, ev_w[0], ev_w[1], CW.shape[1]) - H[n] @ r
    return A, c, H, g


@nb.njit(cache=True)
def taylor_static_input(V, y, A, f0, B, a, y_s):
    """The aSSM's static input u_s = B^+ f per query k (NaN where B or f is not finite), f the
    interpolated forcing sum_i a_ki (f0_i - A_i V_i^T (y_s,k - y_i)) of the nodes i
    (:meth:`.models.SSMModel.coefficients`): V (n, p, d), y (n, p), A (n, d, d), f0 (n, d),
    B (K, d, n_u), weights a (K, n), y_s (K, p)."""
    n, p, d = V.shape
    u = np.full((a.shape[0], B.shape[2]), np.nan)
    dr = np.empty(d)
    for k in range(a.shape[0]):
        f = np.zeros(d)
        for i in range(n):          # (scalar loops: numba's @ on these sizes costs more)
            dr[:] = 0.0
            for j in range(p):
                dy = y_s[k, j] - y[i, j]
                for e in range(d):
                    dr[e] += V[i, j, e] * dy                  # V_i^T (y_s,k - y_i)
            for e in range(d):
                fi = f0[i, e]
                for c in range(d):
                    fi -= A[i, e, c] * dr[c]
                f[e] += a[k, i] * fi
        if np.all(np.isfinite(B[k])) and np.all(np.isfinite(f)):
            u[k] = np.linalg.pinv(np.ascontiguousarray(B[k])) @ f
    return u
