"""The tangent space of an SSM at its static point, chosen by spectrum (docs/methods.md,
"Tangent space").

A plain SVD of the delay vectors ranks directions by variance, so a weakly excited but
slow mode loses to delay copies of a strong one. :func:`spectral_tangent` instead fits
one linear map to the decays (a DMD: y_{k+1} = A y_k by least squares over consecutive
samples), takes the continuous eigenvalues lambda = log(mu) / dt, keeps the slowest
(largest Re lambda) modes until d real directions are filled, skipping eigenvalues that
are sums of two kept ones (the quadratic harmonics a linear fit of nonlinear decays
shows, e.g. 2 lambda_1 and lambda_1 + conj(lambda_1)) and modes whose share of the data
is negligible. The chart is the modal projection onto those modes along all the others:
V spans the real and imaginary parts of the kept modes' *left* eigenvectors, so
r = V^T y holds the kept modes and none of the others (an orthogonal projection onto the
span of their right eigenvectors would mix in every other mode the data holds, e.g. a
fast one of large variance), and the parametrisation W, fitted by least squares on r,
maps r back onto the right eigenvectors' span E: the spectral subspace the SSM is tangent
to.
"""
from __future__ import annotations

import numpy as np

__all__ = ["dmd", "spectral_tangent"]


def dmd(Ys, dt: float, rank: int | None = None):
    """Continuous eigenvalues [1/s], right and left eigenvectors (columns, with
    Psi^H Phi = I on the snapshots' span) and amplitudes of the linear
    map y_{k+1} = A y_k fitted to the decays ``Ys`` (a list of (T_i, n) arrays sampled
    every ``dt`` seconds), ordered slowest first (largest real part).

    ``rank``: truncate the snapshots to their leading singular directions first
    (exact DMD); ``None`` keeps every direction with a singular value above 1e-10 of the
    largest. The amplitude of a mode is the root-mean-square of its coefficient over the
    snapshots, times the norm of its eigenvector (its share of the data, in y's units).
    """
    X = np.concatenate([y[:-1] for y in Ys])
    Xn = np.concatenate([y[1:] for y in Ys])
    U, s, Vt = np.linalg.svd(X.T, full_matrices=False)
    keep = int(np.sum(s > 1e-10 * s[0])) if rank is None else min(int(rank), len(s))
    U, s, Vt = U[:, :keep], s[:keep], Vt[:keep]
    At = U.T @ Xn.T @ Vt.T / s                  # A projected on the snapshots' span
    mu, Wr = np.linalg.eig(At)
    norm = np.linalg.norm(Wr, axis=0)
    Phi = U @ (Wr / norm)                        # unit right eigenvectors in y's coordinates
    Psi = U @ (np.linalg.inv(Wr) * norm[:, None]).conj().T   # left ones: Psi^H Phi = I
    coef = Psi.conj().T @ X.T
    amp = np.sqrt(np.mean(np.abs(coef) ** 2, axis=1))
    with np.errstate(divide="ignore"):
        lam = np.log(mu.astype(complex)) / dt
    order = np.lexsort((-np.abs(lam.imag), -lam.real))
    return lam[order], Phi[:, order], Psi[:, order], amp[order]


def spectral_tangent(Ys, dt: float, dim: int, rank: int | None = None, min_share: float = 1e-3,
                     harmonic_tol: float = 0.05):
    """The chart (n, dim), an orthonormal basis of the left eigenvectors of the slowest
    modes of the decays ``Ys`` (the modal projection onto them; module docstring), and
    the eigenvalues [1/s] it keeps.

    Modes are taken slowest first; a complex pair fills two directions (its eigenvector's
    real and imaginary parts), a real mode one. Skipped: modes whose amplitude is below
    ``min_share`` of the largest, and eigenvalues within ``harmonic_tol`` (relative to
    |lambda|) of the sum of two kept ones. Raises ``ValueError`` when fewer than ``dim``
    directions can be filled or a pair would overfill ``dim``.
    """
    lam, _, Psi, amp = dmd(Ys, dt, rank)
    big = amp.max(initial=0.0)
    kept, cols = [], []
    for i, (l, a) in enumerate(zip(lam, amp)):
        if len(cols) >= dim:
            break
        if l.imag < -1e-9 * max(1.0, abs(l)) or a < min_share * big or not np.isfinite(l):
            continue                              # the conjugate partner, or negligible
        if any(abs(l - (p + q)) <= harmonic_tol * abs(l) for p in kept + [k.conjugate() for k in kept]
               for q in kept + [k.conjugate() for k in kept]):
            continue
        v = Psi[:, i]
        new = [v.real, v.imag] if abs(l.imag) > 1e-9 * max(1.0, abs(l)) else [v.real]
        if len(cols) + len(new) > dim:
            raise ValueError(f"a complex pair ({l:.3g}) would overfill d = {dim}: choose d "
                             f"= {len(cols)} or {len(cols) + 2}")
        kept.append(l)
        cols.extend(new)
    if len(cols) < dim:
        raise ValueError(f"only {len(cols)} spectral directions found for d = {dim}")
    Q, _ = np.linalg.qr(np.stack(cols, axis=1))
    # a deterministic orientation: the largest entry of each column positive
    Q = Q * np.sign(Q[np.argmax(np.abs(Q), axis=0), np.arange(dim)])
    return Q, np.array(kept + [k.conjugate() for k in kept if abs(k.imag) > 0])
