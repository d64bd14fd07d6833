"""Validation figures of the soft trunk simulator (docs/robots.md, "The soft trunk").

Prints, for the default trunk: the gravity sag; the linearised spectrum at the rest
state (continuous: M, C = a M + b K_w and the consistent tangent; discrete: the
finite-difference Jacobian of the implicit step, log(z)/dt), with and without
gravity; the notch-free cylinder against Euler-Bernoulli (+ Timoshenko shear) on the
shipped cross-section and three finer ones, and the trunk's lateral tip compliance without
gravity against an independent FE library (scikit-fem, quadratic tets) on refined meshes
(saved to benchmarks/figures/trunk_stiffness.png); the static bowl of inputs drawn from {0, 150, 350} (saved to
benchmarks/figures/trunk_workspace.png); a free decay and its spectrum (saved to
benchmarks/figures/trunk_free_decay.png); determinism and bad-input checks. Ends
with name=value lines.

    python benchmarks/trunk_validation.py [--n-static 100] [--seed 0]
"""
from __future__ import annotations

import argparse
import os
import time

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

FIG = os.path.join(os.path.dirname(os.path.abspath(__file__)), "figures")


def discrete_spectrum(robot, k=6):
    """Eigenvalues log(z)/dt of the step map's Jacobian at the rest state with
    the largest |z| (the slowest modes), by ARPACK on finite differences."""
    from scipy.sparse.linalg import LinearOperator, eigs
    robot.reset()
    rest = robot.state
    n3, nf = 3 * robot.n_nodes, robot.n_free
    free = robot.free_dofs
    idx = np.concatenate([free, n3 + free])
    eps = 1e-4

    def phi(w):
        s = rest.copy()
        s[idx] += w
        robot.state = s
        robot.step(np.zeros(robot.n_u))
        return robot.state[idx]

    def mv(w):
        w = np.real(w)
        scale = eps / max(np.abs(w).max(), 1e-300)
        return (phi(scale * w) - phi(-scale * w)) / (2 * scale)

    op = LinearOperator((2 * nf, 2 * nf), matvec=mv, dtype=float)
    with robot.preserved():
        z = eigs(op, k=k, which="LM", ncv=40, return_eigenvectors=False, tol=1e-8)
    lam = np.log(z.astype(complex)) / robot.dt
    return lam[np.argsort(-np.abs(z))]


