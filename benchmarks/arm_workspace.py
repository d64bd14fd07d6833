"""The arms' static workspace against the paper's tracks, and the couple-bound calibration.

The static workspace of an arm at couple bound B: the static tips of every constant input
in the box |u_i| <= B (the robot's input set). The couples are isotropic about the arm's
axis, so the workspace is a solid of revolution and every distance is measured in the
(rho, z) half-plane (rho = sqrt(x^2 + y^2)). For a target point the distance to the
workspace is found by bounded least squares over the static tip's (rho, z), started from
the three nearest points of a random cloud of static tips (and the previous target's
solution) wherever the cloud alone leaves it above half the tube; the radial reach by
maximising rho the same way. Both are upper bounds on the true distance / lower bounds on
the true reach, tight up to the optimiser.

Printed: for each arm and each bound of a sweep, the radial reach, the height range and
the share of the paper's track (Trifolium on the short arm, spiral on the long arm, 400
samples equally spaced in time) within its tube (15 / 17.5 cm) of the static workspace,
the largest and mean distance; then the shipped bound's figures. Figure:
benchmarks/figures/arm_static_workspace.png (clouds of static tips at the seed's and
the shipped bound, with the tracks coloured by their distance to the workspace).

Usage: python benchmarks/arm_workspace.py [--quick] [--samples N] [--points N]
(about 1-2 min on one core; --quick: the shipped bounds only).
"""
from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.optimize import least_squares, minimize  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from assm_gym.robots.arm import LONG_ARM, SHORT_ARM, LongArm, ShortArm  # noqa: E402
from assm_gym.tasks import make_task  # noqa: E402
from assm_gym.tasks.tracks import Spiral, Trifolium  # noqa: E402

FIGURES = Path(__file__).resolve().parent / "figures"
SWEEP = {"short_arm": (15.0, 30.0, 40.0, 45.0, 50.0, 55.0, 60.0, 80.0),
         "long_arm": (3.0, 10.0, 15.0, 18.0, 20.0, 25.0, 30.0)}


def rho_z(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p)
    return np.stack([np.hypot(p[..., 0], p[..., 1]), p[..., 2]], axis=-1)


