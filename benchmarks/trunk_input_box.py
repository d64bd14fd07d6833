"""Does the FE trunk hold its whole input box? Statics, dynamics and the static workspace.

    python benchmarks/trunk_input_box.py --n-jobs 2     # 10-20 min on 2 cores (shipped trunk)
    python benchmarks/trunk_input_box.py --no-barrier   # the trunk without the volume barrier
    python benchmarks/trunk_input_box.py --quick        # a few of each, for a smoke run

Statics: the equilibrium (``Trunk.equilibrium``, from rest, with its dynamic relaxation
before Newton to the same residual tolerance) of every single cable, pair
and triple of cables at 800 mN (92 inputs) and of ``--n-random`` inputs drawn uniformly in
the box [0, 800]^8 mN: a failure is a static solve that does not converge or ends with a
tet of det F <= 0. Dynamics: ``--n-steps`` step responses from rest to random corners of
the box (each cable 0 or 800 mN), ``--step-seconds`` long, and ``--n-sequences`` random
input sequences of ``--seq-seconds`` switching every 0.1 s, uniform over the box: a
failure is a ``SimulationDiverged``, a non-finite tip or a tet left inverted at the end.
Printed: the smallest det F of each part, the worst inputs (the fast test's corners come
from these), the halved control steps (``Trunk.n_halvings``). The static part is stored in
``benchmarks/results/trunk_input_box_statics.npz`` (inputs, convergence, det F, tips).

Static workspace: the static tips of all those inputs (a cloud), against the five trunk
tracks (``--samples`` points each, equally spaced in time): a track point's distance to
the workspace is its distance to the nearest static tip, refined where that is above the
track's tube radius: the input that the first-order static maps of the nearest static tips
(the analytic static Jacobian) put nearest to it within the box, checked by its own
equilibrium. Every distance is that of a true static tip, an upper bound, so the shares
within the tube are lower bounds. Figure:
``benchmarks/figures/trunk_static_workspace.png``. Ends with name=value lines.
"""
from __future__ import annotations

import argparse
import itertools
import os
import time
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402
from joblib import Parallel, delayed  # noqa: E402
from scipy.optimize import lsq_linear  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402
from tqdm import tqdm  # noqa: E402

from controllers.cli import workers  # noqa: E402

HERE = Path(__file__).resolve().parent
U_MAX = 800.0
RELAX_STEPS = 60      # Trunk.equilibrium's dynamic relaxation before Newton (3-7x faster)
TRACKS = ("figure8", "spherical_random", "spherical_random_fast", "pacman", "pacman_obstacles")


def corner_inputs(k_max: int = 3) -> np.ndarray:
    """Every set of 1..k_max cables at 800 mN, the others at 0 (92 inputs for k_max = 3)."""
    rows = []
    for k in range(1, k_max + 1):
        for idx in itertools.combinations(range(8), k):
            u = np.zeros(8)
            u[list(idx)] = U_MAX
            rows.append(u)
    return np.array(rows)


def _trunk(barrier: bool):
    from assm_gym.robots.trunk import Trunk
    return Trunk() if barrier else Trunk(barrier=None)


def _statics(U: np.ndarray, barrier: bool) -> list[tuple]:
    """(converged, min det F, tip [mm], static Jacobian d tip / du (3, 8) [mm/mN], error)
    of each input's equilibrium from rest."""
    t = _trunk(barrier)
    out = []
    for u in U:
        try:
            state = t.equilibrium(u, relax_steps=RELAX_STEPS)
            t.state = state
            out.append((True, t.min_volume_ratio(), t.tip(), t.static_jacobian(u, state), ""))
        except Exception as e:     # a failed solve is what this counts
            out.append((False, np.nan, np.full(3, np.nan), np.full((3, 8), np.nan),
                        f"{type(e).__name__}: {e}"))
    return out


def _static_tips(U: np.ndarray, barrier: bool) -> list[np.ndarray]:
    """The static tip [mm] of each input (NaN where the solve fails)."""
    return [r[2] for r in _statics(U, barrier)]


def _dynamics(U_seqs: np.ndarray, barrier: bool) -> list[tuple[bool, float, int, str]]:
    """(held, min det F over the run, halved steps, error) of each input sequence
    (steps, 8) [mN], one control step per row, from rest."""
    from assm_gym.robots import SimulationDiverged
    from assm_gym.robots.trunk import fem
    t = _trunk(barrier)
    out = []
    for U in U_seqs:
        t.reset()
        t.n_halvings = 0
        jmin, err = np.inf, ""
        try:
            for u in U:
                t.step(u)
                jmin = min(jmin, fem.min_det(t.x, t.tets, t.g))
            ok = bool(np.all(np.isfinite(t.tip())) and t.min_volume_ratio() > 0)
        except SimulationDiverged as e:
            ok, err = False, str(e)
        out.append((ok, jmin, t.n_halvings, err))
    return out


