"""Corotational linear elasticity on linear tetrahedra: numba kernels and solves.

Units: mm, kg, s; force mN (= kg mm / s^2), stress kPa (= kg / (mm s^2)), stiffness
mN/mm (= kg / s^2), energy kg mm^2 / s^2 (= 1 uJ).

Per tet e with reference shape-function gradients g_a (a = 0..3, 1/mm) and volume
V_e, the deformation gradient is F = sum_a x_a g_a^T and R is the rotation of its
polar decomposition F = R S. The element force is the corotational one,

    f_a = -V_e R sigma g_a,   sigma = 2 mu eps + lam tr(eps) I,   eps = sym(R^T F) - I,

identical to ``-R K0 (R^T x - X)`` of the reference model, and (for the exact polar
rotation) the gradient of the corotated energy
``Psi_e = V_e (mu |S - I|^2 + lam / 2 (tr S - 3)^2)``.

Two stiffness matrices are used (K = -df/dx):

* the warped stiffness ``K_w = R K0 R^T`` (blocks V [mu (g_a.g_b) I + mu h_b h_a^T
  + lam h_a h_b^T] with h_a = R g_a): positive definite once the base is clamped,
  used in the implicit Euler step and in the Rayleigh damping C = a M + b K_w, as in
  the reference (SOFA) model;
* the consistent tangent (the Hessian of the energy): K_w plus, per tet, the rank-3
  geometric term ``-V [h_a]_x (R D R^T) [h_b]_x`` with
  ``D = mu I + (lam (tr S - 3) - 2 mu) (tr S I - S)^-1`` (zero at rest), which is
  what stiffens the hanging trunk under gravity; used by the static solver and for
  the spectrum.

Rotations: a warm-started iteration (Mueller et al. 2016, quaternion update) in the
dynamics, the exact polar rotation (scaled Newton) in statics. The stored rotation
of each tet is a unit quaternion (w, x, y, z).

The dynamic system matrix is assembled straight into LAPACK's lower banded storage
(``ab[I - J, J] = A[I, J]``), DOFs node-major over the free nodes (which follow the
clamped ones), and factorised with ``dpbtrf``.
"""
from __future__ import annotations

import numba as nb
import numpy as np
from scipy import sparse
from scipy.linalg.lapack import dpbtrf, dpbtrs


def lame(E: float, nu: float) -> tuple[float, float]:
    """Lame parameters (mu, lam) [kPa = kg/(mm s^2)] from Young's modulus E [kPa]
    and the Poisson ratio nu."""
    return E / (2 * (1 + nu)), E * nu / ((1 + nu) * (1 - 2 * nu))


def reference_gradients(nodes: np.ndarray, tets: np.ndarray):
    """Shape-function gradients g (E, 4, 3) [1/mm] and volumes V (E,) [mm^3]."""
    X = nodes[tets]
    Dm = np.stack([X[:, 1] - X[:, 0], X[:, 2] - X[:, 0], X[:, 3] - X[:, 0]], axis=-1)
    vol = np.linalg.det(Dm) / 6.0
    Dinv = np.linalg.inv(Dm)                      # rows are g_1..g_3
    g = np.empty((len(tets), 4, 3))
    g[:, 1:] = Dinv
    g[:, 0] = -Dinv.sum(axis=1)
    return np.ascontiguousarray(g), vol


# ---------------------------------------------------------------------------
# small 3x3 helpers (numba)
# ---------------------------------------------------------------------------
@nb.njit(cache=True, inline="always")
def _quat_to_mat(q, R):
    w, x, y, z = q[0], q[1], q[2], q[3]
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)