def static_cloud(arm, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` constant inputs in the box (a third on its corners, a third uniform, a third
    uniform in the box scaled by a uniform factor, to fill the centre), the planar
    aligned family and u = 0, and their static tips: (U (m, n_u), tips (m, 3))."""
    rng = np.random.default_rng(seed)
    B = arm.torque_limit
    U = rng.uniform(-B, B, (n, arm.n_u))
    third = n // 3
    U[:third] = B * np.sign(U[:third])
    U[2 * third:] *= rng.uniform(size=(n - 2 * third, 1))
    family = np.zeros((41, arm.n_u))
    family[:, 1::2] = np.linspace(-B, B, 41)[:, None]
    U = np.concatenate([np.zeros((1, arm.n_u)), family, U])
    return U, np.array([arm.static_tip(u) for u in U])


def distances(arm, targets: np.ndarray, U: np.ndarray, tips: np.ndarray,
              refine_above: float) -> np.ndarray:
    """Distance [m] in the (rho, z) half-plane from each target to the static workspace:
    to the nearest cloud tip, refined by least squares where that is above
    ``refine_above`` (an upper bound on the true distance either way)."""
    B = arm.torque_limit
    tree = cKDTree(rho_z(tips))
    G = rho_z(targets)
    out, nearest = tree.query(G, k=3)
    out = out[:, 0].copy()
    prev = None
    for i in np.flatnonzero(out > refine_above):
        g = G[i]
        starts = [U[j] for j in nearest[i]] + ([] if prev is None else [prev])
        for u0 in starts:
            sol = least_squares(lambda x: rho_z(arm.static_tip(x * B)) - g, u0 / B,
                                bounds=(-1.0, 1.0), xtol=1e-8, ftol=1e-8, max_nfev=30 * arm.n_u)
            d = float(np.linalg.norm(sol.fun))
            if d < out[i]:
                out[i], prev = d, sol.x * B
            if out[i] < 1e-4:
                break
    return out


def radial_reach(arm, U: np.ndarray, tips: np.ndarray) -> float:
    """The largest rho [m] of the static workspace (refined from the 5 widest samples)."""
    B = arm.torque_limit
    rho = rho_z(tips)[:, 0]
    best = float(rho.max())
    for j in np.argsort(rho)[-5:]:
        sol = minimize(lambda x: -rho_z(arm.static_tip(x * B))[0], U[j] / B, method="L-BFGS-B",
                       bounds=[(-1.0, 1.0)] * arm.n_u)
        best = max(best, -float(sol.fun))
    return best


def assess(cls, bound: float, task, n_samples: int, n_points: int) -> dict:
    arm = cls(torque_limit=bound)
    U, tips = static_cloud(arm, n_samples)
    _, g = task.samples(n_points)
    d = distances(arm, g, U, tips, 0.5 * task.tube_radius)
    rz = rho_z(tips)
    return dict(bound=bound, reach=radial_reach(arm, U, tips), z_min=float(rz[:, 1].min()),
                z_max=float(rz[:, 1].max()), share=float(np.mean(d <= task.tube_radius)),
                d_max=float(d.max()), d_mean=float(d.mean()), tips=tips, track=g, d=d, U=U)


def random_caps(cls, row: dict, seeds=(0, 1, 2), n_points: int = 300) -> tuple[float, float, list]:
    """The arm's random-target task (``<arm>_random``) against the static workspace at the
    shipped bound: largest distance [m] over ``seeds``, the largest polar angle [rad] and
    the tracks."""
    arm = cls()
    worst, polar, tracks = 0.0, 0.0, []
    for seed in seeds:
        task = make_task(f"{arm.name}_random", seed=seed)
        _, g = task.samples(n_points)
        d = distances(arm, g, row["U"], row["tips"], 0.005)
        worst = max(worst, float(d.max()))
        polar = max(polar, float(np.max(np.arctan2(np.hypot(g[:, 0], g[:, 1]), g[:, 2]))))
        tracks.append(g)
    return worst, polar, tracks


def figure(rows: dict, path: Path) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(13, 10))
    for i, (name, (task, seed_row, shipped_row, caps)) in enumerate(rows.items()):
        for j, row in enumerate((seed_row, shipped_row)):
            ax = axes[i, j]
            rz = rho_z(row["tips"])
            ax.scatter(rz[:, 0], rz[:, 1], s=1.5, c="0.65", label="static tips (box inputs)")
            grz = rho_z(row["track"])
            sc = ax.scatter(grz[:, 0], grz[:, 1], s=6, c=row["d"], cmap="magma_r", vmin=0.0,
                            vmax=max(2 * task.tube_radius, float(row["d"].max())),
                            label=f"{task.name} (colour: distance to workspace [m])")
            fig.colorbar(sc, ax=ax, shrink=0.8)
            L = {"short_arm": SHORT_ARM, "long_arm": LONG_ARM}[name].length
            phi = np.linspace(0, math.pi / 2, 200)
            ax.plot(L * np.sin(phi), L * np.cos(phi), "k:", lw=0.8, label=f"sphere of radius {L:g} m")
            if j == 1:
                for k, c in enumerate(caps):
                    crz = rho_z(c)
                    ax.plot(crz[:, 0], crz[:, 1], "C2.", ms=1.5,
                            label=f"{name}_random (seeds 0-{len(caps) - 1})" if k == 0 else None)
            ax.set_aspect("equal")
            ax.set_xlabel("rho = sqrt(x^2 + y^2) [m]")
            ax.set_ylabel("z [m]")
            ax.set_title(f"{name}, |u_i| <= {row['bound']:g} N m: reach {row['reach']:.3f} m, "
                         f"{100 * row['share']:.1f}% of the {task.name} in its tube")
            ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=3000, help="random static inputs per bound")
    ap.add_argument("--points", type=int, default=400, help="track samples")
    ap.add_argument("--quick", action="store_true", help="only the seed's and the shipped bounds")
    a = ap.parse_args()
    FIGURES.mkdir(exist_ok=True)
    headline, rows = {}, {}
    for cls, task in ((ShortArm, Trifolium()), (LongArm, Spiral())):
        spec = cls.spec
        bounds = sorted({spec.seed_torque_limit, spec.torque_limit}
                        | (set() if a.quick else set(SWEEP[spec.name])))
        print(f"\n== {spec.name}: static workspace vs the {task.name} (tube {task.tube_radius:g} m), "
              f"{a.samples} random inputs + refinement per bound")
        print(f"{'bound [N m]':>11s} {'reach [m]':>9s} {'z range [m]':>14s} {'in tube':>8s} "
              f"{'max dist [m]':>12s} {'mean dist [m]':>13s} {'time [s]':>8s}")
        results = {}
        for B in bounds:
            w0 = time.perf_counter()
            r = assess(cls, B, task, a.samples, a.points)
            results[B] = r
            flag = "  <- shipped" if B == spec.torque_limit else ("  <- seed" if B == spec.seed_torque_limit else "")
            print(f"{B:11g} {r['reach']:9.3f} {r['z_min']:6.3f}..{r['z_max']:6.3f} "
                  f"{100 * r['share']:7.1f}% {r['d_max']:12.3f} {r['d_mean']:13.4f} "
                  f"{time.perf_counter() - w0:8.1f}{flag}", flush=True)
        s, z = results[spec.torque_limit], results[spec.seed_torque_limit]
        cap_dist, cap_polar, caps = random_caps(cls, s)
        print(f"{spec.name}_random (seeds 0-2): polar angle up to {math.degrees(cap_polar):.1f} deg "
              f"(the {task.name}'s: {math.degrees(np.max(np.arctan2(rho_z(s['track'])[:, 0], s['track'][:, 2]))):.1f}"
              f" deg), largest distance to the static workspace {cap_dist * 1e3:.1f} mm")
        headline[f"{spec.name}_random_max_dist_to_static_workspace_m"] = cap_dist
        headline[f"{spec.name}_random_max_polar_deg"] = math.degrees(cap_polar)
        rows[spec.name] = (task, z, s, caps)
        for tag, r in (("", s), ("_seed_bound", z)):
            headline[f"{spec.name}_bound{tag}_nm"] = r["bound"]
            headline[f"{spec.name}_static_reach{tag}_m"] = r["reach"]
            headline[f"{spec.name}_static_z_min{tag}_m"] = r["z_min"]
            headline[f"{task.name}_in_tube_of_static_workspace{tag}"] = r["share"]
            headline[f"{task.name}_max_dist_to_static_workspace{tag}_m"] = r["d_max"]
    path = FIGURES / "arm_static_workspace.png"
    figure(rows, path)
    print(f"\nfigure: {path}")
    for k, v in headline.items():
        print(f"{k}={v:.4g}")


if __name__ == "__main__":
    main()
