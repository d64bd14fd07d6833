"""Validation of the soft arms: frequency, settling, statics, reachable workspace.

Prints every measurement, writes two figures and ends with ``name=value`` lines:

1. Undamped first bending frequency from a tip time series (zero crossings of x(t)
   after release from a small tip-force-like static bend, 6 periods) at n_elem 20 and
   50, against Euler-Bernoulli (f1 = 1.8751^2 / (2 pi) sqrt(EI / (rho A L^4))).
2. 1% settling time of the tip after release from the static state under aligned
   couples (all points binormal at the paper's bound, 15 / 3 N m, and at the calibrated
   one, 45 / 20 N m), n_elem 20, damped.
3. Static states: the static solve (sweep) against settling from rest, from another
   arm's equilibrium and from a kicked equilibrium (random node velocities 0.5 m/s),
   for ``--unique`` random constant inputs (uniform in the input box).
The static workspace against the tracks, the couple bound's calibration and the random
caps: ``benchmarks/arm_workspace.py``.

Figure: benchmarks/figures/arm_dynamics.png (free vibration and settling series).
Usage: python benchmarks/arm_validation.py [--unique K] [--quick]
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from assm_gym.robots.arm import LongArm, ShortArm, free_vibration  # noqa: E402

FIGURES = Path(__file__).resolve().parent / "figures"
RESULTS: dict[str, float] = {}


def record(name: str, value: float) -> None:
    RESULTS[name] = float(value)


def box_couples(arm, rng, corner=False) -> np.ndarray:
    """Random couples [N m]: uniform in the input box, or on a random corner of it."""
    u = rng.uniform(-1.0, 1.0, arm.n_u)
    return arm.torque_limit * (np.sign(u) if corner else u)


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
    print("\n== 2. 1% settling after release from the static state under aligned couples")
    for cls, t_end in ((ShortArm, 6.0), (LongArm, 30.0)):
        arm = cls()
        for tag, bound in (("_seed_bound", arm.spec.seed_torque_limit), ("", arm.torque_limit)):
            ts, t, d = settling(cls, aligned(arm, bound), t_end)
            print(f"{cls.name:10s} couples {bound:g} N m: initial tip offset {d[0]:.3f} m, "
                  f"1% settling time {ts:.2f} s")
            record(f"{cls.name}_settling_1pct{tag}_s", ts)
            if not tag:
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
            u = box_couples(arm, rng)
            x = arm.equilibrium(u)
            worst_res = max(worst_res, arm.static_residual(u, x))
            target = arm.static_tip(u)
            arm.reset()
            arm.settle(u, tol=1e-8)
            worst_rest = max(worst_rest, np.linalg.norm(arm.tip() - target))
            arm.state = arm.equilibrium(box_couples(arm, rng, corner=True))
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


# -------------------------------------------------------------------------- figure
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
    p.add_argument("--unique", type=int, default=4, help="random inputs for the statics check")
    p.add_argument("--quick", action="store_true", help="fewer samples, one cap seed")
    args = p.parse_args(argv)
    if args.quick:
        args.unique = 1
    FIGURES.mkdir(parents=True, exist_ok=True)
    w0 = time.perf_counter()
    series = {"short_arm": {}, "long_arm": {}}
    section_frequency(series)
    section_settling(series)
    section_unique(args.unique)
    figure_dynamics(series, FIGURES / "arm_dynamics.png")
    print(f"\nfigure: {FIGURES / 'arm_dynamics.png'} "
          f"({time.perf_counter() - w0:.0f} s in all)")
    for k, v in RESULTS.items():
        print(f"{k}={v:.4g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
