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

Rotations: a warm-started iteration (Mueller et al. 2016, quaternion update; two
iterations per step) in the dynamics, the exact polar rotation (the same update run
to convergence, R^T F symmetric to round-off) in statics. The stored rotation
of each tet is a unit quaternion (w, x, y, z).

Volumetric locking: with nu = 0.45 one incompressibility constraint per tet over-
constrains the structured mesh (a notch-free cylinder is 2x too stiff in bending at
the default resolution). :func:`prism_pass` replaces the per-tet volumetric term by
one averaged over each prism of three tets, theta_p = sum_e V_e tr(eps_e) / V_p
(energy lam / 2 V_p theta_p^2); the kernels then run with lam = 0 per tet.

The dynamic system matrix is assembled straight into LAPACK's lower banded storage
(``ab[I - J, J] = A[I, J]``), DOFs node-major over the free nodes (which follow the
clamped ones), and factorised on its envelope (:func:`banded_solve`; LAPACK's ``dpbtrf``
on the whole band until issue 29).
"""
from __future__ import annotations

import numba as nb
import numpy as np
from scipy import sparse

from ..linalg3 import cofactor3 as _cofactor
from ..linalg3 import cross_mat as _cross_mat
from ..linalg3 import quat_to_mat as _quat_to_mat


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
    """Exact polar rotation of F: Mueller updates from the warm start q until the
    update angle is below 1e-14 (then R^T F is symmetric to round-off). Stores it
    in R and q. Returns False when det F <= 0 (no proper rotation)."""
    det = (F[0, 0] * (F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1])
           - F[0, 1] * (F[1, 0] * F[2, 2] - F[1, 2] * F[2, 0])
           + F[0, 2] * (F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]))
    if not det > 0:
        return False
    for it in range(200):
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
        d = abs(dot) + 1e-300
        ang = np.sqrt(ox * ox + oy * oy + oz * oz) / d
        if ang < 1e-14:
            break
        _mueller(F, q, R, 1)
    _quat_to_mat(q, R)
    return True


# ---------------------------------------------------------------------------
# the element pass of the dynamic step
# ---------------------------------------------------------------------------
@nb.njit(cache=True, fastmath=True)
def element_pass(x, v, tets, g, vol, mu, lam, quats, iters, kscale, ab, ld, n_fixed,
                 f, kv, with_kv, trace, hvec):
    """Per-tet rotations, elastic forces, and the warped stiffness K_w.

    The dynamic step's case (``iters`` > 0, no K_w v) runs :func:`_element_pass_step`,
    the same arithmetic on scalars (the same results to rounding); the others
    :func:`_element_pass_general`, whose docstring has the arguments and the result.
    """
    if iters > 0 and not with_kv:
        return _element_pass_step(x, tets, g, vol, mu, lam, quats, iters, kscale, ab, ld,
                                  n_fixed, f, kv, trace, hvec)
    return _element_pass_general(x, v, tets, g, vol, mu, lam, quats, iters, kscale, ab, ld,
                                 n_fixed, f, kv, with_kv, trace, hvec)


@nb.njit(cache=True, fastmath=True)
def _element_pass_general(x, v, tets, g, vol, mu, lam, quats, iters, kscale, ab, ld, n_fixed,
                          f, kv, with_kv, trace, hvec):
    """Per-tet rotations, elastic forces, and the warped stiffness K_w.

    Args:
        x, v: (N, 3) positions [mm] and velocities [mm/s].
        tets, g, vol: connectivity, reference gradients, volumes.
        mu, lam: Lame parameters [kPa].
        quats: (E, 4) rotation cache, updated in place (warm start).
        iters: Mueller iterations per tet (0: exact polar decomposition; < 0: use
            the rotations in ``quats`` as they are).
        kscale: factor on K_w added into ``ab`` (h (h + b) for the step).
        ab: flat (Fortran order) lower band storage (kd + 1, n_free), ADDED to;
            size 0 skips the assembly.
        ld: kd + 1, the leading dimension of the band storage.
        n_fixed: the number of clamped nodes (they come first).
        f: (N, 3) elastic force [mN], overwritten.
        kv: (N, 3) K_w v [mN/s], overwritten (computed when ``with_kv``).
        trace: (E,) tr(R^T F) - 3 of each tet, overwritten (for :func:`prism_pass`).
        hvec: (E, 4, 3) R g_a of each tet [1/mm], overwritten (for :func:`prism_pass`).

    Returns the smallest det F over the tets (<= 0: an inverted element).
    """
    ne = tets.shape[0]
    f[:, :] = 0.0
    kv[:, :] = 0.0
    F = np.empty((3, 3))
    R = np.empty((3, 3))
    P = np.empty((3, 3))
    T = np.empty((3, 3))
    h = np.empty((4, 3))
    assemble = ab.shape[0] > 0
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
        elif iters < 0:
            _quat_to_mat(q, R)
        elif not _polar_exact(F, q, R):
            _mueller(F, q, R, 20)
        # sigma = 2 mu eps + lam tr(eps) I with eps = sym(R^T F) - I
        for i in range(3):
            for j in range(3):
                s = 0.0
                for k in range(3):
                    s += R[k, i] * F[k, j]
                T[i, j] = s
        tr = T[0, 0] + T[1, 1] + T[2, 2] - 3.0
        trace[e] = tr
        for i in range(3):
            for j in range(3):
                P[i, j] = mu * (T[i, j] + T[j, i])
            P[i, i] += lam * tr - 2 * mu
        # T <- R sigma
        for i in range(3):
            for j in range(3):
                T[i, j] = R[i, 0] * P[0, j] + R[i, 1] * P[1, j] + R[i, 2] * P[2, j]
        V = vol[e]
        for a in range(4):
            na = tets[e, a]
            for i in range(3):
                f[na, i] -= V * (T[i, 0] * g[e, a, 0] + T[i, 1] * g[e, a, 1]
                                 + T[i, 2] * g[e, a, 2])
        for a in range(4):
            for i in range(3):
                h[a, i] = R[i, 0] * g[e, a, 0] + R[i, 1] * g[e, a, 1] + R[i, 2] * g[e, a, 2]
                hvec[e, a, i] = h[a, i]
        if not (assemble or with_kv):
            continue
        # K_w v, matrix-free: kv_a = V [mu Gv g_a + mu W^T h_a + lam tr(W) h_a] with
        # Gv = sum_b v_b g_b^T and W = sum_b v_b h_b^T
        if with_kv:
            for i in range(3):
                for j in range(3):
                    s1 = 0.0
                    s2 = 0.0
                    for b in range(4):
                        vb = v[tets[e, b], i]
                        s1 += vb * g[e, b, j]
                        s2 += vb * h[b, j]
                    P[i, j] = s1          # Gv
                    T[i, j] = s2          # W
            trw = T[0, 0] + T[1, 1] + T[2, 2]
            for a in range(4):
                na = tets[e, a]
                for i in range(3):
                    kv[na, i] += V * (mu * (P[i, 0] * g[e, a, 0] + P[i, 1] * g[e, a, 1]
                                            + P[i, 2] * g[e, a, 2])
                                      + mu * (T[0, i] * h[a, 0] + T[1, i] * h[a, 1]
                                              + T[2, i] * h[a, 2])
                                      + lam * trw * h[a, i])
        if not assemble:
            continue
        # warped stiffness blocks K_ab = V [mu (g_a.g_b) I + mu h_b h_a^T + lam h_a h_b^T]
        # scattered straight into the lower band (ab[J * ld + I - J], I >= J)
        Vs = kscale * V
        for a in range(4):
            na = tets[e, a]
            if na < n_fixed:
                continue
            fa = 3 * (na - n_fixed)
            for b in range(a, 4):
                nb_ = tets[e, b]
                if nb_ < n_fixed:
                    continue
                fb = 3 * (nb_ - n_fixed)
                gg = Vs * mu * (g[e, a, 0] * g[e, b, 0] + g[e, a, 1] * g[e, b, 1]
                                + g[e, a, 2] * g[e, b, 2])
                if b == a:               # diagonal block: its lower triangle
                    for k in range(3):
                        for i in range(k, 3):
                            val = Vs * (mu * h[a, i] * h[a, k] + lam * h[a, i] * h[a, k])
                            if i == k:
                                val += gg
                            ab[(fa + k) * ld + i - k] += val
                elif fa > fb:            # block (a, b) lies below the diagonal
                    for k in range(3):
                        base = (fb + k) * ld + fa - fb - k
                        for i in range(3):
                            val = Vs * (mu * h[b, i] * h[a, k] + lam * h[a, i] * h[b, k])
                            if i == k:
                                val += gg
                            ab[base + i] += val
                else:                    # store its transpose, block (b, a)
                    for i in range(3):
                        base = (fa + i) * ld + fb - fa - i
                        for k in range(3):
                            val = Vs * (mu * h[b, i] * h[a, k] + lam * h[a, i] * h[b, k])
                            if i == k:
                                val += gg
                            ab[base + k] += val
    return jmin


@nb.njit(cache=True, inline="always")
def _half_angle(ang):
    """(cos(ang / 2), sin(ang / 2) / ang): the Taylor series to within rounding below
    ang / 2 = 0.03 (the warm-started updates of the step, where the terms left out are below
    1e-22), else by libm."""
    hf = 0.5 * ang
    if hf < 0.03:
        z = hf * hf
        c = 1.0 - z / 2.0 * (1.0 - z / 12.0 * (1.0 - z / 30.0 * (1.0 - z / 56.0 * (1.0 - z / 90.0))))
        s = 0.5 * (1.0 - z / 6.0 * (1.0 - z / 20.0 * (1.0 - z / 42.0 * (1.0 - z / 72.0
                                                                      * (1.0 - z / 110.0)))))
        return c, s
    return np.cos(hf), np.sin(hf) / ang


@nb.njit(cache=True, inline="always")
def _add_offdiagonal_block(ab, ld, fa, fb, K00, K01, K02, K10, K11, K12, K20, K21, K22):
    """Add the 3x3 block K (rows fa + i, columns fb + k; fa != fb) of a symmetric matrix to
    its lower band storage ``ab`` (flat, column-major, ``ld`` rows): K itself where it lies
    below the diagonal (fa > fb, column fb + k), else its transpose (column fa + i, rows
    fb + k). The element and prism passes' one scatter of an off-diagonal node pair."""
    if fa > fb:          # K itself: entry (i, k) at row fa + i of column fb + k
        base, si, sk = fb * ld + fa - fb, 1, ld - 1
    else:                # its transpose: row fb + k of column fa + i
        base, si, sk = fa * ld + fb - fa, ld - 1, 1
    ab[base] += K00
    ab[base + sk] += K01
    ab[base + 2 * sk] += K02
    ab[base + si] += K10
    ab[base + si + sk] += K11
    ab[base + si + 2 * sk] += K12
    ab[base + 2 * si] += K20
    ab[base + 2 * si + sk] += K21
    ab[base + 2 * si + 2 * sk] += K22


