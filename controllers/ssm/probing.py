"""Probing a robot for SSM learning, as an experimenter would (docs/methods.md, "Probing").

For N_u static inputs u_s (the zero input always included):

- decays: settle at u_s, push off with an extra constant input for ``t_push`` seconds,
  release to u_s and record the observable for ``t_decay`` seconds;
- a controlled run u(t) = u_s + u_d(t) from rest, u_d a Latin-hypercube random signal
  (knots every ``knot_dt`` seconds, each input's knot values stratified over
  [-delta, delta], joined by a monotone cubic so |u_d| <= delta), for calibrating B;
- one run about the origin with large deviations (``delta_large``) for the zeroth-order
  B(0);
- with ``gain_step`` > 0, the static gain d obs_s / d u at each static point: the settled
  observable under u_s +- gain_step * half-range along each input (:func:`static_gain`),
  for the static-gain control matrix (``control="static"`` in the learning).

Only the robot's ``observable()`` is recorded (the tip, or the pendulum's phase space),
at the robot's step. Episodes run in parallel through joblib (any joblib backend: loky,
threading, or "ray"/"dask" when those are installed), each with its own seed derived
from the master seed, so the result does not depend on the backend or the order.

Command line (``assm-probe``)::

    python -m controllers.ssm.probe double_pendulum -o data/double_pendulum.npz --seed 0
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import sys
import time
from contextlib import nullcontext
from pathlib import Path

import numpy as np

from ..cli import at_least, positive, presets_epilog, workers
from .data import ControlledRun, DecaySet, ProbeData
from .fileio import to_jsonable
from .signals import latin_hypercube, lhs_signal, lorenz_signal  # noqa: F401 (re-exported)

# Per-robot probing defaults (see the module docstring for the meaning of each). The
# double pendulum follows the paper (6 x 6 grid of static angles in [-pi/9, pi/9]^2,
# 100 s decays); the soft robots are sized to the 15-minute budget on 2 cores.
PRESETS: dict[str, dict] = {
    "double_pendulum": dict(static="pendulum_grid", grid=6, half_width=float(np.pi / 9),
                            n_decays=3, n_test=1, t_decay=100.0, t_push=1.0, push=0.35,
                            t_ctrl=20.0, delta=1.0, knot_dt=0.5, t_large=100.0,
                            delta_large="auto", settle=0.0),
    # trunk (finalised simulator, about 1.5x real time per core): static cable levels
    # {0, 100, 250} mN put the static tips within about |x|, |y| <= 50 mm, z <= 10 mm
    # (a long cable at 250 mN bends the tip about 35 mm; {0, 150, 350} reached 60-80 mm,
    # far outside the paper's tracks, |x|, |y| <= 40 mm). 25 static points, 10 decays of
    # 2.5 s (2 test) after a 0.3 s push of up to +-120 mN, 6 s controlled runs (+-50 mN)
    # and a 30 s large-input run (+-250 mN): about 880 s simulated, ~6 min on 2 cores.
    "trunk": dict(static="levels", n_static=25, levels=[0.0, 100.0, 250.0], n_decays=10,
                  n_test=2, t_decay=2.5, t_push=0.3, push=0.3, t_ctrl=6.0, delta=50.0,
                  knot_dt=0.1, t_large=30.0, delta_large=250.0, settle=0.0),
    # arms: static points uniform (Latin hypercube) in the calibrated input box (short
    # arm), or spread over the static workspace, its rim included (long arm, issue 26:
    # its LHS points reached a polar angle of 38 deg, its random tracks go to 52 deg, and
    # 90% of the aSSM MPC's ISE on the training seeds came from beyond 35 deg); the
    # controlled runs' |u_d| is 10% of the bound (4.5 of 45 N m, 2 of 20 N m)
    # The arms also record each static point's static gain (gain_step: central differences
    # of the static observable, +-2% of the half range per input) for the static-gain
    # control matrix (docs/methods.md, "Control calibration").
    "short_arm": dict(static="random", n_static=60, n_decays=8, n_test=2, t_decay=2.5,
                      t_push=0.5, push=0.3, t_ctrl=10.0, delta=4.5, knot_dt=0.2,
                      t_large=40.0, delta_large="auto", settle=0.0, gain_step=0.02),
    "long_arm": dict(static="workspace", n_static=40, n_decays=8, n_test=2, t_decay=6.0,
                     t_push=1.0, push=0.3, t_ctrl=15.0, delta=2.0, knot_dt=0.5,
                     t_large=40.0, delta_large="auto", settle=0.0, gain_step=0.02),
}
GENERIC = dict(static="random", n_static=16, n_decays=3, n_test=1, t_decay=5.0, t_push=1.0,
               push=0.3, t_ctrl=10.0, delta=0.1, knot_dt=0.3, t_large=20.0,
               delta_large="auto", settle=0.0)


def preset(robot_name: str, **overrides) -> dict:
    """The probing parameters for ``robot_name`` with ``overrides`` applied."""
    p = dict(PRESETS.get(robot_name, GENERIC))
    unknown = set(overrides) - set(p) - {"n_static", "levels", "grid", "half_width", "static",
                                         "candidates", "gain_step"}
    if unknown:
        raise ValueError(f"unknown probing parameters {sorted(unknown)}")
    p.update({k: v for k, v in overrides.items() if v is not None})
    return p


# -- static points ---------------------------------------------------------------------------
def static_inputs(robot, params: dict, rng: np.random.Generator) -> np.ndarray:
    """The N_u static inputs (N_u, n_u); row 0 is the zero input (the origin)."""
    kind = params["static"]
    zero = np.zeros((1, robot.n_u))
    if kind == "pendulum_grid":
        g = np.linspace(-params["half_width"], params["half_width"], int(params["grid"]))
        zs = np.array([(a, b) for a in g for b in g])
        U = np.stack([robot.static_input(z) for z in zs])
    elif kind == "levels":
        levels = np.asarray(params["levels"], dtype=float)
        n = int(params["n_static"]) - 1
        seen, rows = {tuple(np.zeros(robot.n_u))}, []
        while len(rows) < n:
            u = rng.choice(levels, size=robot.n_u)
            if tuple(u) not in seen:
                seen.add(tuple(u))
                rows.append(u)
        U = np.array(rows).reshape(-1, robot.n_u)
    elif kind == "random":
        n = int(params["n_static"]) - 1
        U = robot.u_low + (robot.u_high - robot.u_low) * (latin_hypercube(n, robot.n_u, rng) + 1) / 2
    elif kind == "workspace":
        U = workspace_inputs(robot, int(params["n_static"]) - 1,
                             int(params.get("candidates", 0)) or None, rng)
    else:
        raise ValueError(f"unknown static-point scheme {kind!r}")
    U = np.stack([robot.check_input(u)[0] for u in U]) if len(U) else U.reshape(0, robot.n_u)
    U = U[np.any(np.abs(U) > 1e-12, axis=1)]        # the origin appears once, first
    return np.concatenate([zero, U])


def workspace_inputs(robot, n: int, n_candidates: int | None, rng: np.random.Generator
                     ) -> np.ndarray:
    """n static inputs (n, n_u) whose static tips cover the robot's static workspace.

    A Latin hypercube of the input box puts few tips near the workspace's rim: the rim
    needs couples that agree along the arm, which independent uniform components rarely
    do (the long arm's 40 LHS points reach a polar angle of 38 deg; its random tracks go
    to 52 deg). So: candidate inputs, half Latin hypercube, half sign patterns in
    {-1, 0, 1}^n_u of the box's half range times a uniform scale (the box's vertices,
    edge midpoints and faces' centres, drawn towards the centre); their static tips; n
    of them chosen by farthest-point sampling in tip space from the origin's tip (so
    the rim and the interior are covered evenly); then each chosen tip's smallest input
    (``robot.static_input``, started at its candidate), so the static map u_s(z) the
    models interpolate over the tip is one smooth branch of the redundant inputs.
    ``n_candidates`` defaults to 50 n. Needs cheap statics (the arms': milliseconds per
    input; the trunk's Newton solve takes seconds, so its preset keeps cable levels).
    """
    if n <= 0:
        return np.zeros((0, robot.n_u))
    m = 50 * n if n_candidates is None else int(n_candidates)
    half, mid = 0.5 * (robot.u_high - robot.u_low), 0.5 * (robot.u_high + robot.u_low)
    lhs = latin_hypercube(m - m // 2, robot.n_u, rng)
    signs = rng.integers(-1, 2, size=(m // 2, robot.n_u)) * rng.uniform(0, 1, (m // 2, 1))
    C = mid + half * np.concatenate([lhs, signs])
    tips = np.stack([robot.static_tip(u) for u in C])
    chosen, d = [], np.linalg.norm(tips - robot.static_tip(np.zeros(robot.n_u)), axis=1)
    for _ in range(min(n, m)):
        i = int(np.argmax(d))
        chosen.append(i)
        d = np.minimum(d, np.linalg.norm(tips - tips[i], axis=1))
    return np.stack([robot.static_input(tips[i], u0=C[i]) for i in chosen])


# -- episodes (run in worker processes) ----------------------------------------------------------
_ROBOTS: dict = {}


def _get_robot(spec):
    if not isinstance(spec, tuple):
        return spec  # a Robot instance (pickled to the worker)
    key = (spec[0], json.dumps(spec[1], sort_keys=True))
    if key not in _ROBOTS:
        from assm_gym.robots import make_robot
        _ROBOTS[key] = make_robot(spec[0], **spec[1])
    return _ROBOTS[key]


def _settle(robot, u_s, settle_steps: int, x_s=None):
    robot.reset()
    robot.state = robot.equilibrium(u_s) if x_s is None else np.array(x_s, dtype=float)  # a copy: joblib may pass a read-only memmap
    robot.time = 0.0
    for _ in range(settle_steps):
        robot.step(u_s)
    return robot.observable().copy(), robot.tip().copy()


def _episode(spec, job: dict) -> dict:
    """One probing episode; ``job`` says which (static solve, decay or controlled run) and
    carries its seed (and the static state, solved once per static point)."""
    robot = _get_robot(spec)
    u_s = np.asarray(job["u_s"], dtype=float)
    if job["kind"] == "static":
        out = {"x": robot.equilibrium(u_s)}
        if job.get("gain_step"):
            out["gain"] = static_gain(robot, u_s, job["gain_step"])
        return out
    rng = np.random.default_rng(job["seed"])
    dt = robot.dt
    obs_s, z_s = _settle(robot, u_s, int(round(job["settle"] / dt)), job.get("x_s"))
    half = 0.5 * (robot.u_high - robot.u_low)
    if job["kind"] == "decay":
        push = robot.check_input(u_s + rng.uniform(-1, 1, robot.n_u) * job["push"] * half)[0]
        for _ in range(int(round(job["t_push"] / dt))):
            robot.step(push)
        obs = robot.record(np.tile(u_s, (int(round(job["t_decay"] / dt)), 1)))
        return {"obs": obs, "obs_s": obs_s, "z_s": z_s}
    n = int(round(job["t"] / dt))
    ud = lhs_signal(n, dt, job["delta"], job["knot_dt"], rng, robot.n_u)
    U = np.stack([robot.check_input(u)[0] for u in u_s + ud])  # what the robot applies
    return {"obs": robot.record(U), "u": U, "obs_s": obs_s, "z_s": z_s}


def static_gain(robot, u_s, step: float) -> np.ndarray:
    """The static gain d obs_s / d u (n_obs, n_u) at the static input ``u_s``: central
    differences of the observable at rest under u_s +- step * half-range along each input
    (one-sided where the box ends), as an experimenter measures it by holding the inputs
    and reading the settled observable."""
    half = 0.5 * (robot.u_high - robot.u_low)
    u_s = np.asarray(u_s, dtype=float)
    cols = []
    with robot.preserved():
        def rest(u):
            robot.state = robot.equilibrium(u)
            return robot.observable().copy()
        for k in range(robot.n_u):
            hi, lo = u_s.copy(), u_s.copy()
            hi[k] = min(u_s[k] + step * half[k], robot.u_high[k])
            lo[k] = max(u_s[k] - step * half[k], robot.u_low[k])
            cols.append((rest(hi) - rest(lo)) / (hi[k] - lo[k]))
    return np.stack(cols, axis=1)


def _tip_index(robot) -> np.ndarray:
    """Which observable entries are the tip (found at a perturbed state, then restored)."""
    with robot.preserved():
        rng = np.random.default_rng(12345)
        u = robot.u_low + (robot.u_high - robot.u_low) * rng.uniform(0.3, 0.7, robot.n_u)
        robot.reset()
        robot.record(np.tile(u, (3, 1)))
        obs, tip = robot.observable(), robot.tip()
    idx = []
    for v in tip:
        hit = np.flatnonzero(np.isclose(obs, v, rtol=0, atol=1e-12 * max(1.0, abs(v))))
        if hit.size == 0:
            raise ValueError(f"{robot.name}: the tip is not part of observable(); the SSM "
                             "pipeline needs the tip among the observed quantities")
        idx.append(int(hit[0]))
    return np.array(idx)


def _run_jobs(spec, jobs, n_jobs, backend, progress, parts_dir, desc):
    from joblib import Parallel, delayed, parallel_config
    from tqdm.auto import tqdm

    results: list = [None] * len(jobs)
    todo = []
    for i, job in enumerate(jobs):
        if parts_dir is not None:
            f = parts_dir / f"{job['key']}.npz"
            if f.is_file():
                try:
                    with np.load(f) as z:
                        results[i] = {k: z[k] for k in z.files}
                    continue
                except Exception:
                    pass
        todo.append(i)
    if backend == "ray":
        from ray.util.joblib import register_ray  # type: ignore
        register_ray()
    elif backend == "dask":
        import dask.distributed  # type: ignore  # noqa: F401  (registers the backend)
    ctx = parallel_config(backend=backend) if backend else nullcontext()
    bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc=desc, disable=not progress,
               unit="ep")
    with ctx:
        gen = Parallel(n_jobs=n_jobs, return_as="generator", max_nbytes=None)(  # no read-only memmaps
            delayed(_episode)(spec, jobs[i]) for i in todo)
        for i, res in zip(todo, gen):
            results[i] = res
            if parts_dir is not None:
                f = parts_dir / f"{jobs[i]['key']}.npz"
                tmp = f.with_suffix(".tmp")
                with open(tmp, "wb") as fh:
                    np.savez(fh, **res)
                os.replace(tmp, f)
            bar.update(1)
    bar.close()
    return results


def probe(robot, seed: int = 0, n_jobs: int = 1, backend: str | None = None,
          progress: bool = True, parts_dir=None, robot_kwargs: dict | None = None,
          **params) -> ProbeData:
    """Probe ``robot`` (a Robot, or a name of ``assm_gym.robots.ROBOTS``) for SSM learning.

    ``params`` override the robot's :data:`PRESETS` (``n_static``, ``n_decays``,
    ``n_test``, ``t_decay`` [s], ``t_push`` [s], ``push`` (fraction of the input
    half-range), ``t_ctrl`` [s], ``delta`` (input units), ``knot_dt`` [s], ``t_large``
    [s], ``delta_large`` ("auto" = the largest static input magnitude per input),
    ``settle`` [s]). ``parts_dir``: a folder caching finished episodes (resumable).
    Returns a :class:`ProbeData`; the same seed gives the same data.
    """
    robot_kwargs = dict(robot_kwargs or {})
    if isinstance(robot, str):
        spec = (robot, robot_kwargs)
        robot = _get_robot(spec)
    else:
        spec = robot
    params = preset(robot.name, **params)
    ss = np.random.SeedSequence(seed)
    rng_static = np.random.default_rng(ss.spawn(1)[0])
    U_s = static_inputs(robot, params, rng_static)
    tip_index = _tip_index(robot)
    dl = params["delta_large"]
    delta_large = (np.max(np.abs(U_s), axis=0) if dl == "auto" else
                   np.broadcast_to(np.asarray(dl, dtype=float), (robot.n_u,)))
    delta_large = np.maximum(delta_large, 1e-12)
    tag = hashlib.sha256(json.dumps([robot.name, robot_kwargs, to_jsonable(params), seed],
                                    sort_keys=True).encode()).hexdigest()[:12]
    if parts_dir is not None:
        parts_dir = Path(parts_dir)
        parts_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    gain_step = float(params.get("gain_step", 0.0))
    statics = _run_jobs(spec, [dict(kind="static", u_s=u.tolist(), key=f"{tag}_s{i}",
                                    gain_step=gain_step)
                               for i, u in enumerate(U_s)], n_jobs, backend, progress,
                        parts_dir, f"statics {robot.name}")
    X_s = [r["x"] for r in statics]
    base = dict(settle=params["settle"])
    jobs = []
    for i, u in enumerate(U_s):
        for j in range(int(params["n_decays"])):
            jobs.append(dict(base, kind="decay", u_s=u.tolist(), push=params["push"], x_s=X_s[i],
                             t_push=params["t_push"], t_decay=params["t_decay"],
                             seed=[seed, 1, i, j], key=f"{tag}_d{i}_{j}"))
    for i, u in enumerate(U_s):
        jobs.append(dict(base, kind="ctrl", u_s=u.tolist(), delta=params["delta"], x_s=X_s[i],
                         t=params["t_ctrl"], knot_dt=params["knot_dt"], seed=[seed, 2, i],
                         key=f"{tag}_c{i}"))
    jobs.append(dict(base, kind="ctrl", u_s=U_s[0].tolist(), delta=delta_large.tolist(), x_s=X_s[0],
                     t=params["t_large"], knot_dt=params["knot_dt"], seed=[seed, 3, 0],
                     key=f"{tag}_L"))
    res = _run_jobs(spec, jobs, n_jobs, backend, progress, parts_dir, f"probe {robot.name}")
    wall = time.perf_counter() - t0
    nd, n_test = int(params["n_decays"]), int(params["n_test"])
    decays, controlled = [], []
    for i, u in enumerate(U_s):
        rs = res[i * nd:(i + 1) * nd]
        decays.append(DecaySet(u, rs[0]["obs_s"], rs[0]["z_s"], np.stack([r["obs"] for r in rs]),
                               n_test, robot.dt, statics[i].get("gain")))
    off = len(U_s) * nd
    for i, u in enumerate(U_s):
        r = res[off + i]
        controlled.append(ControlledRun(u, r["obs_s"], r["z_s"], r["obs"], r["u"], robot.dt,
                                        float(np.max(np.atleast_1d(params["delta"])))))
    r = res[-1]
    large = ControlledRun(U_s[0], r["obs_s"], r["z_s"], r["obs"], r["u"], robot.dt,
                          float(np.max(delta_large)))
    return ProbeData(robot.name, robot_kwargs, robot.dt, robot.n_u, robot.n_w,
                     decays[0].obs_s.size, tip_index, robot.u_low.copy(), robot.u_high.copy(),
                     params, int(seed), decays, controlled, large, 0,
                     extra={"wall_s": round(wall, 2), "n_jobs": n_jobs,
                            "delta_large": delta_large.tolist()})


# -- command line ---------------------------------------------------------------------------------
def _kv(s: str):
    k, _, v = s.partition("=")
    try:
        return k, json.loads(v)
    except json.JSONDecodeError:
        return k, v


STATIC_SCHEMES = ("random", "workspace", "levels", "pendulum_grid")
_OPTIONS = ("static", "n_static", "n_decays", "n_test", "t_decay", "t_push", "push", "t_ctrl",
            "delta", "knot_dt", "t_large", "grid", "delta_large", "gain_step")


def _epilog() -> str:
    """The probing parameters' defaults per robot (:data:`PRESETS`; others: GENERIC)."""
    return presets_epilog("defaults of the probing parameters, per robot (PRESETS; another "
                          "robot: GENERIC):", {**PRESETS, "GENERIC": GENERIC}, keys=_OPTIONS)