@nb.njit(cache=True)
def _mat_to_quat(R, q):
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        q[0] = 0.25 * s
        q[1] = (R[2, 1] - R[1, 2]) / s
        q[2] = (R[0, 2] - R[2, 0]) / s
        q[3] = (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        q[0] = (R[2, 1] - R[1, 2]) / s
        q[1] = 0.25 * s
        q[2] = (R[0, 1] + R[1, 0]) / s
        q[3] = (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        q[0] = (R[0, 2] - R[2, 0]) / s
        q[1] = (R[0, 1] + R[1, 0]) / s
        q[2] = 0.25 * s
        q[3] = (R[1, 2] + R[2, 1]) / s
    else:
        s = np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        q[0] = (R[1, 0] - R[0, 1]) / s
        q[1] = (R[0, 2] + R[2, 0]) / s
        q[2] = (R[1, 2] + R[2, 1]) / s
        q[3] = 0.25 * s
    n = np.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    for i in range(4):
        q[i] /= n


@nb.njit(cache=True)
def _mueller(F, q, R, iters):
    """Warm-started rotation of F (Mueller, Bender, Chentanez, Macklin 2016):
    ``iters`` quaternion updates q <- exp(omega) q, omega = sum r_i x f_i /
    |sum r_i . f_i|, r_i and f_i the columns of R(q) and F. Leaves R = R(q)."""
    for _ in range(iters):
        _quat_to_mat(q, R)
        ox = 0.0
        oy = 0.0
        oz = 0.0
        dot = 0.0
        for i in range(3):
            rx, ry, rz = R[0, i], R[1, i], R[2, i]
            fx, fy, fz = F[0, i], F[1, i], F[2, i]
            ox += ry * fz - rz * fy
            oy += rz * fx - rx * fz
            oz += rx * fy - ry * fx
            dot += rx * fx + ry * fy + rz * fz
        d = abs(dot) + 1e-9
        ox /= d
        oy /= d
        oz /= d
        ang = np.sqrt(ox * ox + oy * oy + oz * oz)
        if ang < 1e-15:
            break
        s = np.sin(0.5 * ang) / ang
        cw, cx, cy, cz = np.cos(0.5 * ang), ox * s, oy * s, oz * s
        w, x, y, z = q[0], q[1], q[2], q[3]
        q[0] = cw * w - cx * x - cy * y - cz * z
        q[1] = cw * x + cx * w + cy * z - cz * y
        q[2] = cw * y - cx * z + cy * w + cz * x
        q[3] = cw * z + cx * y - cy * x + cz * w
        n = np.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
        for i in range(4):
            q[i] /= n
    _quat_to_mat(q, R)


@nb.njit(cache=True)
def _polar_exact(F, q, R):
    """Exact polar rotation of F by the scaled Newton iteration
    R <- (gamma R + R^-T / gamma) / 2; stores it in R and q. Returns False when
    det F <= 0 (no proper rotation)."""
    det = (F[0, 0] * (F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1])
           - F[0, 1] * (F[1, 0] * F[2, 2] - F[1, 2] * F[2, 0])
           + F[0, 2] * (F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]))
    if not det > 0:
        return False
    X = F.copy()
    Y = np.empty((3, 3))
    for it in range(60):
        Xi = np.linalg.inv(X)
        nx = np.sqrt(np.sum(X * X))
        ni = np.sqrt(np.sum(Xi * Xi))
        gam = np.sqrt(ni / nx)
        delta = 0.0
        for i in range(3):
            for j in range(3):
                Y[i, j] = 0.5 * (gam * X[i, j] + Xi[j, i] / gam)
                delta += (Y[i, j] - X[i, j]) ** 2
        X[:, :] = Y
        if delta < 1e-30:
            break
    _mat_to_quat(X, q)
    _quat_to_mat(q, R)
    return True