def pair(vals):
    """The bending pair (Im > 0) of a spectrum: mean real and imaginary parts."""
    v = vals[vals.imag > 1.0]
    v = v[np.argsort(np.abs(v))][:2]
    return v, float(v.real.mean()), float(v.imag.mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-static", type=int, default=100,
                    help="static states for the bowl (default 100, as the paper)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the bowl's inputs")
    ap.add_argument("--skip-cylinder", action="store_true",
                    help="skip the stiffness checks (their finest meshes are slow)")
    args = ap.parse_args()
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from assm_gym.robots import SimulationDiverged
    from assm_gym.robots.trunk import Trunk
    out = {}
    robot = Trunk()
    m = robot.mesh
    print(f"mesh: {m.n_nodes} nodes, {len(m.tets)} tets, {len(m.layer_s)} layers of "
          f"{m.nodes_per_layer}, {robot.n_fixed} clamped nodes, n = {6 * m.n_nodes}")

    # -- gravity sag --------------------------------------------------------------
    rest = robot.state
    n = robot.tip_node
    sag = rest[3 * n:3 * n + 3] - m.nodes[n]
    print(f"gravity sag of the tip node: {np.round(sag, 4)} mm "
          f"(reference FE model: about 1.5 mm)")
    out["trunk_sag_mm"] = -sag[2]

    # -- spectrum -------------------------------------------------------------------
    t0 = time.time()
    ev = robot.linear_spectrum(k=2, sigma=11j)
    nog = Trunk(gravity=0.0)
    ev0 = nog.linear_spectrum(k=2, sigma=6j)
    _, re, im = pair(ev)
    _, re0, im0 = pair(ev0)
    print(f"continuous spectrum, bending pair: {np.round(ev, 3)}  "
          f"(paper -1.58+-10.88i, -1.77+-11.04i; reference FE -1.5+-10.2i)")
    print(f"  without gravity: {np.round(ev0, 3)}  (docs/robots.md: the reference FE model is near 5 rad/s)")
    slow = robot.linear_spectrum(k=6, sigma=-15.0)
    print(f"  near -15 (the overdamped branch; paper: a real -19.5): {np.round(np.sort_complex(slow), 3)}")
    evd = discrete_spectrum(robot, k=6)
    vd, red, imd = pair(evd)
    print(f"discrete spectrum (step Jacobian, log z / dt), slowest: {np.round(evd, 3)}")
    print(f"  spectrum time {time.time() - t0:.1f} s")
    out.update(trunk_pair_re=re, trunk_pair_im=im, trunk_pair_split=float(np.ptp(ev.imag)),
               trunk_pair_re_discrete=red, trunk_pair_im_discrete=imd,
               trunk_pair_re_nogravity=re0, trunk_pair_im_nogravity=im0)

    # -- beam check and stiffness against a converged reference (no gravity) -----------------
    if not args.skip_cylinder:
        from assm_gym.robots.trunk.beam_check import (cylinder_beam_ratio, reference_tip_compliance,
                                                      tip_compliance)
        cyl = []
        for name, (nr, ds) in (("shipped", ((8,), 11.0)), ("2rings", (2, 5.0)),
                               ("3rings", (3, 3.3)), ("4rings", (4, 2.5))):
            ratio, nn = cylinder_beam_ratio(nr, ds)
            cyl.append((nn, ratio))
            print(f"cylinder r = 10 mm, L = 175 mm free, {name} cross-section (n_rings={nr}, "
                  f"ds={ds} mm, {nn} nodes): Euler-Bernoulli+shear / FE tip deflection = {ratio:.3f}")
            out[f"cylinder_ratio_{name}"] = ratio
        r00, _ = cylinder_beam_ratio((8,), 11.0, nu=0.0)
        print(f"  shipped cross-section with nu = 0 (no volumetric locking): {r00:.3f}")
        out["cylinder_ratio_shipped_nu0"] = r00
        c_ship, n_ship = tip_compliance()
        print(f"trunk lateral tip compliance without gravity, shipped mesh ({n_ship} nodes): "
              f"{c_ship:.3f} mm/mN")
        ours = [(n_ship, c_ship)]
        for kw in (dict(n_rings=2, ds=5.0, ds_flank=0.8), dict(n_rings=3, ds=4.0, ds_flank=0.6)):
            c, nn = tip_compliance(**kw)
            ours.append((nn, c))
            print(f"  this FE refined {kw} ({nn} nodes): {c:.3f} mm/mN")
        ref = []
        for kw in (dict(n_rings=(8,), ds=11.0, ds_flank=1.15), dict(n_rings=2, ds=5.0, ds_flank=0.8),
                   dict(n_rings=3, ds=4.0, ds_flank=0.6)):
            c, nn = reference_tip_compliance(**kw)
            ref.append((nn, c))
            print(f"  scikit-fem P2 tets {kw} ({nn} P2 nodes): {c:.3f} mm/mN")
        c_ref = ref[-1][1]
        print(f"  the shipped mesh is {c_ref / c_ship:.2f} times stiffer in bending than the "
              f"finest P2 reference (conforming FE is too stiff, so the converged factor is at "
              f"least this); with gravity it is calibrated to the paper's spectrum instead")
        out["trunk_compliance_shipped_mm_per_mN"] = c_ship
        out["trunk_compliance_reference_mm_per_mN"] = c_ref
        out["trunk_stiffness_over_reference"] = c_ref / c_ship
        os.makedirs(FIG, exist_ok=True)
        fig, axs = plt.subplots(1, 2, figsize=(10, 3.8))
        n_c, r_c = zip(*cyl)
        axs[0].semilogx(n_c, r_c, "o-")
        axs[0].semilogx(n_c[:1], r_c[:1], "r*", ms=14, label="shipped cross-section")
        axs[0].axhline(1.0, color="k", lw=0.8)
        axs[0].set_xlabel("nodes"); axs[0].set_ylabel("beam theory / FE deflection")
        axs[0].set_title("notch-free cylinder, no gravity"); axs[0].legend()
        from matplotlib.ticker import NullFormatter
        axs[0].xaxis.set_minor_formatter(NullFormatter())
        for pts, lab, sty in ((ours, "this FE (linear tets, B-bar)", "o-"),
                              (ref, "scikit-fem P2 tets", "s-")):
            nn, cc = zip(*pts)
            axs[1].semilogx(nn, cc, sty, label=lab)
        axs[1].semilogx([n_ship], [c_ship], "r*", ms=14, label="shipped mesh")
        axs[1].set_xlabel("nodes"); axs[1].set_ylabel("tip compliance [mm/mN]")
        axs[1].set_title("notched trunk, lateral tip load, no gravity"); axs[1].legend(fontsize=8)
        fig.tight_layout()
        path = os.path.join(FIG, "trunk_stiffness.png")
        fig.savefig(path, dpi=110)
        plt.close(fig)
        print(f"  saved {path}")

    # -- the static bowl -----------------------------------------------------------------
    rng = np.random.default_rng(args.seed)
    levels = np.array([0.0, 150.0, 350.0])
    U = [np.zeros(8)]
    seen = {tuple(U[0])}
    while len(U) < args.n_static:
        u = levels[rng.integers(0, 3, size=8)]
        if tuple(u) not in seen:
            seen.add(tuple(u))
            U.append(u)
    t0 = time.time()
    tips = np.array([robot.static_tip(u) for u in U])
    rho = np.hypot(tips[:, 0], tips[:, 1])
    print(f"bowl: {len(U)} static states in {time.time() - t0:.0f} s; radial distance "
          f"max {rho.max():.1f} mm, 75th pct {np.percentile(rho, 75):.1f} mm; "
          f"rise max {tips[:, 2].max():.2f} mm (paper: a cap of radius ~20, height ~5)")
    rim = rho >= np.percentile(rho, 75)
    # sphere through the origin, z = R - sqrt(R^2 - rho^2), fitted to all states
    from scipy.optimize import least_squares
    fit = least_squares(lambda R: R[0] - np.sqrt(np.maximum(R[0] ** 2 - rho ** 2, 0)) - tips[:, 2],
                        [100.0], bounds=([rho.max() + 1e-6], [1e5]))
    print(f"  bowl sphere radius fit {fit.x[0]:.1f} mm; rise of the outer quarter "
          f"{tips[rim, 2].mean():.2f} mm at mean radius {rho[rim].mean():.1f} mm")
    out["trunk_bowl_radius_mm"] = float(np.percentile(rho, 75))
    out["trunk_bowl_radius_max_mm"] = float(rho.max())
    out["trunk_bowl_height_mm"] = float(tips[rim, 2].mean())
    out["trunk_bowl_sphere_mm"] = float(fit.x[0])
    os.makedirs(FIG, exist_ok=True)
    fig = plt.figure(figsize=(10, 4.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.scatter(tips[:, 0], tips[:, 1], tips[:, 2], c=tips[:, 2], cmap="viridis", s=12)
    ax.set_xlabel("x [mm]"); ax.set_ylabel("y [mm]"); ax.set_zlabel("z [mm]")
    ax.set_title(f"static tips, u in {{0,150,350}}^8 ({len(U)} states)")
    ax2 = fig.add_subplot(1, 2, 2)
    ax2.scatter(rho, tips[:, 2], s=12)
    rr = np.linspace(0, rho.max(), 100)
    ax2.plot(rr, fit.x[0] - np.sqrt(fit.x[0] ** 2 - rr ** 2), "k--", lw=1,
             label=f"sphere R = {fit.x[0]:.0f} mm")
    ax2.set_xlabel("radial distance [mm]"); ax2.set_ylabel("rise z [mm]")
    ax2.legend(); ax2.set_title("the bowl: the tip rises as it moves out")
    fig.tight_layout()
    path = os.path.join(FIG, "trunk_workspace.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"  saved {path}")

    # -- free decay ---------------------------------------------------------------------
    u = np.zeros(8)
    u[0] = 200.0
    robot.state = robot.equilibrium(u)
    T = 3.0
    ys = robot.record(np.zeros((int(T / robot.dt), 8)))[1:]
    t = robot.dt * np.arange(1, len(ys) + 1)
    y = ys[:, 1]
    spec = np.abs(np.fft.rfft((y - y.mean()) * np.hanning(len(y)), n=8 * len(y)))
    fr = np.fft.rfftfreq(8 * len(y), robot.dt)
    band = fr > 0.5                       # above the slow, overdamped creep
    peak = fr[band][np.argmax(spec[band])]
    # fit y = A exp(s t) cos(w t + p) + B exp(m t): the pair and an overdamped mode
    from scipy.optimize import least_squares

    def model(p):
        return p[0] * np.exp(p[1] * t) * np.cos(p[2] * t + p[3]) + p[4] * np.exp(p[5] * t)

    sol = least_squares(lambda p: model(p) - y, [y[0] / 2, re, im, 0.0, y[0] / 2, -10.0])
    rate, wfit = sol.x[1], abs(sol.x[2])
    print(f"free decay from L0 = 200 mN: spectral peak above 0.5 Hz {peak:.3f} Hz "
          f"({2 * np.pi * peak:.2f} rad/s); damped-sinusoid fit {rate:.2f} +- {wfit:.2f}i "
          f"(+ overdamped {sol.x[5]:.2f}); |y| {abs(y[0]):.2f} -> "
          f"{np.abs(y[-50:]).max():.2e} mm")
    out["trunk_decay_fit_re"] = float(rate)
    out["trunk_decay_fit_im"] = float(wfit)
    out["trunk_decay_peak_hz"] = float(peak)
    fig, axs = plt.subplots(1, 2, figsize=(10, 3.5))
    axs[0].plot(t, ys[:, 0], label="x"); axs[0].plot(t, ys[:, 1], label="y")
    axs[0].plot(t, ys[:, 2], label="z"); axs[0].set_xlabel("t [s]"); axs[0].set_ylabel("tip [mm]")
    axs[0].legend(); axs[0].set_title("free decay after L0 = 200 mN")
    axs[1].semilogy(fr, spec); axs[1].set_xlim(0, 6); axs[1].set_xlabel("f [Hz]")
    axs[1].axvline(im / (2 * np.pi), color="k", ls="--", lw=1, label="linear pair")
    axs[1].legend(); axs[1].set_title("spectrum of tip y")
    fig.tight_layout()
    path = os.path.join(FIG, "trunk_free_decay.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"  saved {path}")

    # -- determinism and bad input -------------------------------------------------------
    us = np.random.default_rng(1).uniform(0, 400, size=(100, 8))
    runs = []
    for _ in range(2):
        robot.reset()
        for uu in us:
            robot.step(uu)
        runs.append(robot.state)
    det = bool(np.array_equal(runs[0], runs[1]))
    print(f"determinism: two runs of 100 steps bit-identical: {det}")
    out["trunk_deterministic"] = int(det)
    robot.reset()
    nclip = robot.step(np.array([-10.0, 900, 0, 0, 0, 0, 0, 0]))
    try:
        robot.step(np.full(8, np.nan))
        nan_raises = False
    except ValueError:
        nan_raises = True
    x = robot.x.copy()
    x[n] = x[n - m.nodes_per_layer] + np.array([0, 0, 2.0])     # tip node above its layer
    inverted = np.concatenate([x.ravel(), np.zeros(x.size)])
    robot.state = inverted
    j0 = robot.min_volume_ratio()
    for _ in range(50):                  # the barrier pushes the inverted tets back
        robot.step(np.zeros(8))
    j1 = robot.min_volume_ratio()
    pushed_back = bool(j0 <= 0 < j1 and np.all(np.isfinite(robot.state)))
    bare = Trunk(barrier=None)           # without it nothing does: the step raises
    bare.state = inverted
    try:
        bare.step(np.zeros(8))
        inv_raises = False
    except SimulationDiverged as exc:
        inv_raises = True
        print(f"  without the barrier: {exc}")
    print(f"bad input: clipped {nclip} of 2 out-of-box inputs; NaN raises: {nan_raises}; "
          f"an inverted tet (min det F {j0:.3g}) pushed back by the barrier within 0.5 s "
          f"(min det F {j1:.3g}): {pushed_back}; without the barrier the step raises "
          f"SimulationDiverged: {inv_raises}")
    out["trunk_bad_input_ok"] = int(nclip == 2 and nan_raises and pushed_back and inv_raises)

    for k, v in out.items():
        print(f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}")


if __name__ == "__main__":
    main()
