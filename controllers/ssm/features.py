"""Building blocks of SSM learning: monomials, delay embedding, finite differences, RK4.

Pure numpy. Every function here is vectorised over leading axes.
"""
from __future__ import annotations

from functools import lru_cache
from itertools import combinations_with_replacement

import numpy as np

# -- monomials ------------------------------------------------------------------------
@lru_cache(maxsize=None)
def _exponents(d: int, n_max: int, n_min: int) -> np.ndarray:
    rows = []
    for k in range(n_min, n_max + 1):
        for combo in combinations_with_replacement(range(d), k):
            e = [0] * d
            for j in combo:
                e[j] += 1
            rows.append(e)
    out = np.array(rows, dtype=np.int64).reshape(-1, d)
    out.setflags(write=False)
    return out


def monomial_exponents(d: int, degree: int, min_degree: int = 1) -> np.ndarray:
    """Exponents (m, d) of all monomials of d variables of degree min_degree..degree.

    Graded order, and inside one degree the order of sklearn's PolynomialFeatures
    (``combinations_with_replacement`` of the variable indices): for d = 2, degree 2:
    r1, r2, r1^2, r1 r2, r2^2. No constant term unless ``min_degree = 0``. The count is
    m = C(d + degree, d) - 1 (the paper's m_n).
    """
    if d < 1 or degree < min_degree or min_degree < 0:
        raise ValueError(f"need d >= 1 and 0 <= min_degree <= degree, got {d}, {min_degree}, {degree}")
    return _exponents(int(d), int(degree), int(min_degree))


def monomial_index(exponents: np.ndarray, e) -> int:
    """Position of the monomial with exponent vector ``e`` in ``exponents`` (inverse map)."""
    hit = np.flatnonzero(np.all(np.asarray(exponents) == np.asarray(e), axis=1))
    if hit.size != 1:
        raise KeyError(f"monomial {tuple(e)} not in the basis")
    return int(hit[0])


class _Evaluator:
    """Precomputed index tables for evaluating a graded monomial basis and its Jacobian.

    Each monomial of degree >= 2 is a monomial of the previous degree (``parent``) times
    one variable (``var``); d phi_m / d r_j = E_mj phi(E_m - e_j) reads one table.
    """

    def __init__(self, E: np.ndarray) -> None:
        self.E = E
        m, d = E.shape
        self.m, self.d = m, d
        pos = {tuple(e): i for i, e in enumerate(E.tolist())}
        deg = E.sum(axis=1)
        self.order = []          # (index, parent, var) for monomials of degree >= 2
        self.first = []          # (index, var) for degree-1 monomials
        for i, e in enumerate(E.tolist()):
            if deg[i] == 1:
                self.first.append((i, int(np.argmax(e))))
            elif deg[i] >= 2:
                j = max(k for k in range(d) if e[k] > 0)
                pe = list(e)
                pe[j] -= 1
                if tuple(pe) not in pos:
                    raise ValueError("monomial basis is not closed under lowering the degree")
                self.order.append((i, pos[tuple(pe)], j))
        if np.any(deg == 0):
            raise ValueError("use min_degree >= 1 (no constant term)")
        self.first = np.array(self.first, dtype=int).reshape(-1, 2)
        # evaluate degree by degree in the stored order (graded, so parents come first)
        o = np.array(self.order, dtype=int).reshape(-1, 3)
        self.levels = []
        for k in range(2, int(deg.max(initial=1)) + 1):
            sel = o[deg[o[:, 0]] == k]
            self.levels.append((sel[:, 0], sel[:, 1], sel[:, 2]))
        # Jacobian table into phi_ext = [1, phi]: index of E_m - e_j (+1), 0 for "1"
        jidx = np.zeros((m, d), dtype=int)
        for i, e in enumerate(E.tolist()):
            for j in range(d):
                if e[j] > 0:
                    pe = list(e)
                    pe[j] -= 1
                    jidx[i, j] = 0 if sum(pe) == 0 else pos[tuple(pe)] + 1
        self.jidx, self.jcoef = jidx, E.astype(float)
        # the same tables for the kernels (controllers/ssm/kernels.py): (first, steps, jidx, jcoef)
        steps = np.concatenate([np.stack(lv, axis=1) for lv in self.levels] + [np.zeros((0, 3), int)])
        self.tables = tuple(np.ascontiguousarray(a, np.int64) for a in (self.first, steps, jidx)) + (
            np.ascontiguousarray(self.jcoef),)

    def __call__(self, r: np.ndarray) -> np.ndarray:
        out = np.empty(r.shape[:-1] + (self.m,))
        out[..., self.first[:, 0]] = r[..., self.first[:, 1]]
        for idx, par, var in self.levels:
            out[..., idx] = out[..., par] * r[..., var]
        return out

    def jacobian(self, r: np.ndarray) -> np.ndarray:
        phi = self(r)
        ext = np.concatenate([np.ones(r.shape[:-1] + (1,)), phi], axis=-1)
        return self.jcoef * ext[..., self.jidx]


_EVALUATORS: dict = {}


def _evaluator(exponents) -> _Evaluator:
    E = np.asarray(exponents, dtype=np.int64)
    key = (E.shape, E.tobytes())
    ev = _EVALUATORS.get(key)
    if ev is None:
        ev = _EVALUATORS[key] = _Evaluator(E)
    return ev


