"""The arms' statics: the static rod under constant couples by one tip-to-base sweep."""
from __future__ import annotations

import numba
import numpy as np

from ..linalg3 import cross, matvec, solve3

__all__ = ["static_sweep"]


@numba.njit(cache=True)
def static_sweep(couples, bend, lv, rest_lengths, dir0, pos0):
    """The static rod under element couples ``couples`` (3, n) [N m, material frame].

    With no external forces the internal force of the discrete rod vanishes at rest
    (sigma = 0, e = 1), and PyElastica's internal torque of element j reduces to
    B k_j - B k_{j-1} + (l_j q_j + l_{j-1} q_{j-1}) / 2 with q = k x B k (Voronoi
    curvatures k, bend matrices B, rest Voronoi lengths l; k_{n-1} = 0). Balancing it
    against C_j for j = n-1 .. 1 (element 0 is clamped) gives k_{j-1} from k_j: a 3x3
    Newton solve per node, tip to base. Then Q_{k+1} = exp(-[l_k k_k]x) Q_k (the
    inverse of PyElastica's curvature) and x_{k+1} = x_k + rest_length_k d3_k.
    Returns (kappa (3, n-1), directors (3, 3, n), positions (3, n+1), converged).
    """
    n = couples.shape[1]
    kappa = np.zeros((3, n - 1))
    carry = np.zeros(3)             # B k_j + l_j q_j / 2 of the node beyond
    ok = True
    J = np.empty((3, 3))
    B = np.empty((3, 3))
    target = np.empty(3)
    for j in range(n - 1, 0, -1):
        for r in range(3):
            target[r] = carry[r] + couples[r, j]
            for c in range(3):
                B[r, c] = bend[r, c, j - 1]
        l = lv[j - 1]
        k = solve3(B, target)
        scale = 1.0
        for r in range(3):
            scale = max(scale, 1.0 + abs(target[r]))
        converged = False
        for _ in range(60):
            Bk = matvec(B, k)
            q = cross(k, Bk)
            err = 0.0
            f = np.empty(3)
            for r in range(3):
                f[r] = Bk[r] - 0.5 * l * q[r] - target[r]
                err = max(err, abs(f[r]))
            if err <= 1e-14 * scale:
                converged = True
                break
            # d(k x Bk) = dk x Bk + k x B dk
            for c in range(3):
                e = np.zeros(3)
                e[c] = 1.0
                Bc = np.array([B[0, c], B[1, c], B[2, c]])
                d1 = cross(e, Bk)
                d2 = cross(k, Bc)
                for r in range(3):
                    J[r, c] = Bc[r] - 0.5 * l * (d1[r] + d2[r])
            dk = solve3(J, f)
            for r in range(3):
                k[r] -= dk[r]
        ok = ok and converged
        for r in range(3):
            kappa[r, j - 1] = k[r]
        Bk = matvec(B, k)
        q = cross(k, Bk)
        for r in range(3):
            carry[r] = Bk[r] + 0.5 * l * q[r]
    directors = np.empty((3, 3, n))
    for r in range(3):
        for c in range(3):
            directors[r, c, 0] = dir0[r, c]
    R = np.empty((3, 3))
    for m in range(n - 1):
        t0 = -kappa[0, m] * lv[m]
        t1 = -kappa[1, m] * lv[m]
        t2 = -kappa[2, m] * lv[m]
        angle = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
        if angle > 1e-300:
            a0, a1, a2 = t0 / angle, t1 / angle, t2 / angle
        else:
            a0, a1, a2 = 0.0, 0.0, 1.0
        s, c1 = np.sin(angle), 1.0 - np.cos(angle)
        # Rodrigues: I + s K + (1 - cos) K^2, K = [a]x
        R[0, 0] = 1.0 - c1 * (a1 * a1 + a2 * a2)
        R[1, 1] = 1.0 - c1 * (a0 * a0 + a2 * a2)
        R[2, 2] = 1.0 - c1 * (a0 * a0 + a1 * a1)
        R[0, 1] = -s * a2 + c1 * a0 * a1
        R[1, 0] = s * a2 + c1 * a0 * a1
        R[0, 2] = s * a1 + c1 * a0 * a2
        R[2, 0] = -s * a1 + c1 * a0 * a2
        R[1, 2] = -s * a0 + c1 * a1 * a2
        R[2, 1] = s * a0 + c1 * a1 * a2
        for r in range(3):
            for c in range(3):
                acc = 0.0
                for i in range(3):
                    acc += R[r, i] * directors[i, c, m]
                directors[r, c, m + 1] = acc
    positions = np.empty((3, n + 1))
    for i in range(3):
        positions[i, 0] = pos0[i]
    for m in range(n):
        for i in range(3):
            positions[i, m + 1] = positions[i, m] + rest_lengths[m] * directors[2, i, m]
    return kappa, directors, positions, ok
