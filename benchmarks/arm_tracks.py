"""Zero input and the quasi-static PD reference on the arms' tracks, at the calibrated bound.

For each arm env (the paper's track and the random-target task, seed 0) runs
``controllers.ZeroInput()`` and ``controllers.QuasiStaticPD()`` (privileged: it inverts
the simulator's statics) through ``controllers.run_episode`` and prints ISE, normalised
ISE, RMSE, tube fraction (the paper's: distance to the nearest track point) and the
synchronous tube fraction, then writes benchmarks/figures/arm_tracks.png (tip paths
against the tracks, top view and (rho, z)) and ends with ``name=value`` lines.

Usage: python benchmarks/arm_tracks.py [--envs ID ...]  (about 1 min on one core)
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

from controllers import QuasiStaticPD, ZeroInput, run_episode  # noqa: E402

FIGURES = Path(__file__).resolve().parent / "figures"
ENVS = ("ShortArm-Trifolium-v0", "LongArm-Spiral-v0", "ShortArm-Random-v0", "LongArm-Random-v0")
KEYS = ("ise", "normalised_ise", "rmse", "tube_fraction", "sync_tube_fraction")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--envs", nargs="*", default=list(ENVS))
    a = ap.parse_args()
    FIGURES.mkdir(exist_ok=True)
    results, headline = {}, {}
    print(f"{'env':24s} {'controller':16s} " + " ".join(f"{k:>18s}" for k in KEYS) + f" {'clipped':>8s} {'wall [s]':>8s}")
    for env in a.envs:
        for ctrl in (ZeroInput(), QuasiStaticPD()):
            w0 = time.perf_counter()
            res = run_episode(ctrl, f"assm_gym/{env}", seed=0)
            m = res.metrics
            results[(env, ctrl.name)] = res
            print(f"{env:24s} {ctrl.name:16s} " + " ".join(f"{m[k]:18.4g}" for k in KEYS)
                  + f" {m['n_clipped']:8d} {time.perf_counter() - w0:8.1f}", flush=True)
            tag = f"{env.split('-')[0].lower()}_{env.split('-')[1].lower()}_{ctrl.name.replace('-', '_')}"
            headline[f"{tag}_ise"] = m["ise"]
            headline[f"{tag}_tube_fraction"] = m["tube_fraction"]
    fig, axes = plt.subplots(2, len(a.envs), figsize=(4.2 * len(a.envs), 8.4), squeeze=False)
    for j, env in enumerate(a.envs):
        ref = results[(env, "quasi-static-pd")]
        g = ref.task.samples(4001)[1]
        for row, (f, lab) in enumerate((((0, 1), ("x [m]", "y [m]")), ((None, 2), ("rho [m]", "z [m]")))):
            ax = axes[row, j]

            def proj(p):
                p = np.asarray(p)
                if f[0] is None:
                    return np.hypot(p[:, 0], p[:, 1]), p[:, 2]
                return p[:, f[0]], p[:, f[1]]

            ax.plot(*proj(g), "k-", lw=2.5, alpha=0.25, label=f"{ref.task.name} track")
            for name, c in (("zero-input", "C7"), ("quasi-static-pd", "C0")):
                r = results[(env, name)]
                ax.plot(*proj(r.tips), color=c, lw=1,
                        label=f"{name}: tube {100 * r.metrics['tube_fraction']:.0f}%")
            ax.set_xlabel(lab[0])
            ax.set_ylabel(lab[1])
            ax.set_aspect("equal")
            ax.set_title(env if row == 0 else f"{env}: (rho, z)", fontsize=9)
            ax.legend(fontsize=7)
    fig.tight_layout()
    path = FIGURES / "arm_tracks.png"
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    os.replace(tmp, path)
    print(f"figure: {path}")
    for k, v in headline.items():
        print(f"{k}={v:.4g}")


if __name__ == "__main__":
    main()