def monomials(r, exponents: np.ndarray) -> np.ndarray:
    """phi(r): the monomials of ``exponents`` at r (..., d) -> (..., m)."""
    return _evaluator(exponents)(np.asarray(r, dtype=float))


def monomials_jacobian(r, exponents: np.ndarray) -> np.ndarray:
    """d phi / d r at r (..., d) -> (..., m, d), analytic."""
    return _evaluator(exponents).jacobian(np.asarray(r, dtype=float))


# -- delay embedding --------------------------------------------------------------------
def delay_embed(z, n_copies: int, stride: int = 1) -> np.ndarray:
    """Delay vectors y_k = [z_{k-(p-1)s}; ...; z_{k-s}; z_k] (oldest first, current last).

    ``z`` is (T, n) sampled at the step, s = ``stride`` samples between copies (tau = s
    dt); the result is (T - (p-1)s, p n): row j is the delay vector of sample
    k = j + (p-1)s. ``n_copies`` = p = 1 returns z itself.
    """
    z = np.asarray(z, dtype=float)
    p, s = int(n_copies), int(stride)
    if p < 1 or s < 1:
        raise ValueError("n_copies and stride must be >= 1")
    T = z.shape[0]
    span = (p - 1) * s
    if T <= span:
        raise ValueError(f"need more than {span} samples to embed, got {T}")
    return np.concatenate([z[i * s:T - span + i * s] for i in range(p)], axis=1)


def delay_unembed(y, n_copies: int, stride: int = 1) -> np.ndarray:
    """Inverse of :func:`delay_embed`: the signal (T + (p-1)s, n) from its delay vectors."""
    y = np.asarray(y, dtype=float)
    p, s = int(n_copies), int(stride)
    n = y.shape[1] // p
    if n * p != y.shape[1]:
        raise ValueError(f"delay vectors of width {y.shape[1]} are not {p} copies")
    if len(y) < s and p > 1:
        raise ValueError("need at least `stride` delay vectors to invert the embedding")
    head = np.concatenate([y[:s, i * n:(i + 1) * n] for i in range(p - 1)], axis=0) if p > 1 else np.zeros((0, n))
    return np.concatenate([head, y[:, (p - 1) * n:]], axis=0)


def static_delay_vector(z_s, n_copies: int) -> np.ndarray:
    """The delay vector of a robot at rest at observable ``z_s``: p copies of it."""
    return np.tile(np.asarray(z_s, dtype=float), int(n_copies))


def current_selector(n_obs: int, n_copies: int, index) -> np.ndarray:
    """C: the matrix that reads observable entries ``index`` of the current copy of y."""
    index = np.asarray(index, dtype=int)
    C = np.zeros((index.size, n_obs * n_copies))
    C[np.arange(index.size), (n_copies - 1) * n_obs + index] = 1.0
    return C


# -- finite differences -------------------------------------------------------------------
@lru_cache(maxsize=None)
def central_weights(order: int) -> np.ndarray:
    """Weights of the central first-derivative stencil of accuracy ``order`` (even).

    Half-width m = order / 2, offsets -m..m; exact for polynomials up to degree order.
    """
    if order < 2 or order % 2:
        raise ValueError("finite-difference order must be even and >= 2")
    m = order // 2
    k = np.arange(-m, m + 1, dtype=float)
    A = np.vander(k, increasing=True).T               # A[i, j] = k_j^i
    b = np.zeros(2 * m + 1)
    b[1] = 1.0
    w = np.linalg.solve(A, b)
    w.setflags(write=False)
    return w


def finite_difference(x, dt: float, order: int = 8) -> np.ndarray:
    """Central derivative of x (T, ...) along axis 0; the result drops m = order/2 samples
    at each end (so it is aligned with x[m:T-m])."""
    x = np.asarray(x, dtype=float)
    w = central_weights(order)
    m = order // 2
    T = x.shape[0]
    if T <= 2 * m:
        raise ValueError(f"need more than {2 * m} samples for an order-{order} difference")
    out = np.zeros((T - 2 * m,) + x.shape[1:])
    for i, wi in enumerate(w):
        if wi != 0.0:
            out += wi * x[i:T - 2 * m + i]
    return out / dt


# -- time integration ------------------------------------------------------------------------
def rk4(f, r0, n_steps: int, dt: float, substeps: int = 1) -> np.ndarray:
    """Integrate dr/dt = f(k, r) by classical RK4 over ``n_steps`` steps of ``dt`` [s], each
    cut into ``substeps``; ``k`` is the step index (f holds an input constant over a step).

    ``r0`` (..., d); ``f`` may broadcast the state over further batch axes (a batch of
    input sequences from one start). Returns (..., n_steps + 1, d), the start first.
    Overflows of a diverging model give inf/NaN, not warnings.
    """
    r = np.asarray(r0, dtype=float)
    h = dt / substeps
    out = [r]
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(n_steps):
            for _ in range(substeps):
                k1 = f(k, r)
                k2 = f(k, r + 0.5 * h * k1)
                k3 = f(k, r + 0.5 * h * k2)
                k4 = f(k, r + h * k3)
                r = r + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            out.append(r)
    return np.stack(np.broadcast_arrays(*out), axis=-2)
