"""The 8 embedded cables of the trunk: routing, embedding, forces B(x) u.

Cable i (inputs u = [L0..L3, S0..S3] in mN, tension T_i = u_i) lies in the plane
rotated i * 90 degrees about the trunk axis. For cable 0, in the reference model's
frame (tip at +195 mm), the points are (0, 10, 0) and, for j = 0..9, the pairs
(0, 10 - 0.71734 j, 21 + 17.4853 j) and (0, 10 - 0.71734 j, 27 + 17.4853 j), each
straddling notch j; a long cable uses all 21 points (ending at (0, 3.544, 184.37)),
a short one the first 10 (ending at (0, 7.131, 90.94)). The world frame (z up, the
trunk hanging along -z) flips y and z. So in the world frame L0/S0 run along -y,
L1/S1 along -x, L2/S2 along +y, L3/S3 along +x.

Each point p_j is embedded in the mesh by barycentric weights in its enclosing
(else nearest) rest tet, p_j = sum_n w_jn x_n. A cable of tension T and length
L(x) = sum_j |p_{j+1} - p_j| pulls with -T dL/dx: T (e_prev + e_next) on each
interior point, T e_prev on its end point (e the unit vectors toward the
neighbouring points). The first point lies in the clamped base; its force is
dropped.
"""
from __future__ import annotations

import numba as nb
import numpy as np

N_CABLES = 8


CABLE_OFFSET = 10.0    # nominal distance of every cable from the axis at the base [mm]


def cable_points_reference(i: int, offset: float = CABLE_OFFSET) -> np.ndarray:
    """The points of cable i in the world frame at rest, (k, 3) [mm].

    ``offset``: the cable's distance from the trunk's axis at the base [mm]; every
    point's distance from the axis scales with it (the nominal 10 mm gives the
    reference model's points exactly)."""
    j = np.arange(10)
    off = 10.0 - 0.71734 * j
    if offset != CABLE_OFFSET:
        off = off * (float(offset) / CABLE_OFFSET)
    pts = [(0.0, 10.0 * (float(offset) / CABLE_OFFSET), 0.0)]
    for jj in j:
        pts.append((0.0, off[jj], 21.0 + 17.4853 * jj))
        pts.append((0.0, off[jj], 27.0 + 17.4853 * jj))
    pts = np.array(pts)
    if i >= 4:
        pts = pts[:10]
    ang = (i % 4) * np.pi / 2
    c, s = np.cos(ang), np.sin(ang)
    x = c * pts[:, 0] - s * pts[:, 1]
    y = s * pts[:, 0] + c * pts[:, 1]
    return np.stack([x, -y, -pts[:, 2]], axis=1)     # flip y and z: world frame


def barycentric(nodes: np.ndarray, tets: np.ndarray, p: np.ndarray):
    """The tet holding point p [mm] (or the nearest by barycentric excess) and
    its barycentric weights (4,)."""
    X = nodes[tets]
    T = np.stack([X[:, 1] - X[:, 0], X[:, 2] - X[:, 0], X[:, 3] - X[:, 0]], axis=-1)
    lam = np.linalg.solve(T, (p - X[:, 0])[..., None])[..., 0]
    w = np.concatenate([1 - lam.sum(1, keepdims=True), lam], axis=1)
    e = int(np.argmax(w.min(axis=1)))
    return e, w[e]