@nb.njit(cache=True, fastmath=True)
def _element_pass_step(x, tets, g, vol, mu, lam, quats, iters, kscale, ab, ld, n_fixed,
                       f, kv, trace, hvec):
    """:func:`_element_pass_general` for ``iters`` > 0 without K_w v, on scalars: F, R, the
    stress and R g_a live in registers, the Mueller updates take their half-angle sine and
    cosine from :func:`_half_angle`."""
    ne = tets.shape[0]
    f[:, :] = 0.0
    kv[:, :] = 0.0
    h = np.empty((4, 3))
    gl = np.empty((4, 3))
    nds = np.empty(4, dtype=np.int64)
    assemble = ab.shape[0] > 0
    jmin = np.inf
    for e in range(ne):
        F00 = F01 = F02 = F10 = F11 = F12 = F20 = F21 = F22 = 0.0
        for a in range(4):
            na = tets[e, a]
            nds[a] = na
            ga0, ga1, ga2 = g[e, a, 0], g[e, a, 1], g[e, a, 2]
            gl[a, 0], gl[a, 1], gl[a, 2] = ga0, ga1, ga2
            p0, p1, p2 = x[na, 0], x[na, 1], x[na, 2]
            F00 += p0 * ga0
            F01 += p0 * ga1
            F02 += p0 * ga2
            F10 += p1 * ga0
            F11 += p1 * ga1
            F12 += p1 * ga2
            F20 += p2 * ga0
            F21 += p2 * ga1
            F22 += p2 * ga2
        det = (F00 * (F11 * F22 - F12 * F21) - F01 * (F10 * F22 - F12 * F20)
               + F02 * (F10 * F21 - F11 * F20))
        if det < jmin:
            jmin = det
        qw, qx, qy, qz = quats[e, 0], quats[e, 1], quats[e, 2], quats[e, 3]
        for _ in range(iters):
            R00 = 1 - 2 * (qy * qy + qz * qz)
            R01 = 2 * (qx * qy - qw * qz)
            R02 = 2 * (qx * qz + qw * qy)
            R10 = 2 * (qx * qy + qw * qz)
            R11 = 1 - 2 * (qx * qx + qz * qz)
            R12 = 2 * (qy * qz - qw * qx)
            R20 = 2 * (qx * qz - qw * qy)
            R21 = 2 * (qy * qz + qw * qx)
            R22 = 1 - 2 * (qx * qx + qy * qy)
            ox = (R10 * F20 - R20 * F10) + (R11 * F21 - R21 * F11) + (R12 * F22 - R22 * F12)
            oy = (R20 * F00 - R00 * F20) + (R21 * F01 - R01 * F21) + (R22 * F02 - R02 * F22)
            oz = (R00 * F10 - R10 * F00) + (R01 * F11 - R11 * F01) + (R02 * F12 - R12 * F02)
            dot = ((R00 * F00 + R10 * F10 + R20 * F20) + (R01 * F01 + R11 * F11 + R21 * F21)
                   + (R02 * F02 + R12 * F12 + R22 * F22))
            d = abs(dot) + 1e-9
            ox /= d
            oy /= d
            oz /= d
            ang = np.sqrt(ox * ox + oy * oy + oz * oz)
            if ang < 1e-15:
                break
            cw, s = _half_angle(ang)
            cx, cy, cz = ox * s, oy * s, oz * s
            w_ = cw * qw - cx * qx - cy * qy - cz * qz
            x_ = cw * qx + cx * qw + cy * qz - cz * qy
            y_ = cw * qy - cx * qz + cy * qw + cz * qx
            z_ = cw * qz + cx * qy - cy * qx + cz * qw
            nq = np.sqrt(w_ * w_ + x_ * x_ + y_ * y_ + z_ * z_)
            qw, qx, qy, qz = w_ / nq, x_ / nq, y_ / nq, z_ / nq
        quats[e, 0], quats[e, 1], quats[e, 2], quats[e, 3] = qw, qx, qy, qz
        R00 = 1 - 2 * (qy * qy + qz * qz)
        R01 = 2 * (qx * qy - qw * qz)
        R02 = 2 * (qx * qz + qw * qy)
        R10 = 2 * (qx * qy + qw * qz)
        R11 = 1 - 2 * (qx * qx + qz * qz)
        R12 = 2 * (qy * qz - qw * qx)
        R20 = 2 * (qx * qz - qw * qy)
        R21 = 2 * (qy * qz + qw * qx)
        R22 = 1 - 2 * (qx * qx + qy * qy)
        # T = R^T F; sigma = mu (T + T^T) + (lam tr - 2 mu) I, tr = tr T - 3
        T00 = R00 * F00 + R10 * F10 + R20 * F20
        T01 = R00 * F01 + R10 * F11 + R20 * F21
        T02 = R00 * F02 + R10 * F12 + R20 * F22
        T10 = R01 * F00 + R11 * F10 + R21 * F20
        T11 = R01 * F01 + R11 * F11 + R21 * F21
        T12 = R01 * F02 + R11 * F12 + R21 * F22
        T20 = R02 * F00 + R12 * F10 + R22 * F20
        T21 = R02 * F01 + R12 * F11 + R22 * F21
        T22 = R02 * F02 + R12 * F12 + R22 * F22
        tr = T00 + T11 + T22 - 3.0
        trace[e] = tr
        dg = lam * tr - 2 * mu
        S00 = 2 * mu * T00 + dg
        S11 = 2 * mu * T11 + dg
        S22 = 2 * mu * T22 + dg
        S01 = mu * (T01 + T10)
        S02 = mu * (T02 + T20)
        S12 = mu * (T12 + T21)
        # M = V R sigma
        V = vol[e]
        M00 = V * (R00 * S00 + R01 * S01 + R02 * S02)
        M01 = V * (R00 * S01 + R01 * S11 + R02 * S12)
        M02 = V * (R00 * S02 + R01 * S12 + R02 * S22)
        M10 = V * (R10 * S00 + R11 * S01 + R12 * S02)
        M11 = V * (R10 * S01 + R11 * S11 + R12 * S12)
        M12 = V * (R10 * S02 + R11 * S12 + R12 * S22)
        M20 = V * (R20 * S00 + R21 * S01 + R22 * S02)
        M21 = V * (R20 * S01 + R21 * S11 + R22 * S12)
        M22 = V * (R20 * S02 + R21 * S12 + R22 * S22)
        for a in range(4):
            na = nds[a]
            ga0, ga1, ga2 = gl[a, 0], gl[a, 1], gl[a, 2]
            f[na, 0] -= M00 * ga0 + M01 * ga1 + M02 * ga2
            f[na, 1] -= M10 * ga0 + M11 * ga1 + M12 * ga2
            f[na, 2] -= M20 * ga0 + M21 * ga1 + M22 * ga2
            h0 = R00 * ga0 + R01 * ga1 + R02 * ga2
            h1 = R10 * ga0 + R11 * ga1 + R12 * ga2
            h2 = R20 * ga0 + R21 * ga1 + R22 * ga2
            h[a, 0], h[a, 1], h[a, 2] = h0, h1, h2
            hvec[e, a, 0], hvec[e, a, 1], hvec[e, a, 2] = h0, h1, h2
        if not assemble:
            continue
        # K_ab = Vs [mu (g_a.g_b) I + mu h_b h_a^T + lam h_a h_b^T] into the lower band
        Vs = kscale * V
        Vm = Vs * mu
        Vl = Vs * lam
        for a in range(4):
            na = nds[a]
            if na < n_fixed:
                continue
            fa = 3 * (na - n_fixed)
            ha0, ha1, ha2 = h[a, 0], h[a, 1], h[a, 2]
            # the diagonal block's lower triangle
            gg = Vm * (gl[a, 0] * gl[a, 0] + gl[a, 1] * gl[a, 1] + gl[a, 2] * gl[a, 2])
            c = Vm + Vl
            base = fa * ld
            ab[base] += c * ha0 * ha0 + gg
            ab[base + 1] += c * ha1 * ha0
            ab[base + 2] += c * ha2 * ha0
            base += ld
            ab[base] += c * ha1 * ha1 + gg
            ab[base + 1] += c * ha2 * ha1
            ab[base + ld] += c * ha2 * ha2 + gg
            for b in range(a + 1, 4):
                nb_ = nds[b]
                if nb_ < n_fixed:
                    continue
                fb = 3 * (nb_ - n_fixed)
                hb0, hb1, hb2 = h[b, 0], h[b, 1], h[b, 2]
                gg = Vm * (gl[a, 0] * gl[b, 0] + gl[a, 1] * gl[b, 1] + gl[a, 2] * gl[b, 2])
                # entry (i, k) of the block (a, b): Vm hb_i ha_k + Vl ha_i hb_k (+ gg on i = k)
                K00 = Vm * hb0 * ha0 + Vl * ha0 * hb0 + gg
                K01 = Vm * hb0 * ha1 + Vl * ha0 * hb1
                K02 = Vm * hb0 * ha2 + Vl * ha0 * hb2
                K10 = Vm * hb1 * ha0 + Vl * ha1 * hb0
                K11 = Vm * hb1 * ha1 + Vl * ha1 * hb1 + gg
                K12 = Vm * hb1 * ha2 + Vl * ha1 * hb2
                K20 = Vm * hb2 * ha0 + Vl * ha2 * hb0
                K21 = Vm * hb2 * ha1 + Vl * ha2 * hb1
                K22 = Vm * hb2 * ha2 + Vl * ha2 * hb2 + gg
                _add_offdiagonal_block(ab, ld, fa, fb, K00, K01, K02, K10, K11, K12, K20, K21, K22)
    return jmin


