"""Validation of the soft arms: frequency, settling, statics, reachable workspace.

Prints every measurement, writes two figures and ends with ``name=value`` lines:

1. Undamped first bending frequency from a tip time series (zero crossings of x(t)
   after release from a small tip-force-like static bend, 6 periods) at n_elem 20 and
   50, against Euler-Bernoulli (f1 = 1.8751^2 / (2 pi) sqrt(EI / (rho A L^4))).
2. 1% settling time of the tip after release from the static state under the maximal
   aligned couples (all points binormal at the bound), n_elem 20, damped.
3. Static states: the static solve (sweep) against settling from rest, from another
   arm's equilibrium and from a kicked equilibrium (random node velocities 0.5 m/s),
   for ``--unique`` random constant inputs.
4. The reachable static workspace: static tips for ``--samples`` random constant inputs
   (a third uniform in each point's magnitude disk, a third on the disk edges, a third
   uniform in the disks scaled by a uniform factor, to fill the centre), and u = 0,
   its height and radial span, and how far the paper's tracks (Trifolium on the short
   arm, spiral on the long arm) leave it. The couples are isotropic about the arm's
   axis, so the reachable set is a solid of revolution: distances are measured in the
   (rho, z) half-plane, which is exact up to the sampling (its spacing is printed).
   Also the per-point bound the aligned couples would need to reach each track's
   largest polar angle.
5. A reachable random target for each arm (``PerlinCap``): among sphere radii R that
   start within ``--cap-tol`` / 2 of the rest tip, the one whose arc stays within
   ``--cap-tol`` of the reachable set up to the largest polar angle; max_polar is 0.9
   of that angle; and, for a few speeds, how well quasi-static feed-forward (the static
   inverse of each target, played open loop) tracks it on the dynamic arm; the
   recommended speed is the fastest at which it stays in the tube >= 95% of the time.

Figures: benchmarks/figures/arm_workspace.png (workspace, tracks, caps) and
benchmarks/figures/arm_dynamics.png (free vibration and settling series).
Usage: python benchmarks/arm_validation.py [--samples N] [--unique K] [--quick]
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
from scipy.spatial import cKDTree  # noqa: E402

from assm_gym.robots.arm import LongArm, ShortArm, _static_sweep, free_vibration  # noqa: E402
from assm_gym.tasks.tracks import PerlinCap, Spiral, Trifolium  # noqa: E402

FIGURES = Path(__file__).resolve().parent / "figures"
RESULTS: dict[str, float] = {}


def record(name: str, value: float) -> None:
    RESULTS[name] = float(value)


def disk_couples(arm, rng, edge=False, scale=1.0) -> np.ndarray:
    r = arm.torque_limit * (np.ones(arm.n_points) if edge else np.sqrt(rng.uniform(size=arm.n_points)))
    r = r * scale
    a = rng.uniform(0.0, 2 * np.pi, arm.n_points)
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1).ravel()


def aligned(arm, magnitude=None) -> np.ndarray:
    return np.tile([0.0, arm.torque_limit if magnitude is None else magnitude], arm.n_points)


# ------------------------------------------------------------------------ 1. frequency
def zero_crossing_frequency(t, x) -> float:
    i = np.nonzero(np.sign(x[:-1]) * np.sign(x[1:]) < 0)[0]
    tc = t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])
    return 1.0 / (2.0 * np.mean(np.diff(tc)))


def section_frequency(series):
    print("\n== 1. undamped first bending frequency (tip x zero crossings, 6 periods)")
    print(f"{'arm':10s} {'n_elem':>6s} {'substep':>10s} {'f [Hz]':>8s} {'EB [Hz]':>8s} {'error':>7s}")
    for cls in (ShortArm, LongArm):
        f_eb = cls.spec.euler_bernoulli_frequency()
        for n_elem in (20, 50):
            t, tips = free_vibration(cls, n_elem, periods=6.0)
            h = cls(n_elem=n_elem).substep_dt
            f = zero_crossing_frequency(t, tips[:, 0])
            err = f / f_eb - 1
            print(f"{cls.name:10s} {n_elem:6d} {h:10.3e} {f:8.4f} {f_eb:8.4f} {100 * err:+6.2f}%"
                  f"  {'within 5%' if abs(err) < 0.05 else 'OUTSIDE 5%'}")
            record(f"{cls.name}_f1_n{n_elem}_hz", f)
            record(f"{cls.name}_f1_n{n_elem}_error_pct", 100 * err)
            if n_elem == 20:
                series[cls.name]["vibration"] = (t, tips[:, 0])
        record(f"{cls.name}_f1_euler_bernoulli_hz", f_eb)
    print("(the discrete rod is stiff by about 1/(2 n_elem): PyElastica's clamp holds the whole "
          "first element)")


# ------------------------------------------------------------------------- 2. settling
def settling(cls, u, t_end):
    arm = cls()
    arm.state = arm.equilibrium(u)
    rest = np.array([0.0, 0.0, arm.length_scale])
    tips = arm.record(np.zeros((int(np.ceil(t_end / arm.dt - 1e-9)), arm.n_u)))[:, :arm.n_w]
    d = np.linalg.norm(tips - rest, axis=-1)
    t = np.arange(len(d)) * arm.dt
    outside = np.nonzero(d > 0.01 * d[0])[0]
    return t[outside[-1] + 1], t, d


def section_settling(series):
    print("\n== 2. 1% settling after release from the static state under maximal aligned couples")
    for cls, t_end in ((ShortArm, 6.0), (LongArm, 30.0)):
        arm = cls()
        ts, t, d = settling(cls, aligned(arm), t_end)
        print(f"{cls.name:10s} initial tip offset {d[0]:.3f} m, 1% settling time {ts:.2f} s")
        record(f"{cls.name}_settling_1pct_s", ts)
        series[cls.name]["settling"] = (t, d)


# -------------------------------------------------------------------------- 3. statics
def section_unique(k: int):
    print(f"\n== 3. static states: sweep vs settling ({k} random inputs per arm)")
    for cls in (ShortArm, LongArm):
        arm = cls()
        rng = np.random.default_rng(10)
        worst_rest = worst_other = worst_kick = worst_res = 0.0
        w0 = time.perf_counter()
        for _ in range(k):
            u = disk_couples(arm, rng)
            x = arm.equilibrium(u)
            worst_res = max(worst_res, arm.static_residual(u, x))
            target = arm.static_tip(u)
            arm.reset()
            arm.settle(u, tol=1e-8)
            worst_rest = max(worst_rest, np.linalg.norm(arm.tip() - target))
            arm.state = arm.equilibrium(disk_couples(arm, rng, edge=True))
            arm.settle(u, tol=1e-8)
            worst_other = max(worst_other, np.linalg.norm(arm.tip() - target))
            s = x.copy()
            n = arm.n_elem
            off = 3 * (n + 1) + 9 * n
            s[off + 3:off + 3 * (n + 1)] = rng.normal(scale=0.5, size=3 * n)
            arm.state = s
            arm.settle(u, tol=1e-8)
            worst_kick = max(worst_kick, np.linalg.norm(arm.tip() - target))
        print(f"{cls.name:10s} largest PyElastica residual of the sweep {worst_res:.2e} N (N m); "
              f"settled tip vs sweep: from rest {worst_rest:.2e} m, from another equilibrium "
              f"{worst_other:.2e} m, kicked {worst_kick:.2e} m ({time.perf_counter() - w0:.1f} s)")
        record(f"{cls.name}_static_residual", worst_res)
        record(f"{cls.name}_static_unique_max_dev_m", max(worst_rest, worst_other))
        record(f"{cls.name}_static_kicked_max_dev_m", worst_kick)


# ------------------------------------------------------------------------ 4. workspace
def workspace(cls, n: int, seed: int = 0) -> np.ndarray:
    arm = cls()
    rng = np.random.default_rng(seed)
    tips = [arm.static_tip(disk_couples(arm, rng, edge=(i % 3 == 0),
                                        scale=rng.uniform() if i % 3 == 2 else 1.0))
            for i in range(n)]
    tips.append(arm.static_tip(aligned(arm)))
    tips.append(arm.static_tip(np.zeros(arm.n_u)))
    return np.array(tips)


def rho_z(p: np.ndarray) -> np.ndarray:
    return np.stack([np.hypot(p[..., 0], p[..., 1]), p[..., 2]], axis=-1)


def aligned_polar(arm, magnitude: float) -> float:
    """Tip polar angle [rad] under aligned binormal couples ``magnitude`` (no clipping)."""
    rod = arm._rod
    c = np.zeros((3, arm.n_elem))
    for e in arm.couple_elements:
        c[1, e] += magnitude
    _, _, x, ok = _static_sweep(c, np.ascontiguousarray(rod.bend_matrix),
                                rod.rest_voronoi_lengths, rod.rest_lengths,
                                arm._fixed_dir, arm._fixed_pos)
    tip = x[:, -1]
    return math.atan2(math.hypot(tip[0], tip[1]), tip[2])


def bound_for_polar(cls, polar: float) -> float:
    arm = cls()
    lo, hi = 0.0, arm.torque_limit
    while aligned_polar(arm, hi) < polar:
        lo, hi = hi, 2 * hi
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if aligned_polar(arm, mid) < polar else (lo, mid)
    return hi


def section_workspace(n: int, clouds, tracks):
    print(f"\n== 4. reachable static workspace ({n} random constant inputs per arm)")
    for cls, task in ((ShortArm, Trifolium()), (LongArm, Spiral())):
        w0 = time.perf_counter()
        tips = workspace(cls, n)
        rz = rho_z(tips)
        tree = cKDTree(rz)
        spacing = float(np.median(tree.query(rz, k=2)[0][:, 1]))
        L = cls.spec.length
        polar = np.arctan2(rz[:, 0], rz[:, 1])
        dist = np.linalg.norm(tips, axis=1)
        print(f"{cls.name:10s} ({time.perf_counter() - w0:.1f} s) z in [{rz[:, 1].min():.3f}, "
              f"{rz[:, 1].max():.3f}] m (height span {np.ptp(rz[:, 1]):.3f} m), radial reach "
              f"{rz[:, 0].max():.3f} m (radial span {2 * rz[:, 0].max():.3f} m), polar angle "
              f"<= {math.degrees(polar.max()):.1f} deg, |tip| in [{dist.min() / L:.4f}, "
              f"{dist.max() / L:.4f}] L; sample spacing in (rho, z) {spacing * 1e3:.1f} mm")
        record(f"{cls.name}_ws_z_min_m", rz[:, 1].min())
        record(f"{cls.name}_ws_z_max_m", rz[:, 1].max())
        record(f"{cls.name}_ws_height_span_m", np.ptp(rz[:, 1]))
        record(f"{cls.name}_ws_radial_reach_m", rz[:, 0].max())
        record(f"{cls.name}_ws_radial_span_m", 2 * rz[:, 0].max())
        record(f"{cls.name}_ws_max_polar_deg", math.degrees(polar.max()))
        # the paper's track against it
        t, g = task.samples(4001)
        d = tree.query(rho_z(g))[0]
        tube = task.tube_radius
        track_polar = float(np.max(np.arctan2(np.hypot(g[:, 0], g[:, 1]), g[:, 2])))
        need = bound_for_polar(cls, track_polar)
        print(f"  {task.name}: track rho <= {np.hypot(g[:, 0], g[:, 1]).max():.3f} m, z >= "
              f"{g[:, 2].min():.3f} m, polar <= {math.degrees(track_polar):.1f} deg; distance "
              f"from the reachable set: max {d.max():.3f} m, mean {d.mean():.3f} m; "
              f"{100 * np.mean(d > tube):.0f}% of the time farther than the tube "
              f"({tube:.3f} m), {100 * np.mean(d > 0.01):.0f}% farther than 1 cm. Aligned "
              f"couples reach its largest polar angle at {need:.1f} N m per point "
              f"(bound {cls.spec.torque_limit:g} N m)")
        record(f"{task.name}_ws_max_dist_m", d.max())
        record(f"{task.name}_ws_mean_dist_m", d.mean())
        record(f"{task.name}_ws_frac_beyond_tube", np.mean(d > tube))
        record(f"{task.name}_bound_needed_nm", need)
        clouds[cls.name] = (tips, tree, spacing)
        tracks[cls.name] = (task, g, d)


# ------------------------------------------------------------------------ 5. PerlinCap
def cap_polar_limit(tree, R: float, tol: float) -> float:
    phi = np.linspace(0.0, 1.2, 1201)
    arc = np.stack([R * np.sin(phi), R * np.cos(phi)], axis=1)
    d = tree.query(arc)[0]
    bad = np.nonzero(d > tol)[0]
    if not len(bad):
        return float(phi[-1])
    return float(phi[bad[0] - 1]) if bad[0] > 0 else 0.0


def feedforward(cls, task: PerlinCap, speeds, n_path: int = 120):
    """Quasi-static feed-forward on the dynamic arm: the static inverse of the target,
    played open loop. Returns {speed: (rms, max, fraction within the tube)} and the
    static inverse's own largest error."""
    arm = cls()
    s = np.linspace(0.0, 1.0, n_path)
    u, us, static_err = None, [], 0.0
    for si in s:
        z = task(si * task.duration)
        u = arm.static_input(z, u)
        us.append(u)
        static_err = max(static_err, float(np.linalg.norm(arm.static_tip(u) - z)))
    us = np.array(us)
    out = {}
    for v in speeds:
        t_task = PerlinCap(task.seed, sphere_radius=task.sphere_radius,
                           max_polar=task.max_polar, speed=v, n_cells=task.n_cells)
        arm.reset()
        n = int(round(t_task.duration / arm.dt))
        t_end = arm.dt * np.arange(1, n + 1)              # the end of each step
        frac = np.minimum(1.0, t_end / t_task.duration)
        U = np.stack([np.interp(frac, s, us[:, j]) for j in range(arm.n_u)], axis=-1)
        tips = arm.record(U)[1:, :arm.n_w]
        err = np.linalg.norm(tips - t_task(t_end), axis=-1)
        out[v] = (float(np.sqrt(np.mean(err ** 2))), float(err.max()),
                  float(np.mean(err <= t_task.tube_radius)), t_task.tube_radius, t_task.duration)
    return out, static_err


