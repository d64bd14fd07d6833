"""The arms' own linear modes, measured on the simulator and not by the learning (issue 26,
item 1): the reference every learned model's spectrum is compared with.

    python benchmarks/arm_modes.py                    # both arms, ~1 min on 1 core
    python benchmarks/arm_modes.py --only long_arm --statics 3

For each arm and each static input u_s (the rest, then ``--statics`` random inputs in the
input box, seed 0): from the static state, every couple component in turn is pulsed for
one control step at ``--pulse`` of its bound and the free response is recorded for
``--t-free`` seconds (an impulse response of the inputs the controllers use, small enough
to be linear). The observable is the whole centreline (every free node's position), so
the identification does not depend on the tip alone: a linear map of the state
[x_{k-1}; x_k] (two copies of all node positions, 0.02 s apart) is fitted to all pulses
at once (DMD, :func:`controllers.ssm.tangent.dmd`), its eigenvalues lambda = log(mu) / dt
[1/s] are the modes, and each mode's **tip share** is its part of the tip's motion over
the pulses (the mode's amplitude in the data times its eigenvector's tip entries, over the
sum across modes), and its **velocity share** the same with each mode's amplitude
times |lambda| (its part of the tip's speed: a fast mode with a small tip share can carry
as much of the tip's velocity as the first). Beside it, the Euler-Bernoulli frequencies of the undamped cantilever,
(beta_k L)^2 sqrt(E I / (rho A L^4)) [rad/s].

Prints one table per (arm, static input) and ends with ``name=value`` lines: per arm the
rest state's bending pairs, ``<arm>_mode<k>_re``, ``<arm>_mode<k>_im`` (k = 1, 2: the first
and second bending pairs, the mean over the two bending planes), ``<arm>_mode<k>_tip_share``
and ``<arm>_mode<k>_velocity_share`` (k = 1 .. 4, the pairs below 0.9 of the 0.02 s
sampling's Nyquist frequency: the short arm's third pair, 154 rad/s by Euler-Bernoulli, is
not resolved).
Results: benchmarks/results/arm_modes.txt (written with ``--write``).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from assm_gym.robots import make_robot  # noqa: E402
from controllers.ssm.signals import latin_hypercube  # noqa: E402
from controllers.ssm.tangent import dmd  # noqa: E402

BETA_L = (1.8751040687119611, 4.6940911329741745, 7.8547574382376126)


def euler_bernoulli(spec) -> list[float]:
    """Undamped cantilever bending frequencies [rad/s], modes 1-3."""
    w = math.sqrt(spec.youngs_modulus * spec.second_moment
                  / (spec.density * spec.area * spec.length ** 4))
    return [b ** 2 * w for b in BETA_L]


def pulse_responses(robot, u_s, pulse: float, t_free: float) -> list[np.ndarray]:
    """Node positions (T, 3 n_free) after a one-step pulse of each couple component,
    measured from the static state under ``u_s`` [N m]."""
    x_s = robot.equilibrium(u_s)
    n = int(round(t_free / robot.dt))
    out = []
    for j in range(robot.n_u):
        robot.reset()
        robot.state = x_s
        rest = robot.centerline()[1:].ravel()
        kick = np.array(u_s, float)
        kick[j] += pulse * robot.u_high[j]
        robot.step(kick)
        X = [robot.centerline()[1:].ravel() - rest]
        for _ in range(n):
            robot.step(u_s)
            X.append(robot.centerline()[1:].ravel() - rest)
        out.append(np.array(X))
    return out


def modes(responses, dt: float, n_show: int = 16):
    """(eigenvalues [1/s], tip shares, tip-velocity shares) of the ``n_show`` slowest modes
    (upper half-plane, slowest first, tip share above 1e-4) of the responses' DMD on two
    copies of every node position."""
    Ys = [np.concatenate([X[:-1], X[1:]], axis=1) for X in responses]
    scale = max(np.abs(Y).max() for Y in Ys)
    lam, Phi, _, amp = dmd([Y / scale for Y in Ys], dt)
    tip = Phi[-3:] * amp                       # the current copy's last node: the tip
    share = np.linalg.norm(tip, axis=0)
    upper = lam.imag >= -1e-9
    # a pair's two eigenvalues share the tip motion: count each pair once, doubled
    share = np.where(np.abs(lam.imag) > 1e-9, 2 * share, share)
    vel = share * np.abs(lam)
    share, vel = share / share[upper].sum(), vel / vel[upper].sum()
    keep = np.flatnonzero(upper & (share > 1e-4))[:n_show]
    return lam[keep], share[keep], vel[keep]


def bending_pairs(lam, share, vel, wanted):
    """The two identified eigenvalues (two bending planes) nearest each frequency in
    ``wanted``: per mode, (mean eigenvalue, summed tip share, summed velocity share)."""
    out = []
    for w in wanted:
        idx = np.argsort(np.abs(lam.imag - w) + 0.1 * np.abs(lam.real))[:2]
        out.append((complex(np.mean(lam[idx])), float(np.sum(share[idx])), float(np.sum(vel[idx]))))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=["short_arm", "long_arm"], help="one arm (default both)")
    ap.add_argument("--statics", type=int, default=2, help="random static inputs besides the rest (default 2)")
    ap.add_argument("--pulse", type=float, default=0.02, help="pulse height, fraction of the bound (default 0.02)")
    ap.add_argument("--t-free", type=float, default=8.0, help="free response per pulse [s] (default 8)")
    ap.add_argument("--write", action="store_true", help="write benchmarks/results/arm_modes.txt")
    args = ap.parse_args(argv)
    lines, heads = [], []

    def say(s=""):
        print(s, flush=True)
        lines.append(s)

    for name in ([args.only] if args.only else ["short_arm", "long_arm"]):
        robot = make_robot(name)
        eb = euler_bernoulli(robot.spec)
        say(f"== {name}: Euler-Bernoulli (undamped) bending frequencies "
            + ", ".join(f"{w:.3f}" for w in eb) + " rad/s")
        rng = np.random.default_rng(0)
        U = np.zeros((1 + args.statics, robot.n_u))
        if args.statics:
            U[1:] = robot.u_low + (robot.u_high - robot.u_low) * (latin_hypercube(args.statics, robot.n_u, rng) + 1) / 2
        for i, u in enumerate(U):
            resp = pulse_responses(robot, u, args.pulse, args.t_free)
            lam, share, vel = modes(resp, robot.dt)
            tip = robot.static_tip(u)
            say(f"static input {i} (|u| max {np.abs(u).max():.1f} N m, tip {np.round(tip, 3).tolist()} m):")
            say("  eigenvalue [1/s]        | tip share | velocity share")
            for l, s, v in list(zip(lam, share, vel))[:10]:
                say(f"  {l.real:8.3f} {l.imag:+8.3f}i  | {s:9.4f} | {v:.4f}")
            if i == 0:
                # bending pairs 3 and 4 (beyond Euler-Bernoulli's table: 7.0 times the third)
                wanted = eb + [eb[2] * (10.9955 / 7.8548) ** 2]
                # only pairs below 0.9 of the sampling's Nyquist frequency are resolved
                wanted = [w for w in wanted if w < 0.9 * math.pi / robot.dt]
                for k, (l, s, v) in enumerate(bending_pairs(lam, share, vel, wanted), start=1):
                    heads += [f"{name}_mode{k}_re={l.real:.4g}", f"{name}_mode{k}_im={l.imag:.4g}",
                              f"{name}_mode{k}_tip_share={s:.4g}", f"{name}_mode{k}_velocity_share={v:.4g}"]
    for h in heads:
        say(h)
    if args.write:
        out = ROOT / "benchmarks" / "results" / "arm_modes.txt"
        tmp = out.with_suffix(".tmp")
        tmp.write_text("\n".join(lines) + "\n")
        os.replace(tmp, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