@nb.njit(cache=True)
def tangent_blocks(x, tets, g, vol, mu, lam, quats, consistent, press, out):
    """Element stiffness blocks (E, 12, 12) [mN/mm] at positions x [mm] with the
    rotations in ``quats`` (call :func:`element_pass` first to set them):
    K_w, plus the geometric (consistent) term when ``consistent``. The pressure
    in the geometric term is lam (tr S - 3), or ``press[e]`` when press has
    entries (the prism-averaged volumetric mode, with lam = 0 here)."""
    ne = tets.shape[0]
    F = np.empty((3, 3))
    R = np.empty((3, 3))
    S = np.empty((3, 3))
    M = np.empty((3, 3))
    Dt = np.empty((3, 3))
    Ca = np.empty((3, 3))
    Cb = np.empty((3, 3))
    Tm = np.empty((3, 3))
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
            # M <- mu I + c M^-1 (M symmetric: the adjugate over the determinant)
            c = (press[e] if press.shape[0] > 0 else lam * (trs - 3.0)) - 2 * mu
            a00 = M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1]
            a01 = M[0, 2] * M[2, 1] - M[0, 1] * M[2, 2]
            a02 = M[0, 1] * M[1, 2] - M[0, 2] * M[1, 1]
            a11 = M[0, 0] * M[2, 2] - M[0, 2] * M[2, 0]
            a12 = M[0, 2] * M[1, 0] - M[0, 0] * M[1, 2]
            a22 = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
            dm = M[0, 0] * a00 + M[0, 1] * a01 + M[0, 2] * a02
            cd = c / dm
            M[0, 0] = mu + cd * a00
            M[1, 1] = mu + cd * a11
            M[2, 2] = mu + cd * a22
            M[0, 1] = M[1, 0] = cd * a01
            M[0, 2] = M[2, 0] = cd * a02
            M[1, 2] = M[2, 1] = cd * a12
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
                    _cross_mat(h[a], Ca)
                    _cross_mat(h[b], Cb)
                    for i in range(3):
                        for k in range(3):
                            s = 0.0
                            for l in range(3):
                                s += Dt[i, l] * Cb[l, k]
                            Tm[i, k] = s
                    for i in range(3):
                        for k in range(3):
                            s = 0.0
                            for l in range(3):
                                s += Ca[i, l] * Tm[l, k]
                            out[e, 3 * a + i, 3 * b + k] -= V * s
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
def banded_solve(ab: np.ndarray, rhs: np.ndarray, ext: np.ndarray | None = None):
    """Solve A y = rhs for the SPD matrix in lower banded storage ``ab`` (Fortran order,
    (kd + 1, n); overwritten by the factor). Returns ``(y, factor)``, the factor (L of
    A = L L^T) in the same storage, as LAPACK's ``dpbtrf`` leaves it; ``y`` may be ``rhs``
    itself. Raises LinAlgError when A is not positive definite.

    The Cholesky runs on the envelope: column j of L has its entries in rows j..ext[j]
    (``ext``: :func:`band_envelope` of the matrix or :func:`pattern_envelope` of its
    sparsity pattern; computed from ``ab`` when not given), a third fewer operations than
    the full band on the trunk (1.23 M against 1.83 M multiply-adds), in one numba kernel
    (:func:`_envelope_cholesky`, 1.5x faster than ``dpbtrf`` at its band). The same factor
    to rounding: fill stays inside the envelope, so what is skipped is exactly zero.
    """
    if ab.ndim != 2 or not ab.flags.f_contiguous or ab.dtype != np.float64:
        ab = np.asfortranarray(ab, dtype=np.float64)
    if ext is None:
        ext = band_envelope(ab)
    info = _envelope_cholesky(ab, ext)
    if info != 0:
        raise np.linalg.LinAlgError(f"banded Cholesky failed (info={info})")
    y = np.array(rhs, dtype=np.float64, copy=not (isinstance(rhs, np.ndarray) and
                 rhs.dtype == np.float64 and rhs.flags.c_contiguous and rhs.ndim == 1))
    if y.ndim != 1:
        y = np.ascontiguousarray(y.reshape(-1))
    _envelope_solve(ab, ext, y)
    if not np.all(np.isfinite(y)):
        raise np.linalg.LinAlgError("banded solve failed (non-finite solution)")
    return y, ab