def section_cap(clouds, caps, tol: float, speeds_by_arm, seeds):
    print(f"\n== 5. reachable random targets (PerlinCap): the cap within {tol * 100:.1f} cm of the "
          "reachable set")
    for cls in (ShortArm, LongArm):
        tips, tree, spacing = clouds[cls.name]
        L = cls.spec.length
        # sphere radii that start within tol / 2 of the rest tip; keep the largest cap
        limits = {L - d: cap_polar_limit(tree, L - d, tol) for d in (0.0, 0.25 * tol, 0.5 * tol)}
        R = max(limits, key=lambda r: (limits[r], r))
        phi_lim = limits[R]
        max_polar = round(0.9 * phi_lim, 3)
        print(f"{cls.name:10s} polar limit of the arc of radius R: "
              + ", ".join(f"R = {r:.4g} m: {v:.3f} rad" for r, v in limits.items()))
        print(f"  recommended sphere_radius = {R:.4g} m, max_polar = {max_polar:.3f} rad "
              f"({math.degrees(max_polar):.1f} deg, 0.9 of the limit)")
        record(f"{cls.name}_cap_sphere_radius_m", R)
        record(f"{cls.name}_cap_polar_limit_rad", phi_lim)
        record(f"{cls.name}_cap_max_polar_rad", max_polar)
        caps[cls.name] = (R, max_polar)
        speeds = speeds_by_arm[cls.name]
        table = {v: [] for v in speeds}
        worst_static = 0.0
        for seed in seeds:
            task = PerlinCap(seed, sphere_radius=R, max_polar=max_polar, speed=speeds[0])
            res, static_err = feedforward(cls, task, speeds)
            worst_static = max(worst_static, static_err)
            for v in speeds:
                table[v].append(res[v])
        print(f"  static inverse error on the caps (seeds {list(seeds)}): <= {worst_static * 1e3:.1f} mm")
        record(f"{cls.name}_cap_static_inverse_max_err_m", worst_static)
        print("  quasi-static feed-forward (open loop) on the dynamic arm:")
        print(f"  {'speed [m/s]':>11s} {'duration [s]':>12s} {'tube [m]':>8s} {'ff RMS [m]':>10s} "
              f"{'ff max [m]':>10s} {'in tube':>8s}")
        good = []
        for v in speeds:
            rows = np.array(table[v])
            print(f"  {v:11.3f} {rows[:, 4].mean():12.1f} {rows[:, 3].mean():8.3f} "
                  f"{rows[:, 0].mean():10.4f} {rows[:, 1].max():10.4f} {100 * rows[:, 2].mean():7.0f}%")
            key = f"{cls.name}_cap_ff_v{v:g}".replace(".", "p")
            record(f"{key}_rms_m", rows[:, 0].mean())
            record(f"{key}_in_tube", rows[:, 2].mean())
            if rows[:, 2].mean() >= 0.95:
                good.append(v)
        speed = max(good) if good else min(speeds)
        print(f"  recommended speed = {speed:g} m/s (the fastest tested at which feed-forward alone "
              "keeps the tip in the tube >= 95% of the time)")
        record(f"{cls.name}_cap_speed_mps", speed)


