"""Why the arms ship 4D and not the paper's 6D aSSM models (issue 5): the evidence.

    python benchmarks/arm_6d_diagnosis.py                 # both arms, ~10 s on 1 core
    python benchmarks/arm_6d_diagnosis.py --only short_arm
    # the short arm sampled 4x faster (dt = 0.005 s: the axial mode resolved):
    python -m controllers.ssm.probe short_arm -o /tmp/sa_dt005.npz --seed 0 -j 1 --robot-kw dt=0.005
    python benchmarks/arm_6d_diagnosis.py --only short_arm --data /tmp/sa_dt005.npz

For each arm, from its probing data file (``data/<arm>_s0.npz``, no new probing):

1. the tip spectrum of the free decays (linear DMD of a stride-1 Hankel matrix of the
   tip, about the origin and one bent static point): the leading modes with their tip
   amplitudes, and the axial mode looked for near its predicted frequency
   f_ax = sqrt(E / rho) / (4 L) (25.0 Hz short, 11.8 Hz long);
2. the singular values of the learning preset's delay embedding at the origin and how
   much of SVD directions 5 and 6 sits on the z entries of the delay vector;
3. static-SSM fits (the preset's settings) at d = 4 and d = 6, and d = 6 with ridge,
   Procrustes alignment, a linear R (n_r = 1), and a *diagnostic* stability projection
   (unstable eigenvalues of the fitted linear part of R mirrored to Re < 0, the
   nonlinear part refitted; not an option of the learning code): held-out test-decay
   NMTE (mean, median, max, number of diverged points: non-finite or above 1e4 %), the
   origin spectrum, the number of static points whose linear part is unstable;
4. the 30 s random-input prediction NMTE (the benchmark's run: |u_d| <= half the torque
   bound, knots every 1 s, seed 2024, re-anchored every 0.1 s) of the aSSM (QPR, MIDW)
   models of each fit.

Ends with ``name=value`` lines per arm and fit (``<arm>_<fit>_test_nmte`` [%], inf where a
point diverged; ``<arm>_<fit>_diverged``; ``<arm>_<fit>_midw_30s_nmte`` [%]) for the 4D
preset, the plain 6D fit and the 6D Procrustes fit.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from assm_gym.robots import make_robot  # noqa: E402
from assm_gym.robots.arm import LONG_ARM, SHORT_ARM  # noqa: E402
from controllers.ssm import static as st  # noqa: E402
from controllers.ssm.data import load_dataset  # noqa: E402
from controllers.ssm.features import delay_embed, finite_difference, monomials  # noqa: E402
from controllers.ssm.learning import LEARN_PRESETS, learn  # noqa: E402
from controllers.ssm.validate import controlled_test_run, long_prediction  # noqa: E402

SPECS = {"short_arm": SHORT_ARM, "long_arm": LONG_ARM}
# Hankel DMD settings per arm: delays, rank, samples dropped after the release
DMD = {"short_arm": (20, 20, 10), "long_arm": (40, 40, 25)}


def tip_dmd(ds, p: int, rank: int, k0: int):
    """Continuous eigenvalues [1/s] and tip amplitudes [m] of a linear DMD of the decays."""
    X, Y = [], []
    for tr in ds.train:
        H = delay_embed(tr - ds.obs_s, p, 1)[k0:]
        X.append(H[:-1])
        Y.append(H[1:])
    X, Y = np.concatenate(X).T, np.concatenate(Y).T
    U, s, Vt = np.linalg.svd(X, full_matrices=False)
    U, s, Vt = U[:, :rank], s[:rank], Vt[:rank]
    mu, Wm = np.linalg.eig(U.T @ Y @ Vt.T / s)
    lam = np.log(mu.astype(complex)) / ds.dt
    Phi = U @ Wm
    amp = np.abs(np.linalg.lstsq(Phi, X, rcond=None)[0]).max(1) * np.linalg.norm(Phi, axis=0)
    return lam, amp


def _stabilised_fit(self, decays):
    """StaticSSM.fit, then the unstable eigenvalues of the linear part of R mirrored and
    the nonlinear part of R refitted with the linear part fixed (diagnostic only)."""
    _ORIG_FIT(self, decays)
    d = self.dim
    lam, P = np.linalg.eig(self.R_[:, :d])
    bad = lam.real > 0
    if not bad.any():
        return self
    A = np.real(P @ np.diag(np.where(bad, -lam.real + 1j * lam.imag, lam)) @ np.linalg.inv(P))
    trajs, *_ = self._unpack(decays, "train")
    m = self.fd_order // 2
    rs, drs = [], []
    for t in trajs:
        ri = self.embed(t) @ self.V_
        drs.append(finite_difference(ri, self.dt_, self.fd_order))
        rs.append(ri[m:len(ri) - m])
    r, dr = np.concatenate(rs), np.concatenate(drs)
    R = np.zeros_like(self.R_)
    R[:, :d] = A
    if R.shape[1] > d:
        R[:, d:] = st._lstsq(monomials(r, self.exps_r_)[:, d:], dr - r @ A.T, self.ridge)
    self.R_ = R
    return self


_ORIG_FIT = st.StaticSSM.fit

CASES = [("4D (shipped preset)", dict(dim=4), False),
         ("6D", dict(dim=6), False),
         ("6D ridge 1e-4", dict(dim=6, ridge=1e-4), False),
         ("6D procrustes", dict(dim=6, alignment="procrustes"), False),
         ("6D n_r = 1", dict(dim=6, n_r=1), False),
         ("6D stabilised", dict(dim=6), True),
         ("6D n_r = 1 stabilised", dict(dim=6, n_r=1), True)]
HEADLINE = {"4D (shipped preset)": "4d", "6D": "6d", "6D procrustes": "6d_procrustes"}


def arm(name: str, path=None) -> list[str]:
    spec = SPECS[name]
    data = load_dataset(path or ROOT / "data" / f"{name}_s0.npz")
    pre = LEARN_PRESETS[name]
    f_ax = np.sqrt(spec.youngs_modulus / spec.density) / (4 * spec.length)
    print(f"== {name}: {data.summary().splitlines()[1]}, dt {data.dt} s (Nyquist "
          f"{0.5 / data.dt:.1f} Hz); preset {pre}")
    print(f"   predicted: bending f1 {spec.euler_bernoulli_frequency(1):.2f} Hz, f2 "
          f"{spec.euler_bernoulli_frequency(2):.2f} Hz (undamped); axial sqrt(E/rho)/(4L) "
          f"= {f_ax:.2f} Hz, its decay nu/(2 rho A) = "
          f"{spec.dissipation / (2 * spec.density * spec.area):.2f} /s")
    p, rank, k0 = DMD[name]
    scale = max(1, int(round(0.02 / data.dt)))      # the same time spans at a finer dt
    p, k0 = p * scale, k0 * scale
    bent = int(np.argsort([np.linalg.norm(d.z_s[:2]) for d in data.decays])[len(data.decays) // 2])
    for i in (data.origin, bent):
        lam, amp = tip_dmd(data.decays[i], p, rank, k0)
        o = np.argsort(-amp)
        keep = [j for j in o if lam[j].imag >= 0][:7]
        print(f"   tip DMD, static point {i} (tip {np.round(data.decays[i].z_s, 3)}), "
              f"modes by tip amplitude: "
              + ", ".join(f"{lam[j].real:.2f}{lam[j].imag:+.2f}i ({amp[j]:.1e} m)" for j in keep))
        w = 2 * np.pi * f_ax
        ax = [j for j in o if lam[j].imag > 0 and abs(lam[j].imag - w) < 0.1 * w]
        if ax:
            j = ax[0]
            print(f"     axial mode: {lam[j].real:.2f}{lam[j].imag:+.2f}i "
                  f"({lam[j].imag / 2 / np.pi:.2f} Hz), tip amplitude {amp[j]:.1e} m = "
                  f"{amp[j] / amp[o[0]]:.1e} of the leading bending mode")
    ds = data.decays[data.origin]
    s6 = st.StaticSSM(6, 1, 1, n_copies=pre["n_copies"], t_trunc=pre["t_trunc"],
                      stride=pre.get("stride", 1)).fit(ds)
    zw = np.linalg.norm(s6.V_[2::3], axis=0)
    print("   origin delay embedding: singular values / first "
          + ", ".join(f"{v:.4f}" for v in s6.sigma_[:7] / s6.sigma_[0])
          + "; weight of SVD directions 1-6 on the z entries: "
          + ", ".join(f"{v:.2f}" for v in zw))
    z = np.asarray(ds.train[0])[:, 2] - ds.obs_s[2]
    print("   origin tip z - z_s [um], samples 60..69 of a decay: "
          + " ".join(f"{v:.2f}" for v in 1e6 * z[60:70]))
    rb = make_robot(name, **data.robot_kwargs)
    run = controlled_test_run(rb, 30.0, 0.5 * rb.torque_limit, 1.0, seed=2024)
    heads = []
    for label, over, stab in CASES:
        st.StaticSSM.fit = _stabilised_fit if stab else _ORIG_FIT
        try:
            t0 = time.perf_counter()
            models = learn(data, ("adiabatic",), ("qpr", "midw"), name, **over)
            fit_s = time.perf_counter() - t0
        finally:
            st.StaticSSM.fit = _ORIG_FIT
        fits = models.pop("_fits")
        nm = np.where(fits.test_nmte > 1e4, np.inf, fits.test_nmte)   # > 1e4 %: diverged
        fin = nm[np.isfinite(nm)]
        unst = sum(np.max(s.linear_spectrum().real) > 0 for s in fits.ssms)
        lam = np.sort_complex(fits.ssms[fits.origin].linear_spectrum())
        with np.errstate(all="ignore"):
            lp = {}
            for k, m in models.items():
                try:
                    lp[k] = long_prediction(m, run, 0.1)
                except np.linalg.LinAlgError:       # a diverged (NaN) state
                    lp[k] = float("inf")
        print(f"   {label:22s} test NMTE mean {np.mean(nm):7.2f}% median {np.median(nm):6.2f}% "
              f"max {np.max(nm):7.2f}% diverged {np.sum(~np.isfinite(nm))}/{len(nm)}"
              + (f" (finite mean {np.mean(fin):.2f}%)" if 0 < len(fin) < len(nm) else "")
              + f"; unstable linear part at {unst}/{len(nm)} points; 30 s NMTE "
              + ", ".join(f"{k} {v:.2f}%" for k, v in lp.items()) + f"; fit {fit_s:.1f} s")
        print("      origin spectrum: " + ", ".join(f"{v.real:.2f}{v.imag:+.2f}i" for v in lam))
        tag = HEADLINE.get(label)
        if tag:
            heads += [f"{name}_{tag}_test_nmte={np.mean(nm):.4g}",
                      f"{name}_{tag}_diverged={int(np.sum(~np.isfinite(nm)))}",
                      f"{name}_{tag}_midw_30s_nmte={lp['adiabatic_midw']:.4g}"]
    return heads


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="short_arm,long_arm",
                    help="comma-separated arms (default short_arm,long_arm)")
    ap.add_argument("--data", help="another data file of the (single) --only arm (default "
                                   "data/<arm>_s0.npz)")
    a = ap.parse_args(argv)
    np.seterr(all="ignore")
    heads = []
    for name in a.only.split(","):
        heads += arm(name.strip(), a.data)
    for h in heads:
        print(h)
    return 0


if __name__ == "__main__":
    sys.exit(main())