@nb.njit(cache=True)
def band_envelope(ab):
    """The envelope of a symmetric matrix in lower banded storage: ext (n,) with ext[j]
    the last row of column j inside it (max over the rows i whose first nonzero column is
    at most j), the rows the Cholesky factor can fill."""
    ld, n = ab.shape
    first = np.arange(n)
    for j in range(n):
        for t in range(1, min(ld, n - j)):
            if ab[t, j] != 0.0 and j < first[j + t]:
                first[j + t] = j
    return _first_to_ext(first)


def pattern_envelope(rows: np.ndarray, cols: np.ndarray, n: int) -> np.ndarray:
    """:func:`band_envelope` of every matrix with nonzeros at most at (rows, cols) (n x n,
    symmetric): the structural envelope, for a matrix assembled on a fixed pattern."""
    first = np.arange(n)
    low = rows >= cols
    np.minimum.at(first, np.asarray(rows)[low], np.asarray(cols)[low])
    return _first_to_ext(first)


@nb.njit(cache=True)
def _first_to_ext(first):
    n = first.shape[0]
    ext = np.arange(n)
    for i in range(n):
        if i > ext[first[i]]:
            ext[first[i]] = i
    for j in range(1, n):
        if ext[j - 1] > ext[j]:
            ext[j] = ext[j - 1]
    return ext


