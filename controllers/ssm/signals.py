"""Bounded random input signals: Latin-hypercube knots joined smoothly, and a Lorenz signal."""
from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator


def latin_hypercube(n: int, dim: int, rng: np.random.Generator) -> np.ndarray:
    """n Latin-hypercube samples in [-1, 1]^dim: each coordinate hits each of n strata once."""
    strata = np.stack([rng.permutation(n) for _ in range(dim)], axis=1)
    return 2.0 * (strata + rng.uniform(size=(n, dim))) / n - 1.0


def lhs_signal(n_steps: int, dt: float, delta, knot_dt: float, rng: np.random.Generator,
               n_u: int | None = None) -> np.ndarray:
    """A bounded smooth random signal (n_steps, n_u) with |u_d| <= delta, u_d(0) = 0.

    Knots every ``knot_dt`` seconds with Latin-hypercube values in [-delta, delta]
    (``delta`` a scalar or one bound per input), joined by a monotone (PCHIP) cubic,
    sampled at the middle of each step (the value held over that step).
    """
    delta = np.atleast_1d(np.asarray(delta, dtype=float))
    n_u = delta.size if n_u is None else n_u
    delta = np.broadcast_to(delta, (n_u,))
    T = n_steps * dt
    n_knots = max(int(np.ceil(T / knot_dt)) + 1, 2)
    tk = np.arange(n_knots) * knot_dt
    vals = latin_hypercube(n_knots, n_u, rng)
    vals[0] = 0.0
    t = (np.arange(n_steps) + 0.5) * dt
    return PchipInterpolator(tk, vals, axis=0)(t) * delta


def lorenz_signal(n_steps: int, dt: float, rng: np.random.Generator, rate: float = 1.0,
                  component: int = 0) -> np.ndarray:
    """A unit-rescaled component of the Lorenz-63 system (sigma 10, rho 28, beta 8/3).

    Launched from a random initial condition (after a discarded transient), run with
    ``rate`` Lorenz time units per second, sampled at step midpoints; scaled so that its
    largest magnitude is 1. Shape (n_steps,).
    """
    from scipy.integrate import solve_ivp

    def f(_, x):
        return [10.0 * (x[1] - x[0]), x[0] * (28.0 - x[2]) - x[1], x[0] * x[1] - 8.0 / 3.0 * x[2]]

    x0 = rng.uniform(-15, 15, 3) + np.array([0.0, 0.0, 25.0])
    x0 = solve_ivp(f, (0, 20.0), x0, rtol=1e-9, atol=1e-9).y[:, -1]
    ts = (np.arange(n_steps) + 0.5) * dt * rate
    sol = solve_ivp(f, (0, ts[-1] + 1e-9), x0, t_eval=ts, rtol=1e-9, atol=1e-9)
    s = sol.y[component]
    return s / np.max(np.abs(s))


__all__ = ["latin_hypercube", "lhs_signal", "lorenz_signal"]
