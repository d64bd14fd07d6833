"""Seeded 1-D Perlin (gradient) noise, the paper's generator of smooth random tracks."""
from __future__ import annotations

import numpy as np


def _fade(t: np.ndarray) -> np.ndarray:
    return t * t * t * (t * (6.0 * t - 15.0) + 10.0)


class Perlin1D:
    """1-D gradient noise on the lattice 0, 1, ..., n_cells (Perlin 1985, improved fade).

    The noise is zero at every lattice point (so a signal started at x = 0 starts at 0)
    and C2-smooth in between. ``octaves`` > 1 adds finer layers with halved amplitude.

    Args:
        n_cells: lattice cells covering x in [0, 1] of :meth:`__call__`.
        seed: seed of the gradients.
        octaves: number of layers, each with twice the cells and half the amplitude.
    """

    def __init__(self, n_cells: int, seed: int, octaves: int = 1) -> None:
        if n_cells < 1 or octaves < 1:
            raise ValueError("n_cells and octaves must be >= 1")
        rng = np.random.default_rng(seed)
        self.n_cells = int(n_cells)
        self.grads = [rng.uniform(-1.0, 1.0, self.n_cells * 2 ** k + 1) for k in range(octaves)]

    def __call__(self, s) -> np.ndarray:
        """Noise at parameter ``s`` in [0, 1] (clipped), vectorised."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
        out = np.zeros_like(s)
        for k, g in enumerate(self.grads):
            x = s * (len(g) - 1)
            i = np.minimum(np.floor(x).astype(int), len(g) - 2)
            f = x - i
            out += 0.5 ** k * ((1 - _fade(f)) * g[i] * f + _fade(f) * g[i + 1] * (f - 1.0))
        return out


class UnitSignals:
    """``n`` Perlin signals of s in [0, 1], each starting at 0, scaled to [-1, 1].

    Raw Perlin noise vanishes at every lattice point, so signals sharing a lattice
    would all return to zero together; each signal therefore reads its own noise
    from a random phase ``phi`` and subtracts its start: a(s) = N(n_cells s + phi) - N(phi).
    With ``joint`` the signals are scaled together so that their Euclidean norm peaks
    at 1 (a path inside the unit ball) instead of each peaking at 1 separately.
    Calling it gives an array of shape ``(..., n)``. Plain data: it pickles.
    """

    def __init__(self, n: int, n_cells: int, seed: int, octaves: int = 1,
                 joint: bool = False, samples: int = 20001) -> None:
        rng = np.random.default_rng(seed)
        self.n_cells = int(n_cells)
        self.noises = [Perlin1D(n_cells + 1, int(rng.integers(2 ** 31)), octaves) for _ in range(n)]
        self.phases = rng.uniform(0.0, 1.0, n)
        self.scale = np.ones(n)
        vals = self(np.linspace(0.0, 1.0, samples))
        scale = np.max(np.linalg.norm(vals, axis=-1)) if joint else np.max(np.abs(vals), axis=0)
        self.scale = np.maximum(scale, 1e-12)

    def __call__(self, s) -> np.ndarray:
        s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
        cells = self.n_cells + 1
        flat = s.reshape(-1)
        out = []
        for p, phi in zip(self.noises, self.phases):
            # the noise at the samples and at the start in one call (elementwise: the
            # same values as two calls)
            v = p(np.append((self.n_cells * flat + phi) / cells, phi / cells))
            out.append((v[:-1] - v[-1]).reshape(s.shape))
        return np.stack(out, axis=-1) / self.scale