@nb.njit(cache=True, fastmath=True)
def _envelope_cholesky(A, ext):
    """In-place Cholesky A = L L^T of the lower band storage A (kd + 1, n) (A[t, j] = A_{j+t, j})
    on the envelope ``ext`` (right-looking, column by column: the update of each later
    column is one contiguous loop numba vectorises). Returns 0, or j + 1 where the pivot of
    column j is not positive."""
    ld, n = A.shape
    lcol = np.empty(ld)
    for j in range(n):
        d = A[0, j]
        if not d > 0.0:
            return j + 1
        d = np.sqrt(d)
        A[0, j] = d
        inv = 1.0 / d
        m = ext[j] - j
        for i in range(1, m + 1):
            val = A[i, j] * inv
            A[i, j] = val
            lcol[i] = val
        for k in range(1, m + 1):
            lk = lcol[k]
            c = j + k
            for t in range(m - k + 1):
                A[t, c] -= lcol[t + k] * lk
    return 0


@nb.njit(cache=True, fastmath=True)
def _envelope_solve(L, ext, y):
    """y <- (L L^T)^-1 y for the factor of :func:`_envelope_cholesky`."""
    ld, n = L.shape
    for j in range(n):
        yj = y[j] / L[0, j]
        y[j] = yj
        for i in range(1, ext[j] - j + 1):
            y[j + i] -= L[i, j] * yj
    for j in range(n - 1, -1, -1):
        s = 0.0
        for i in range(1, ext[j] - j + 1):
            s += L[i, j] * y[j + i]
        y[j] = (y[j] - s) / L[0, j]
    return y