def _chunks(a, n):
    return [c for c in np.array_split(np.arange(len(a)), n) if len(c)]


def run_parallel(fn, items, barrier, n_jobs, desc):
    idx = _chunks(items, max(1, min(len(items), 4 * n_jobs)))
    res = Parallel(n_jobs=n_jobs)(delayed(fn)(items[i], barrier)
                                  for i in tqdm(idx, desc=desc, unit="chunk"))
    return [r for chunk in res for r in chunk]


def workspace(U, tips, jacs, barrier, n_samples, n_jobs, plot=True, k_near=4):
    """Per track: the share of its points within its tube of the static workspace and
    the largest distance [mm]; draws the figure. A point farther than its tube from every
    static tip of the cloud is projected on the first-order static map of its ``k_near``
    nearest static tips (bounded least squares over the box, d tip / du analytic), and the
    best of those inputs is checked by its own equilibrium: the distance kept is that true
    static tip's, so it is an upper bound."""
    from assm_gym.tasks import make_task
    ok = np.all(np.isfinite(tips), axis=1)
    U, tips, jacs = U[ok], tips[ok], jacs[ok]
    tree = cKDTree(tips)
    results = {}
    for name in TRACKS:
        task = make_task(name)
        P = np.asarray(task(np.linspace(0.0, task.duration, n_samples)))
        d = tree.query(P)[0]
        far = np.flatnonzero(d > task.tube_radius)
        cand = []
        for k in far:
            best = (np.inf, None)
            for i in np.atleast_1d(tree.query(P[k], k=k_near)[1]):
                du = lsq_linear(jacs[i], P[k] - tips[i], bounds=(-U[i], U_MAX - U[i])).x
                pred = np.linalg.norm(tips[i] + jacs[i] @ du - P[k])
                if pred < best[0]:
                    best = (pred, np.clip(U[i] + du, 0.0, U_MAX))
            cand.append(best[1])
        if far.size:
            new = run_parallel(_static_tips, np.array(cand), barrier, n_jobs, f"workspace {name}")
            d[far] = np.minimum(d[far], np.linalg.norm(np.array(new) - P[far], axis=1))
        results[name] = (task, P, d)
        print(f"{name}: tube {task.tube_radius:.2f} mm, share within it "
              f"{np.mean(d <= task.tube_radius):.3f}, max distance {np.nanmax(d):.2f} mm, "
              f"{far.size} of {len(P)} points projected")
    if plot:
        _plot(tips, results)
    return results