# ---------------------------------------------------------------------------
# the element pass of the dynamic step
# ---------------------------------------------------------------------------
@nb.njit(cache=True)
def element_pass(x, v, tets, g, vol, mu, lam, quats, iters, n_fixed, kscale, ab,
                 f, kv):
    """Per-tet rotations, elastic forces, and the warped stiffness K_w.

    Args:
        x, v: (N, 3) positions [mm] and velocities [mm/s].
        tets, g, vol: connectivity, reference gradients, volumes.
        mu, lam: Lame parameters [kg/(mm s^2)].
        quats: (E, 4) rotation cache, updated in place (warm start).
        iters: Mueller iterations per tet (<= 0: exact polar decomposition).
        n_fixed: number of clamped nodes (they come first).
        kscale: factor on K_w written into ``ab`` (h (h + b) for the step).
        ab: (kd + 1, n_free_dofs) lower banded storage, ADDED to; None-like size 0
            skips assembly.
        f: (N, 3) elastic force [mN], overwritten.
        kv: (N, 3) K_w v [mN/s], overwritten.

    Returns the smallest volume ratio det F over the tets (<= 0: inverted).
    """
    ne = tets.shape[0]
    f[:, :] = 0.0
    kv[:, :] = 0.0
    F = np.empty((3, 3))
    R = np.empty((3, 3))
    P = np.empty((3, 3))
    h = np.empty((4, 3))
    Kab = np.empty((3, 3))
    assemble = ab.shape[1] > 0
    jmin = np.inf
    for e in range(ne):
        for i in range(3):
            for j in range(3):
                s = 0.0
                for a in range(4):
                    s += x[tets[e, a], i] * g[e, a, j]
                F[i, j] = s
        det = (F[0, 0] * (F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1])
               - F[0, 1] * (F[1, 0] * F[2, 2] - F[1, 2] * F[2, 0])
               + F[0, 2] * (F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]))
        if det < jmin:
            jmin = det
        q = quats[e]
        if iters > 0:
            _mueller(F, q, R, iters)
        else:
            if not _polar_exact(F, q, R):
                _mueller(F, q, R, 20)
        # eps = sym(R^T F) - I ; sigma ; P = R sigma
        tr = 0.0
        for i in range(3):
            for j in range(3):
                sij = 0.0
                sji = 0.0
                for k in range(3):
                    sij += R[k, i] * F[k, j]
                    sji += R[k, j] * F[k, i]
                P[i, j] = 0.5 * (sij + sji)
            P[i, i] -= 1.0
            tr += P[i, i]
        for i in range(3):
            for j in range(3):
                P[i, j] *= 2 * mu
            P[i, i] += lam * tr
        # P <- R sigma (use Kab as temp)
        for i in range(3):
            for j in range(3):
                s = 0.0
                for k in range(3):
                    s += R[i, k] * P[k, j]
                Kab[i, j] = s
        V = vol[e]
        for a in range(4):
            na = tets[e, a]
            for i in range(3):
                s = 0.0
                for j in range(3):
                    s += Kab[i, j] * g[e, a, j]
                f[na, i] -= V * s
            for i in range(3):
                h[a, i] = R[i, 0] * g[e, a, 0] + R[i, 1] * g[e, a, 1] + R[i, 2] * g[e, a, 2]
        # warped stiffness blocks
        for a in range(4):
            na = tets[e, a]
            for b in range(a, 4):
                nb_ = tets[e, b]
                gg = g[e, a, 0] * g[e, b, 0] + g[e, a, 1] * g[e, b, 1] + g[e, a, 2] * g[e, b, 2]
                for i in range(3):
                    for k in range(3):
                        Kab[i, k] = V * (mu * h[b, i] * h[a, k] + lam * h[a, i] * h[b, k])
                    Kab[i, i] += V * mu * gg
                # K v (both (a, b) and (b, a) when a != b)
                for i in range(3):
                    s = 0.0
                    for k in range(3):
                        s += Kab[i, k] * v[nb_, k]
                    kv[na, i] += s
                if b != a:
                    for k in range(3):
                        s = 0.0
                        for i in range(3):
                            s += Kab[i, k] * v[na, i]
                        kv[nb_, k] += s
                if assemble and na >= n_fixed and nb_ >= n_fixed:
                    fa = 3 * (na - n_fixed)
                    fb = 3 * (nb_ - n_fixed)
                    for i in range(3):
                        for k in range(3):
                            I = fa + i
                            J = fb + k
                            if I >= J:
                                ab[I - J, J] += kscale * Kab[i, k]
                            elif a != b:     # transpose block lands in the lower part
                                ab[J - I, I] += kscale * Kab[i, k]
    return jmin


