"""Every score of the suite, in one place (definitions: docs/tasks.md, "Scores").

All functions take plain arrays: times ``t`` (n,) [s], tips ``z`` and targets ``gamma``
(n, w) in workspace units. They never read rewards.
"""
from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np
from scipy.spatial import cKDTree


def ise(t, z, gamma) -> float:
    """Integrated squared error: integral of ||z(t) - Gamma(t)||^2 dt (trapezoid).

    Units: workspace units squared times seconds (mm^2 s for the trunk, m^2 s arms).
    """
    err2 = np.sum((np.asarray(z) - np.asarray(gamma)) ** 2, axis=-1)
    return float(np.trapezoid(err2, np.asarray(t, dtype=float)))


def normalised_ise(ise_value: float, duration: float, length: float) -> float:
    """ISE / (T L^2), T the episode duration [s], L the undeformed arm length."""
    return float(ise_value / (duration * length ** 2))


def relative_ise(ise_value: float, reference_ise: float) -> float:
    """ISE relative to a named reference controller's ISE on the same task."""
    return float(ise_value / reference_ise)


def _signed_distances(z, obstacles) -> np.ndarray:
    """(n, n_obstacles) signed distances of the tips to every sphere surface."""
    z = np.atleast_2d(np.asarray(z, dtype=float))
    if not obstacles:
        return np.full((len(z), 0), np.inf)
    return np.stack([s.signed_distance(z) for s in obstacles], axis=-1)


def violation_ratio(z, obstacles: Sequence) -> float:
    """Share of samples inside any obstacle (0 with no obstacles)."""
    d = _signed_distances(z, obstacles)
    return float(np.mean(np.any(d < 0, axis=-1))) if d.shape[1] else 0.0


def max_violation(z, obstacles: Sequence) -> float:
    """Deepest penetration into any obstacle, in workspace units (0 if none)."""
    d = _signed_distances(z, obstacles)
    return float(max(0.0, -d.min())) if d.shape[1] else 0.0


def tube_fraction(z, track_points, radius: float) -> float:
    """Share of samples within ``radius`` of the nearest point of the (densely sampled) track
    (the paper's; the leaderboard's *path tube*). ``radius`` in workspace units."""
    dist, _ = cKDTree(np.asarray(track_points)).query(np.atleast_2d(z))
    return float(np.mean(dist <= radius))


def sync_tube_fraction(z, gamma, radius: float) -> float:
    """Share of samples whose tip is within ``radius`` of the target of the same time,
    ||z(t) - Gamma(t)|| <= radius (the leaderboard's *time tube*): unlike
    :func:`tube_fraction` (the paper's *path tube*), a tip that stays on the track behind
    or ahead of its target, or at rest on it, does not count."""
    return float(np.mean(np.linalg.norm(np.asarray(z, float) - np.asarray(gamma, float),
                                        axis=-1) <= radius))


def nmte_each(y_pred, y_true, scale=None) -> np.ndarray:
    """Normalised mean trajectory error [%] of each trajectory of a batch (..., T, n) -> (...).

    Per trajectory: the mean over its T samples of ||y_pred - y_true|| divided by the
    largest ||y_true|| of that trajectory, or by a given ``scale`` (a common one, e.g. the
    largest norm of a whole response the windows are cut from). A 1-D array (T,) is one
    trajectory of scalars. Raises ``ValueError`` where a scale is zero.
    """
    y_pred, y_true = np.asarray(y_pred, float), np.asarray(y_true, float)
    if y_true.ndim == 1:
        y_true, y_pred = y_true[:, None], y_pred[:, None]
    if scale is None:
        scale = np.linalg.norm(y_true, axis=-1).max(axis=-1)
    if np.any(np.asarray(scale) == 0):
        raise ValueError("nmte: a true trajectory is identically zero")
    return 100.0 * np.linalg.norm(y_pred - y_true, axis=-1).mean(axis=-1) / scale


def nmte(y_pred, y_true) -> float:
    """NMTE [%] (:func:`nmte_each`) of one trajectory (T, n), or its mean over a batch
    (B, T, n) or over lists of trajectories of unequal lengths."""
    if isinstance(y_true, (list, tuple)):
        return float(np.mean([nmte(p, q) for p, q in zip(y_pred, y_true)]))
    return float(np.mean(nmte_each(y_pred, y_true)))


def mean_nmte(pairs: Iterable[tuple[np.ndarray, np.ndarray]]) -> float:
    """NMTE averaged over trajectories, from (y_pred, y_true) pairs, percent."""
    return float(np.mean([nmte(p, q) for p, q in pairs]))


def mean_speed(t, z) -> float:
    """Mean speed along a sampled path, units per second."""
    z, t = np.asarray(z, float), np.asarray(t, float)
    return float(np.sum(np.linalg.norm(np.diff(z, axis=0), axis=-1)) / (t[-1] - t[0]))


def slowness(target_speed: float, decay_speed: float) -> float:
    """r_s = mean target speed / mean tip speed of free decays at constant inputs."""
    return float(target_speed / decay_speed)


def timing_stats(seconds) -> dict[str, float]:
    """Median, mean and 95th percentile of per-step solve times, in milliseconds."""
    ms = 1e3 * np.asarray(seconds, dtype=float)
    if ms.size == 0:
        return {"solve_ms_median": np.nan, "solve_ms_mean": np.nan, "solve_ms_p95": np.nan}
    return {"solve_ms_median": float(np.median(ms)), "solve_ms_mean": float(np.mean(ms)),
            "solve_ms_p95": float(np.percentile(ms, 95))}


def tracking_metrics(t, z, gamma, task, tube_radius: float, length_scale: float) -> dict[str, float]:
    """The closed-loop scores of one episode of ``task``.

    ``tube_radius`` is the (possibly noise-widened) tube; ``length_scale`` is L of the
    normalised ISE. ``tube_fraction`` is the paper's (distance to the nearest track
    point, so a robot at rest on a track through the rest state scores well);
    ``sync_tube_fraction`` counts samples within the tube of the current target. Only the
    task's ``scored_axes`` count (all by default); obstacles are checked in full.
    """
    z_full = np.asarray(z, float)
    axes = getattr(task, "scored_axes", None)
    cols = slice(None) if axes is None else list(axes)
    z, gamma = z_full[:, cols], np.asarray(gamma, float)[:, cols]
    track = task.samples()[1][:, cols]
    value = ise(t, z, gamma)
    duration = float(t[-1] - t[0])
    return {
        "ise": value,
        "normalised_ise": normalised_ise(value, duration, length_scale) if duration > 0 else np.nan,
        "rmse": float(np.sqrt(np.mean(np.sum((np.asarray(z) - gamma) ** 2, axis=-1)))),
        "violation_ratio": violation_ratio(z_full, task.obstacles),
        "max_violation": max_violation(z_full, task.obstacles),
        "tube_fraction": tube_fraction(z, track, tube_radius),
        "sync_tube_fraction": sync_tube_fraction(z, gamma, tube_radius),
    }