def _plot(tips, results):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.5))
    for ax, (a, b, la, lb) in zip(axes, ((0, 1, "x [mm]", "y [mm]"), (0, 2, "x [mm]", "z [mm]"))):
        ax.scatter(tips[:, a], tips[:, b], s=4, c="0.7", label="static tips (the box)")
        for name, (task, P, d) in results.items():
            ax.plot(P[:, a], P[:, b], lw=1.2, label=f"{name} ({np.mean(d <= task.tube_radius):.0%} in tube)")
        ax.set_xlabel(la)
        ax.set_ylabel(lb)
        ax.set_aspect("equal")
    axes[0].legend(fontsize=7, loc="upper left")
    fig.suptitle("FE trunk: static workspace over the input box [0, 800]^8 mN and the tracks")
    fig.tight_layout()
    out = HERE / "figures" / "trunk_static_workspace.png"
    tmp = out.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, out)
    plt.close(fig)
    print(f"figure: {out.relative_to(HERE.parent)}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-random", type=int, default=500, help="uniform static inputs (default 500)")
    ap.add_argument("--n-steps", type=int, default=200, help="step responses to corners (default 200)")
    ap.add_argument("--n-sequences", type=int, default=200,
                    help="random switching input sequences (default 200)")
    ap.add_argument("--step-seconds", type=float, default=2.0,
                    help="length of a step response [s] (default 2)")
    ap.add_argument("--seq-seconds", type=float, default=5.0,
                    help="length of a random sequence [s] (default 5)")
    ap.add_argument("--samples", type=int, default=40, help="points per track (default 40)")
    ap.add_argument("--seed", type=int, default=0, help="draws of the inputs (default 0)")
    ap.add_argument("--n-jobs", type=workers, default=1, help="worker processes (default 1)")
    ap.add_argument("--no-barrier", action="store_true",
                    help="the trunk without its volume barrier (the material before it)")
    ap.add_argument("--reuse-statics", action="store_true",
                    help="read the static part from its results file when its inputs match")
    ap.add_argument("--no-workspace", action="store_true", help="skip the static workspace")
    ap.add_argument("--quick", action="store_true",
                    help="6 corners, 10 random statics, 10 steps, 10 sequences, 20 track points")
    a = ap.parse_args(argv)
    if a.quick:
        a.n_random, a.n_steps, a.n_sequences, a.samples = 10, 10, 10, 20
    barrier = not a.no_barrier
    rng = np.random.default_rng(a.seed)
    t0 = time.time()

    corners = corner_inputs()
    if a.quick:
        corners = corners[rng.choice(len(corners), 6, replace=False)]
    U = np.vstack([corners, rng.uniform(0.0, U_MAX, (a.n_random, 8))])
    cache = HERE / "results" / f"trunk_input_box_statics{'' if barrier else '_no_barrier'}.npz"
    if a.reuse_statics and cache.is_file() and np.array_equal(np.load(cache)["U"], U):
        z = np.load(cache)
        conv, jst, tips, jacs = z["converged"], z["min_det_F"], z["tips"], z["jacobians"]
        errors = [""] * len(U)
        print(f"statics: reused {cache.relative_to(HERE.parent)}")
    else:
        st = run_parallel(_statics, U, barrier, a.n_jobs, "statics")
        conv = np.array([s[0] for s in st])
        jst = np.array([s[1] for s in st])
        tips = np.array([s[2] for s in st])
        jacs = np.array([s[3] for s in st])
        errors = [s[4] for s in st]
        if not a.quick:
            tmp = cache.with_suffix(".tmp.npz")
            np.savez(tmp, U=U, converged=conv, min_det_F=jst, tips=tips, jacobians=jacs)
            os.replace(tmp, cache)
    failed = ~conv | ~(jst > 0)
    print(f"statics: {len(U)} inputs ({len(corners)} corners), {failed.sum()} failed; "
          f"min det F {np.nanmin(jst):.3f}")
    for k in np.argsort(np.where(np.isfinite(jst), jst, -np.inf))[:5]:
        print(f"  det F {jst[k]:.3f} at u = {np.array2string(U[k], precision=0)} "
              f"{errors[k][:80]}")

    n_step, n_seq = round(a.step_seconds / 0.01), round(a.seq_seconds / 0.01)
    step_U = rng.integers(0, 2, (a.n_steps, 8)) * U_MAX
    seqs = [np.repeat(step_U[i][None], n_step, axis=0) for i in range(a.n_steps)]
    for _ in range(a.n_sequences):
        seqs.append(np.repeat(rng.uniform(0.0, U_MAX, (n_seq // 10 + 1, 8)), 10, axis=0)[:n_seq])
    dyn = []
    for group, desc in ((seqs[:a.n_steps], "step responses"), (seqs[a.n_steps:], "sequences")):
        dyn += run_parallel(_dynamics, np.stack(group), barrier, a.n_jobs, desc)
    held = np.array([d[0] for d in dyn])
    jdyn = np.array([d[1] for d in dyn])
    halv = np.array([d[2] for d in dyn])
    dyn_fail = int((~held).sum())
    print(f"dynamics: {len(dyn)} runs ({a.n_steps} step responses of {a.step_seconds:g} s, "
          f"{a.n_sequences} sequences of {a.seq_seconds:g} s), {dyn_fail} failed; "
          f"min det F {np.min(jdyn):.3f}; halved control steps {halv.sum()}")
    _, first = np.unique(step_U, axis=0, return_index=True)
    worst = first[np.argsort(jdyn[first])][:3]
    for k in worst:
        print(f"  step to u = {np.array2string(step_U[k], precision=0)}: min det F {jdyn[k]:.3f}")
    for d in dyn:
        if not d[0]:
            print(f"  failed: {d[3][:100]}")

    shares = {}
    if not a.no_workspace:
        res = workspace(U, tips, jacs, barrier, a.samples, a.n_jobs, plot=barrier and not a.quick)
        shares = {n: float(np.mean(d <= task.tube_radius)) for n, (task, _, d) in res.items()}
    print(f"wall time {time.time() - t0:.0f} s")
    print(f"static_failures={int(failed.sum())}")
    print(f"static_min_det_F={np.nanmin(jst):.4f}")
    print(f"dynamic_failures={dyn_fail}")
    print(f"dynamic_min_det_F={np.min(jdyn):.4f}")
    print(f"halved_steps={int(halv.sum())}")
    for n, s in shares.items():
        print(f"workspace_share_{n}={s:.3f}")


if __name__ == "__main__":
    main()