class SparsePattern:
    """Scatter of element blocks (E, 3k, 3k) of k-node elements (tets: k = 4,
    prisms: k = 6) into a sparse matrix over the free DOFs."""

    def __init__(self, elems: np.ndarray, n_fixed: int, n_nodes: int):
        k = elems.shape[1]
        dof = (3 * (elems[:, :, None] - n_fixed) + np.arange(3)).reshape(len(elems), 3 * k)
        dof[np.repeat(elems < n_fixed, 3, axis=1)] = -1
        rows = np.repeat(dof[:, :, None], 3 * k, axis=2)
        cols = np.repeat(dof[:, None, :], 3 * k, axis=1)
        self.mask = ((rows >= 0) & (cols >= 0)).ravel()
        self.rows = rows.ravel()[self.mask]
        self.cols = cols.ravel()[self.mask]
        self.n = 3 * (n_nodes - n_fixed)

    def assemble(self, blocks: np.ndarray) -> sparse.csr_matrix:
        data = blocks.reshape(-1)[self.mask]
        return sparse.csr_matrix((data, (self.rows, self.cols)), shape=(self.n, self.n))


@nb.njit(cache=True, fastmath=True)
def prism_pass(v, tets, vol, trace, hvec, pnodes, pslot, pvol, lam, kscale, ab, ld,
               n_fixed, f, kv, with_kv, press, bvec):
    """The volumetric (lam) part averaged over each prism of 3 tets (B-bar).

    With theta_p = sum_e V_e (tr(R_e^T F_e) - 3) / V_p, the prism's energy is
    lam / 2 V_p theta_p^2, its force -lam theta_p b_A on prism node A and its
    stiffness lam / V_p b_A b_B^T, with b_A = sum_e V_e R_e g_{e,A}. Reads each tet's
    trace and R_e g_{e,a} from ``trace``, ``hvec`` (run :func:`element_pass` first).
    ADDS to f, kv (when ``with_kv``) and ab (when it has entries); writes
    press[e] = lam theta_p for each tet and bvec (P, 6, 3) = b. Returns the volumetric
    energy [uJ].
    """
    b = np.empty((6, 3))
    assemble = ab.shape[0] > 0
    energy = 0.0
    for p in range(pnodes.shape[0]):
        b[:, :] = 0.0
        theta = 0.0
        for t in range(3):
            e = 3 * p + t
            V = vol[e]
            theta += V * trace[e]
            for a in range(4):
                A = pslot[e, a]
                for i in range(3):
                    b[A, i] += V * hvec[e, a, i]
        Vp = pvol[p]
        theta /= Vp
        energy += 0.5 * lam * Vp * theta * theta
        for t in range(3):
            press[3 * p + t] = lam * theta
        bvec[p] = b
        s = 0.0
        for A in range(6):
            n = pnodes[p, A]
            for i in range(3):
                f[n, i] -= lam * theta * b[A, i]
                s += b[A, i] * v[n, i]
        if with_kv:
            for A in range(6):
                n = pnodes[p, A]
                for i in range(3):
                    kv[n, i] += lam / Vp * s * b[A, i]
        if not assemble:
            continue
        c = kscale * lam / Vp
        for A in range(6):
            na = pnodes[p, A]
            if na < n_fixed:
                continue
            fa = 3 * (na - n_fixed)
            a0, a1, a2 = c * b[A, 0], c * b[A, 1], c * b[A, 2]
            b0, b1, b2 = b[A, 0], b[A, 1], b[A, 2]
            base = fa * ld                      # the diagonal block's lower triangle
            ab[base] += a0 * b0
            ab[base + 1] += a1 * b0
            ab[base + 2] += a2 * b0
            ab[base + ld] += a1 * b1
            ab[base + ld + 1] += a2 * b1
            ab[base + 2 * ld] += a2 * b2
            for B in range(A + 1, 6):
                nb_ = pnodes[p, B]
                if nb_ < n_fixed:
                    continue
                fb = 3 * (nb_ - n_fixed)
                e0, e1, e2 = b[B, 0], b[B, 1], b[B, 2]
                _add_offdiagonal_block(ab, ld, fa, fb, a0 * e0, a0 * e1, a0 * e2, a1 * e0,
                                       a1 * e1, a1 * e2, a2 * e0, a2 * e1, a2 * e2)
    return energy