class Cables:
    """The cable set embedded in a mesh.

    Attributes:
        pt_nodes: (P, 4) node indices of each embedding tet.
        pt_w: (P, 4) barycentric weights.
        start: (9,) offsets: cable i has points start[i] .. start[i + 1] - 1.
    """

    def __init__(self, nodes: np.ndarray, tets: np.ndarray, offset: float = CABLE_OFFSET):
        """Embed the cables with their distance ``offset`` from the axis at the base [mm]."""
        pn, pw, start = [], [], [0]
        for i in range(N_CABLES):
            for p in cable_points_reference(i, offset):
                e, w = barycentric(nodes, tets, p)
                pn.append(tets[e])
                pw.append(w)
            start.append(len(pn))
        self.pt_nodes = np.array(pn, dtype=np.int64)
        self.pt_w = np.array(pw)
        self.start = np.array(start, dtype=np.int64)

    def points(self, x: np.ndarray) -> np.ndarray:
        """All cable points (P, 3) [mm] at node positions x (N, 3)."""
        return np.einsum("pk,pkc->pc", self.pt_w, x[self.pt_nodes])

    def polylines(self, x: np.ndarray) -> list[np.ndarray]:
        """Each cable as a polyline (k, 3) [mm]."""
        p = self.points(x)
        return [p[self.start[i]:self.start[i + 1]] for i in range(N_CABLES)]

    def lengths(self, x: np.ndarray) -> np.ndarray:
        """Cable lengths L_i(x) [mm]."""
        return np.array([np.linalg.norm(np.diff(c, axis=0), axis=1).sum()
                         for c in self.polylines(x)])

    def forces(self, x: np.ndarray, tension: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Add the cable forces -sum_i T_i dL_i/dx [mN] for tensions T [mN] to out
        (N, 3)."""
        _cable_forces(x, self.pt_nodes, self.pt_w, self.start,
                      np.asarray(tension, float), out)
        return out

    def input_matrix(self, x: np.ndarray) -> np.ndarray:
        """B(x) = d force / d u, (N, 3, 8): the nodal force per mN of each cable."""
        B = np.zeros((x.shape[0], 3, N_CABLES))
        f = np.zeros_like(x)
        for i in range(N_CABLES):
            f[:] = 0.0
            T = np.zeros(N_CABLES)
            T[i] = 1.0
            self.forces(x, T, f)
            B[:, :, i] = f
        return B

    def hessian_blocks(self, x: np.ndarray, tension: np.ndarray):
        """Cable stiffness sum_i T_i d^2 L_i / dx^2 as COO triplets over node
        indices: (rows_node, cols_node, blocks (k, 3, 3)) [mN/mm]."""
        p = self.points(x)
        rows, cols, blocks = [], [], []
        for i in range(N_CABLES):
            T = float(tension[i])
            if T == 0.0:
                continue
            for j in range(self.start[i], self.start[i + 1] - 1):
                d = p[j + 1] - p[j]
                ln = np.linalg.norm(d)
                e = d / ln
                H = T * (np.eye(3) - np.outer(e, e)) / ln       # d^2|d| / dd^2
                idx = np.concatenate([self.pt_nodes[j], self.pt_nodes[j + 1]])
                wts = np.concatenate([-self.pt_w[j], self.pt_w[j + 1]])
                for a in range(8):
                    for b in range(8):
                        rows.append(idx[a])
                        cols.append(idx[b])
                        blocks.append(wts[a] * wts[b] * H)
        if not blocks:
            return np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3, 3))
        return np.array(rows), np.array(cols), np.array(blocks)


@nb.njit(cache=True)
def _cable_forces(x, pt_nodes, pt_w, start, tension, out):
    P = pt_nodes.shape[0]
    p = np.zeros((P, 3))
    for j in range(P):
        for k in range(4):
            n = pt_nodes[j, k]
            for c in range(3):
                p[j, c] += pt_w[j, k] * x[n, c]
    for i in range(start.shape[0] - 1):
        T = tension[i]
        if T == 0.0:
            continue
        for j in range(start[i] + 1, start[i + 1]):
            # unit vector from p_j toward p_{j-1}
            d0 = p[j - 1, 0] - p[j, 0]
            d1 = p[j - 1, 1] - p[j, 1]
            d2 = p[j - 1, 2] - p[j, 2]
            ln = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            fx, fy, fz = T * d0 / ln, T * d1 / ln, T * d2 / ln
            # segment (j-1, j) pulls p_j toward p_{j-1} and p_{j-1} toward p_j
            for k in range(4):
                n = pt_nodes[j, k]
                w = pt_w[j, k]
                out[n, 0] += w * fx
                out[n, 1] += w * fy
                out[n, 2] += w * fz
            if j - 1 > start[i]:
                for k in range(4):
                    n = pt_nodes[j - 1, k]
                    w = pt_w[j - 1, k]
                    out[n, 0] -= w * fx
                    out[n, 1] -= w * fy
                    out[n, 2] -= w * fz