def _delta_large(text: str):
    if text == "auto":
        return text
    try:
        return positive(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f'a bound > 0 (input units) or "auto", got {text!r}') \
            from None


def _robot_name(text: str) -> str:
    from assm_gym.robots import ROBOTS
    name = {"pendulum": "double_pendulum"}.get(text.replace("-", "_"), text.replace("-", "_"))
    if name not in ROBOTS:
        raise argparse.ArgumentTypeError(f"unknown robot {text!r}; valid: {', '.join(ROBOTS)}")
    return name


def build_parser() -> argparse.ArgumentParser:
    from assm_gym.robots import ROBOTS
    ap = argparse.ArgumentParser(
        prog="assm-probe", description="Probe a robot (decays about static points, controlled "
        "runs) and write one data-set file with its parameters, seed and hash. The probing "
        "parameters left unset take the robot's preset (below).", epilog=_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("robot", type=_robot_name,
                    help=f"the robot: {', '.join(ROBOTS)} (hyphens allowed; pendulum = "
                         "double_pendulum)")
    ap.add_argument("-o", "--out", help="output .npz (default data/<robot>_s<seed>.npz, "
                                        "relative to the current folder)")
    ap.add_argument("--seed", type=int, default=0, help="probing seed (default 0)")
    ap.add_argument("-j", "--jobs", type=workers, default=2,
                    help="parallel episodes (joblib n_jobs: a count, or -1 for every core; "
                         "default 2)")
    ap.add_argument("--backend", default=None,
                    help="joblib backend (loky, threading, ray, dask); default loky")
    ap.add_argument("--robot-kw", action="append", default=[], metavar="KEY=VALUE",
                    help="robot constructor argument (JSON value), repeatable")
    ap.add_argument("--static", choices=STATIC_SCHEMES, default=None,
                    help="how the static inputs are chosen: random (a Latin hypercube of the "
                         "input box), workspace (static tips spread over the static workspace, "
                         "its rim included: workspace_inputs), levels (the trunk's cable "
                         "levels), pendulum_grid (a grid of static angles); default: the "
                         "robot's preset")
    for name, typ, hlp in [("n-static", at_least(1), "number of static points incl. the origin "
                            "(not with the pendulum's grid: --grid)"),
                           ("n-decays", at_least(1), "decays per static point"),
                           ("n-test", at_least(0), "of which test decays"),
                           ("t-decay", positive, "decay length [s]"),
                           ("t-push", positive, "push duration [s]"),
                           ("push", positive, "push amplitude, fraction of the input half-range"),
                           ("t-ctrl", positive, "controlled run length per static point [s]"),
                           ("delta", positive, "bound of the controlled deviations (input units)"),
                           ("knot-dt", positive, "knot spacing of the random deviations [s]"),
                           ("t-large", positive, "length of the large-input run [s]"),
                           ("grid", at_least(1), "pendulum: static grid size per angle"),
                           ("gain-step", float, "static gains measured at each static point by "
                            "central differences of this fraction of the input half-range (0: "
                            "none)")]:
        ap.add_argument(f"--{name}", type=typ, default=None,
                        help=hlp + " (default: the robot's preset)")
    ap.add_argument("--delta-large", type=_delta_large, default=None,
                    help='large-input bound for B(0): a number or "auto" (default: the '
                         "robot's preset)")
    ap.add_argument("--resume", action="store_true",
                    help="cache finished episodes in <out>.parts/ and reuse them")
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    return ap


def main(argv=None) -> int:
    """Entry point of ``assm-probe``."""
    args = build_parser().parse_args(argv)
    out = Path(args.out or f"data/{args.robot}_s{args.seed}.npz")
    over = {k.replace("-", "_"): getattr(args, k.replace("-", "_")) for k in
            ["static", "n-static", "n-decays", "n-test", "t-decay", "t-push", "push", "t-ctrl",
             "delta", "knot-dt", "t-large", "grid", "gain-step"]}
    if args.delta_large is not None:
        over["delta_large"] = args.delta_large
    scheme = args.static or preset(args.robot)["static"]
    if scheme == "pendulum_grid" and args.n_static is not None:
        print("assm-probe: --n-static has no effect with the pendulum_grid static points: "
              "their number is --grid squared", file=sys.stderr)
        return 2
    kw = dict(_kv(s) for s in args.robot_kw)
    try:        # the constructor's own check of its keywords, before any episode (cached:
        _get_robot((args.robot, kw))        # probe() uses this robot)
    except (TypeError, ValueError) as e:
        print(f"assm-probe: --robot-kw: {e}", file=sys.stderr)
        return 2
    parts = Path(str(out) + ".parts") if args.resume else None
    try:
        data = probe(args.robot, seed=args.seed, n_jobs=args.jobs, backend=args.backend,
                     progress=not args.quiet, parts_dir=parts, robot_kwargs=kw, **over)
    except (KeyError, ValueError) as e:
        print(f"assm-probe: {e}", file=sys.stderr)
        return 2
    data.save(out)
    if parts is not None:
        shutil.rmtree(parts, ignore_errors=True)
    print(data.summary())
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB) in {data.extra['wall_s']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