# ---------------------------------------------------------------------------
# the volumetric barrier: resistance to inversion
# ---------------------------------------------------------------------------
@nb.njit(cache=True)
def _log_barrier(J, J0):
    d = J - J0
    lg = np.log(J / J0)
    return -d * d * lg, -2.0 * d * lg - d * d / J, -2.0 * lg - 4.0 * d / J + d * d / (J * J)


@nb.njit(cache=True)
def barrier_terms(J, J0):
    """b(J), b'(J), b''(J) of the per-tet volume barrier (C2 everywhere):

        b(J) = -(J - J0)^2 ln(J / J0)   for J_c <= J < J0 (0 for J >= J0),

    continued below J_c = J0 / 10 by its second-order Taylor expansion at J_c, so an
    inverted tet (J <= 0) has a finite energy and a restoring force toward J > 0 (the
    stiffness there, b''(J_c) = 122 at J0 = 0.5, is what keeps loads from getting there).
    """
    if J >= J0:
        return 0.0, 0.0, 0.0
    Jc = 0.1 * J0
    if J >= Jc:
        return _log_barrier(J, J0)
    b0, b1, b2 = _log_barrier(Jc, J0)
    d = J - Jc
    return b0 + b1 * d + 0.5 * b2 * d * d, b1 + b2 * d, b2


@nb.njit(cache=True)
def _deformation(x, tets, g, e, F):
    for i in range(3):
        for j in range(3):
            s = 0.0
            for a in range(4):
                s += x[tets[e, a], i] * g[e, a, j]
            F[i, j] = s