# -------------------------------------------------------------------------- figures
def figure_workspace(clouds, tracks, caps, path: Path) -> None:
    fig, axes = plt.subplots(2, 3, figsize=(16, 9.5))
    for row, cls in enumerate((ShortArm, LongArm)):
        tips, tree, _ = clouds[cls.name]
        task, g, d = tracks[cls.name]
        L = cls.spec.length
        ax = axes[row, 0]
        ax.scatter(tips[:, 0], tips[:, 1], s=2, c="0.6", label="static tips (random constant couples)")
        sc = ax.scatter(g[::10, 0], g[::10, 1], s=4, c=d[::10], cmap="magma_r",
                        label=f"{task.name} (colour: distance to workspace [m])")
        fig.colorbar(sc, ax=ax, shrink=0.8)
        R, max_polar = caps[cls.name]
        cap = PerlinCap(0, sphere_radius=R, max_polar=max_polar)
        _, cg = cap.samples(2001)
        ax.plot(cg[:, 0], cg[:, 1], "C2-", lw=1, label=f"PerlinCap seed 0 (R {R:.4g}, max_polar {max_polar:.2f})")
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"{cls.name}: top view")
        ax.legend(fontsize=7, loc="upper right")
        ax = axes[row, 1]
        rz = rho_z(tips)
        ax.scatter(rz[:, 0], rz[:, 1], s=2, c="0.6", label="reachable static tips")
        grz = rho_z(g)
        ax.plot(grz[:, 0], grz[:, 1], "k:", lw=1, label=task.name)
        phi = np.linspace(0, max_polar, 100)
        ax.plot(R * np.sin(phi), R * np.cos(phi), "C2-", lw=2, label="recommended cap")
        ax.set_xlabel("radial distance rho [m]")
        ax.set_ylabel("height z [m]")
        ax.set_title(f"{cls.name}: (rho, z) section; reach {rz[:, 0].max():.2f} m, "
                     f"z {rz[:, 1].min():.2f}..{rz[:, 1].max():.2f} m")
        ax.legend(fontsize=7)
        ax.set_aspect("equal")
        ax = axes[row, 2]
        sc = ax.scatter(rz[:, 0], rz[:, 1] - L, s=2, c=np.linalg.norm(tips, axis=1) / L,
                        cmap="viridis", label="reachable static tips (colour: |tip| / L)")
        fig.colorbar(sc, ax=ax, shrink=0.8)
        ax.plot(R * np.sin(phi), R * np.cos(phi) - L, "C2-", lw=2, label="recommended cap")
        m = grz[:, 0] <= 1.1 * rz[:, 0].max()
        ax.plot(grz[m, 0], grz[m, 1] - L, "k:", lw=1, label=task.name)
        ax.set_xlabel("rho [m]")
        ax.set_ylabel("z - L [m]")
        ax.set_title(f"{cls.name}: the same, zoomed (stretched vertically)")
        ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figure_dynamics(series, path: Path) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(10, 6))
    for row, cls in enumerate((ShortArm, LongArm)):
        t, x = series[cls.name]["vibration"]
        axes[row, 0].plot(t, x * 1e3)
        axes[row, 0].set_title(f"{cls.name}: undamped free vibration, n_elem 20")
        axes[row, 0].set_xlabel("t [s]")
        axes[row, 0].set_ylabel("tip x [mm]")
        t, d = series[cls.name]["settling"]
        axes[row, 1].semilogy(t, d / d[0])
        axes[row, 1].axhline(0.01, color="k", lw=0.8, ls="--")
        axes[row, 1].set_title(f"{cls.name}: release from maximal bend (damped)")
        axes[row, 1].set_xlabel("t [s]")
        axes[row, 1].set_ylabel("|tip - rest| / initial")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=3000, help="workspace samples per arm")
    p.add_argument("--unique", type=int, default=4, help="random inputs for the statics check")
    p.add_argument("--cap-tol", type=float, default=0.01, help="cap distance tolerance [m]")
    p.add_argument("--quick", action="store_true", help="fewer samples, one cap seed")
    args = p.parse_args(argv)
    if args.quick:
        args.samples, args.unique = 600, 1
    seeds = (0,) if args.quick else (0, 1, 2)
    speeds = {"short_arm": (0.05, 0.1, 0.2, 0.4), "long_arm": (0.025, 0.05, 0.1, 0.2)}
    FIGURES.mkdir(parents=True, exist_ok=True)
    w0 = time.perf_counter()
    series = {"short_arm": {}, "long_arm": {}}
    clouds, tracks, caps = {}, {}, {}
    section_frequency(series)
    section_settling(series)
    section_unique(args.unique)
    section_workspace(args.samples, clouds, tracks)
    section_cap(clouds, caps, args.cap_tol, speeds, seeds)
    figure_workspace(clouds, tracks, caps, FIGURES / "arm_workspace.png")
    figure_dynamics(series, FIGURES / "arm_dynamics.png")
    print(f"\nfigures: {FIGURES / 'arm_workspace.png'}, {FIGURES / 'arm_dynamics.png'} "
          f"({time.perf_counter() - w0:.0f} s in all)")
    for k, v in RESULTS.items():
        print(f"{k}={v:.4g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