@nb.njit(cache=True)
def tangent_blocks(x, tets, g, vol, mu, lam, quats, consistent, out):
    """Element stiffness blocks (E, 12, 12) [mN/mm] at positions x [mm] with the
    rotations in ``quats`` (call :func:`element_pass` first to set them):
    K_w, plus the geometric (consistent) term when ``consistent``."""
    ne = tets.shape[0]
    F = np.empty((3, 3))
    R = np.empty((3, 3))
    S = np.empty((3, 3))
    M = np.empty((3, 3))
    Dt = np.empty((3, 3))
    h = np.empty((4, 3))
    for e in range(ne):
        _quat_to_mat(quats[e], R)
        V = vol[e]
        for a in range(4):
            for i in range(3):
                h[a, i] = R[i, 0] * g[e, a, 0] + R[i, 1] * g[e, a, 1] + R[i, 2] * g[e, a, 2]
        if consistent:
            for i in range(3):
                for j in range(3):
                    s = 0.0
                    for a in range(4):
                        s += x[tets[e, a], i] * g[e, a, j]
                    F[i, j] = s
            trs = 0.0
            for i in range(3):
                for j in range(3):
                    s1 = 0.0
                    s2 = 0.0
                    for k in range(3):
                        s1 += R[k, i] * F[k, j]
                        s2 += R[k, j] * F[k, i]
                    S[i, j] = 0.5 * (s1 + s2)
                trs += S[i, i]
            for i in range(3):
                for j in range(3):
                    M[i, j] = -S[i, j]
                M[i, i] += trs
            Mi = np.linalg.inv(M)
            c = lam * (trs - 3.0) - 2 * mu
            for i in range(3):
                for j in range(3):
                    M[i, j] = c * Mi[i, j]
                M[i, i] += mu
            # Dt = R D R^T
            for i in range(3):
                for j in range(3):
                    s = 0.0
                    for k in range(3):
                        for l in range(3):
                            s += R[i, k] * M[k, l] * R[j, l]
                    Dt[i, j] = s
        for a in range(4):
            for b in range(4):
                gg = g[e, a, 0] * g[e, b, 0] + g[e, a, 1] * g[e, b, 1] + g[e, a, 2] * g[e, b, 2]
                for i in range(3):
                    for k in range(3):
                        out[e, 3 * a + i, 3 * b + k] = V * (mu * h[b, i] * h[a, k]
                                                            + lam * h[a, i] * h[b, k])
                    out[e, 3 * a + i, 3 * b + i] += V * mu * gg
                if consistent:
                    # -V [h_a]x Dt [h_b]x
                    ha = h[a]
                    hb = h[b]
                    Ca = np.array([[0.0, -ha[2], ha[1]], [ha[2], 0.0, -ha[0]],
                                   [-ha[1], ha[0], 0.0]])
                    Cb = np.array([[0.0, -hb[2], hb[1]], [hb[2], 0.0, -hb[0]],
                                   [-hb[1], hb[0], 0.0]])
                    T = Ca @ Dt @ Cb
                    for i in range(3):
                        for k in range(3):
                            out[e, 3 * a + i, 3 * b + k] -= V * T[i, k]
    return out


@nb.njit(cache=True)
def elastic_energy(x, tets, g, vol, mu, lam, quats):
    """Corotated elastic energy sum_e V_e (mu |S - I|^2 + lam/2 (tr S - 3)^2)
    [kg mm^2/s^2 = uJ] with S = sym(R^T F) for the rotations in ``quats``."""
    F = np.empty((3, 3))
    R = np.empty((3, 3))
    en = 0.0
    for e in range(tets.shape[0]):
        for i in range(3):
            for j in range(3):
                s = 0.0
                for a in range(4):
                    s += x[tets[e, a], i] * g[e, a, j]
                F[i, j] = s
        _quat_to_mat(quats[e], R)
        tr = 0.0
        nrm = 0.0
        for i in range(3):
            for j in range(3):
                s1 = 0.0
                s2 = 0.0
                for k in range(3):
                    s1 += R[k, i] * F[k, j]
                    s2 += R[k, j] * F[k, i]
                eij = 0.5 * (s1 + s2) - (1.0 if i == j else 0.0)
                nrm += eij * eij
                if i == j:
                    tr += eij
        en += vol[e] * (mu * nrm + 0.5 * lam * tr * tr)
    return en


# ---------------------------------------------------------------------------
# solves
# ---------------------------------------------------------------------------
def banded_solve(ab: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve A y = rhs for the SPD matrix in lower banded storage ``ab``
    (destroyed: overwritten by its Cholesky factor). Raises LinAlgError when A is
    not positive definite."""
    c, info = dpbtrf(ab, lower=1, overwrite_ab=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"banded Cholesky failed (info={info})")
    y, info = dpbtrs(c, rhs, lower=1, overwrite_b=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"banded solve failed (info={info})")
    return y


class SparsePattern:
    """Scatter of element blocks (E, 12, 12) into a sparse matrix over free DOFs."""

    def __init__(self, tets: np.ndarray, n_fixed: int, n_nodes: int):
        dof = (3 * (tets[:, :, None] - n_fixed) + np.arange(3)).reshape(len(tets), 12)
        dof[np.repeat(tets < n_fixed, 3, axis=1)] = -1
        rows = np.repeat(dof[:, :, None], 12, axis=2)
        cols = np.repeat(dof[:, None, :], 12, axis=1)
        self.mask = ((rows >= 0) & (cols >= 0)).ravel()
        self.rows = rows.ravel()[self.mask]
        self.cols = cols.ravel()[self.mask]
        self.n = 3 * (n_nodes - n_fixed)

    def assemble(self, blocks: np.ndarray) -> sparse.csr_matrix:
        data = blocks.reshape(-1)[self.mask]
        return sparse.csr_matrix((data, (self.rows, self.cols)), shape=(self.n, self.n))