@nb.njit(cache=True, fastmath=True)
def barrier_pass(x, v, tets, g, vol, kappa, J0, kscale, ab, ld, n_fixed, f, kv, with_kv):
    """The volume barrier ``Psi_b = kappa V_e b(det F_e)`` of each tet (see
    :func:`barrier_terms`): zero while det F >= J0, so the small-strain model is
    untouched, and infinite as an element collapses.

    ADDS its force -kappa V b'(J) c_a (c_a = cof(F) g_a = dJ/dx_a) to ``f``, and, when
    ``with_kv`` / ``ab`` has entries, its Gauss-Newton stiffness kappa V b''(J) c_a c_b^T
    (positive semi-definite; the curvature of J itself is left to the static tangent,
    :func:`barrier_blocks`) times v to ``kv`` / times ``kscale`` to the lower band.
    Returns (energy [uJ], number of tets inside the barrier, smallest det F).
    """
    F = np.empty((3, 3))
    C = np.empty((3, 3))
    c = np.empty((4, 3))
    assemble = ab.shape[0] > 0
    energy = 0.0
    n_active = 0
    jmin = np.inf
    for e in range(tets.shape[0]):
        _deformation(x, tets, g, e, F)
        J = _cofactor(F, C)
        if J < jmin:
            jmin = J
        if J >= J0:
            continue
        n_active += 1
        b0, b1, b2 = barrier_terms(J, J0)
        kV = kappa * vol[e]
        energy += kV * b0
        cv = 0.0
        for a in range(4):
            na = tets[e, a]
            for i in range(3):
                c[a, i] = C[i, 0] * g[e, a, 0] + C[i, 1] * g[e, a, 1] + C[i, 2] * g[e, a, 2]
                f[na, i] -= kV * b1 * c[a, i]
                cv += c[a, i] * v[na, i]
        if with_kv:
            for a in range(4):
                for i in range(3):
                    kv[tets[e, a], i] += kV * b2 * cv * c[a, i]
        if not assemble:
            continue
        s = kscale * kV * b2
        for a in range(4):
            na = tets[e, a]
            if na < n_fixed:
                continue
            fa = 3 * (na - n_fixed)
            for b in range(4):
                nb_ = tets[e, b]
                if nb_ < n_fixed:
                    continue
                fb = 3 * (nb_ - n_fixed)
                for i in range(3):
                    for k in range(3):
                        I = fa + i
                        J_ = fb + k
                        if I >= J_:
                            ab[J_ * ld + I - J_] += s * c[a, i] * c[b, k]
    return energy, n_active, jmin


@nb.njit(cache=True)
def barrier_blocks(x, tets, g, vol, kappa, J0, consistent, out):
    """ADDS the barrier's stiffness blocks (E, 12, 12) [mN/mm] to ``out``: the
    Gauss-Newton part kappa V b'' c_a c_b^T, and with ``consistent`` the curvature of J,
    kappa V b' d^2J/dx_a dx_b = -kappa V b' [F (g_a x g_b)]_x (the Hessian of the energy)."""
    F = np.empty((3, 3))
    C = np.empty((3, 3))
    c = np.empty((4, 3))
    for e in range(tets.shape[0]):
        _deformation(x, tets, g, e, F)
        J = _cofactor(F, C)
        if J >= J0:
            continue
        _, b1, b2 = barrier_terms(J, J0)
        kV = kappa * vol[e]
        for a in range(4):
            for i in range(3):
                c[a, i] = C[i, 0] * g[e, a, 0] + C[i, 1] * g[e, a, 1] + C[i, 2] * g[e, a, 2]
        for a in range(4):
            for b in range(4):
                for i in range(3):
                    for k in range(3):
                        out[e, 3 * a + i, 3 * b + k] += kV * b2 * c[a, i] * c[b, k]
                if consistent and a != b:
                    ga = g[e, a]
                    gb = g[e, b]
                    n0 = ga[1] * gb[2] - ga[2] * gb[1]
                    n1 = ga[2] * gb[0] - ga[0] * gb[2]
                    n2 = ga[0] * gb[1] - ga[1] * gb[0]
                    w0 = F[0, 0] * n0 + F[0, 1] * n1 + F[0, 2] * n2
                    w1 = F[1, 0] * n0 + F[1, 1] * n1 + F[1, 2] * n2
                    w2 = F[2, 0] * n0 + F[2, 1] * n1 + F[2, 2] * n2
                    # d^2J/dx_a,i dx_b,k = eps_ikm w_m = -[w]_x[i, k]
                    s = kV * b1
                    out[e, 3 * a + 0, 3 * b + 1] += s * w2
                    out[e, 3 * a + 1, 3 * b + 0] -= s * w2
                    out[e, 3 * a + 0, 3 * b + 2] -= s * w1
                    out[e, 3 * a + 2, 3 * b + 0] += s * w1
                    out[e, 3 * a + 1, 3 * b + 2] += s * w0
                    out[e, 3 * a + 2, 3 * b + 1] -= s * w0
    return out


@nb.njit(cache=True, fastmath=True)
def min_det(x, tets, g):
    """The smallest det F over the tets at positions x (<= 0: an inverted element).

    Once per step on the hot path, so F and its determinant are inline (3.4x faster
    than :func:`_deformation` with :func:`_cofactor`, which the barrier keeps)."""
    jmin = np.inf
    f = np.empty(9)
    for e in range(tets.shape[0]):
        f[:] = 0.0
        for a in range(4):
            n = tets[e, a]
            for i in range(3):
                xi = x[n, i]
                for j in range(3):
                    f[3 * i + j] += xi * g[e, a, j]
        J = (f[0] * (f[4] * f[8] - f[5] * f[7]) - f[1] * (f[3] * f[8] - f[5] * f[6])
             + f[2] * (f[3] * f[7] - f[4] * f[6]))
        if J < jmin:
            jmin = J
    return jmin
