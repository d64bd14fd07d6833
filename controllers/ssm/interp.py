"""Interpolating static-SSM coefficients over the static points (docs/methods.md,
"Interpolation"; the paper's eqs. midw, poly_reg).

Both interpolants act on a stack of flattened coefficient sets Z (N, P) at grid
coordinates Q (N, g) and are evaluated for one query q (g,) or a batch (K, g), giving
(P,) or (K, P).
"""
from __future__ import annotations

import numpy as np

from .features import monomial_exponents


class MIDW:
    """Modified inverse distance weighting (eq. midw).

    Z(q) = sum_i a_i Z_i, a_i proportional to (max(0, R - d_i) / (R d_i))^l with
    d_i = ||q - q_i||, over the ``k`` nearest static points, R the largest of their
    distances (the reference code's choice: k = 8, l = 2). A query on a node returns the
    node's value exactly; if every weight vanishes (all k neighbours equidistant) the
    k neighbours get equal weights.
    """

    def __init__(self, k: int = 8, l: float = 2.0, radius: float | None = None) -> None:
        self.k, self.l, self.radius = int(k), float(l), radius

    def fit(self, Q, Z) -> "MIDW":
        self.Q_ = np.asarray(Q, dtype=float)
        self.Z_ = np.asarray(Z, dtype=float).reshape(self.Q_.shape[0], -1)
        return self

    def weights(self, q) -> np.ndarray:
        """The convex weights a (K, N) of the queries q (K, g) (or (N,) for one query)."""
        q = np.asarray(q, dtype=float)
        if q.ndim == 1 and self.radius is None:
            return self._weights_one(q)
        single = q.ndim == 1
        q = np.atleast_2d(q)
        N = self.Q_.shape[0]
        k = min(self.k, N)
        d = np.linalg.norm(q[:, None, :] - self.Q_[None], axis=-1)        # (K, N)
        nn = np.argsort(d, axis=1)[:, :k]
        rows = np.arange(len(q))[:, None]
        dn = d[rows, nn]
        R = dn[:, -1:] if self.radius is None else np.full((len(q), 1), float(self.radius))
        with np.errstate(divide="ignore", invalid="ignore"):
            w = (np.maximum(0.0, R - dn) / (R * dn)) ** self.l
        hit = dn <= 1e-12 * np.maximum(1.0, R)
        w = np.where(hit.any(axis=1, keepdims=True), hit.astype(float), w)
        bad = ~np.isfinite(w).all(axis=1) | (w.sum(axis=1) <= 0)
        w[bad] = 1.0
        w /= w.sum(axis=1, keepdims=True)
        a = np.zeros_like(d)
        a[rows, nn] = w
        return a[0] if single else a

    def _weights_one(self, q: np.ndarray) -> np.ndarray:
        """:meth:`weights` of one query (N,), the same arithmetic without the batch's
        index juggling (the MPC asks for one query a step; equal to the bit, tested)."""
        d = np.linalg.norm(q - self.Q_, axis=-1)
        nn = np.argsort(d)[:min(self.k, len(d))]
        dn = d[nn]
        R = dn[-1]
        a = np.zeros_like(d)
        hit = dn <= 1e-12 * max(1.0, R)
        if hit.any():
            w = hit.astype(float)
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                w = (np.maximum(0.0, R - dn) / (R * dn)) ** self.l
            if not np.isfinite(w).all() or w.sum() <= 0:
                w = np.ones_like(dn)
        a[nn] = w / w.sum()
        return a

    def __call__(self, q) -> np.ndarray:
        return self.weights(q) @ self.Z_


class QPR:
    """Polynomial regression of the coefficients over q (eq. poly_reg), degree ``degree``
    (2: quadratic, basis 1, q_i, q_i q_j), least squares on the static points."""

    def __init__(self, degree: int = 2) -> None:
        self.degree = int(degree)

    def fit(self, Q, Z) -> "QPR":
        Q = np.asarray(Q, dtype=float)
        Z = np.asarray(Z, dtype=float).reshape(Q.shape[0], -1)
        self.exps_ = monomial_exponents(Q.shape[1], self.degree, min_degree=0)
        self.center_ = Q.mean(axis=0)
        self.scale_ = np.maximum(Q.std(axis=0), 1e-12)
        A = self._design(Q)
        if A.shape[0] < A.shape[1]:
            raise ValueError(f"QPR of degree {self.degree} in {Q.shape[1]} coordinates needs "
                             f">= {A.shape[1]} static points, got {A.shape[0]}")
        self.C_, *_ = np.linalg.lstsq(A, Z, rcond=None)                     # (n_basis, P)
        return self

    def _design(self, q: np.ndarray) -> np.ndarray:
        """The basis prod_i x_i^e_i, x = (q - center) / scale, at queries q (K, n_basis)."""
        x = (np.atleast_2d(q) - self.center_) / self.scale_
        return np.prod(x[..., None, :] ** self.exps_, axis=-1)

    def __call__(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        out = self._design(q) @ self.C_
        return out[0] if q.ndim == 1 else out


class RBF:
    """Thin-plate-spline radial basis interpolation (scipy's RBFInterpolator), exact at the
    nodes and exact for affine fields: a smooth stand-in for the spline the paper's
    reference code used on the pendulum's regular grid (it also takes scattered points)."""

    def __init__(self, smoothing: float = 0.0) -> None:
        self.smoothing = float(smoothing)

    def fit(self, Q, Z) -> "RBF":
        from scipy.interpolate import RBFInterpolator
        Q = np.asarray(Q, dtype=float)
        self.center_, self.scale_ = Q.mean(axis=0), np.maximum(Q.std(axis=0), 1e-12)
        Z = np.asarray(Z, dtype=float).reshape(Q.shape[0], -1)
        self._f = RBFInterpolator((Q - self.center_) / self.scale_, Z,
                                  kernel="thin_plate_spline", smoothing=self.smoothing)
        return self

    def __call__(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        out = self._f((np.atleast_2d(q) - self.center_) / self.scale_)
        return out[0] if q.ndim == 1 else out


def make_interpolant(name: str, **kw):
    """"midw" -> :class:`MIDW`, "qpr" -> :class:`QPR`, "rbf" -> :class:`RBF`."""
    name = name.lower()
    if name == "midw":
        return MIDW(**kw)
    if name == "qpr":
        return QPR(**kw)
    if name == "rbf":
        return RBF()
    raise ValueError(f"unknown interpolation {name!r} (midw, qpr or rbf)")


def procrustes(V: np.ndarray, V_ref: np.ndarray) -> np.ndarray:
    """The orthogonal Q (d x d) minimising ||V Q - V_ref||_F (orthogonal Procrustes)."""
    U, _, Wt = np.linalg.svd(V.T @ V_ref)
    return U @ Wt


__all__ = ["MIDW", "QPR", "RBF", "make_interpolant", "procrustes"]
