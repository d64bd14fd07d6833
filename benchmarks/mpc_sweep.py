"""The recorded sweep that chooses each MPC model's "tuned" settings, on training tasks only.

    python benchmarks/mpc_sweep.py --robot double_pendulum   # 360 episodes, 16 min of one core
    python benchmarks/mpc_sweep.py --robot short_arm         # 720 episodes, 24 min
    python benchmarks/mpc_sweep.py --robot long_arm          # 700 episodes, 23 min

The trunk (rerun after its physics changes), in this order, as its obstacles and planar
sweeps start from each model's free row:

    python benchmarks/mpc_sweep.py --robot trunk --models tpwl --seeds 101 --Ru 1e-5 --out t.csv
        # TPWL's cost first: its two episodes (horizons 2 and 5)
    python benchmarks/mpc_sweep.py --robot trunk --n-jobs 2          # free: every model
    # (each model's choice into the trunk's free rows of controllers/mpc/settings.py)
    python benchmarks/mpc_sweep.py --robot trunk --family obstacles --n-jobs 2
    python benchmarks/mpc_sweep.py --robot trunk --family planar --n-jobs 2
    python benchmarks/mpc_sweep.py --robot trunk --family above --n-jobs 2   # a check

Where TPWL is too slow for the whole grid, run the others without it (``--models adiabatic
first zeroth koopman``), TPWL on its own with ``--out``, and merge the two per-episode
CSVs with ``--rescore A.csv B.csv`` (the same rows, scores and choices as one run).

Protocol (the same for every robot and every model, so no model is favoured): every
setting of the robot's grid runs every MPC model (the aSSM "adiabatic", its "first" and
"zeroth" orders, "koopman", and on the trunk "tpwl") on the same training seeds
(``--seeds``, default 101-105: the robot's random-target task, ``*-Random-v0``'s
generator, never the test seeds 200-209 nor the seven evaluation tracks). A model's score
of a setting is its median ISE over the seeds divided by its own best median ISE over the
grid (a diverged run counts as an infinite ISE; obstacles family: a seed with a violation
deeper than 0.05 mm counts as failed, and the share of failed seeds is compared first).
Each model gets its own best setting, chosen among those whose input cost has a centre
that does not follow the state ("total", the paper's ||u||, or "target", the deviation
from the model's static input at each target; "static", the deviation from the static
input of the current state, drifts where the tracking cost does not look: docs/mpc.md;
``--input-cost total static target`` sweeps it for the record), and written into
``controllers/mpc/settings.py`` by hand, one row per (robot, family, model) that cites
this sweep. The aSSM variants get one row each, as the Koopman MPC and TPWL do: each is
an entry of the leaderboard, and a row shared by the geometric mean of their scores (the
earlier protocol) hands a variant a setting that another variant's ISE chose. An input
cost a model cannot tell from another is run once (the zeroth order's static input is
the origin's at every state and target: "static" is "target", and so is "total" where
that input is 0, as in every shipped model; Koopman and TPWL have no static point:
"static" is "total"; TPWL has no static map: no "target").

The spread is the interquartile range of the ISE over the seeds (``iqr_rel``: IQR /
median), and the choice's stability is the number of seeds that can be left out without
changing it (``<model>_loo_same``: the choice on the other seeds, seed by seed). Results:
``benchmarks/results/mpc_sweep_<robot>_<family>.csv`` (one row per episode, with its
``wall_s`` and ``cpu_s``) and ``..._summary.csv`` (one row per model and setting); the
last lines are each model's choice as name=value, and the sweep's cost.

Families (trunk only): the same training tracks changed as the family asks. "obstacles"
at the constrained family's speed (21.8 mm/s) with five spheres cut into them as the
Pacman-with-obstacles recipe places them, each model at its free row's Ru with the paper's
0.05 s horizon, the margin, the input cost and the tip offset swept; "planar" scored in x-y with the
target in the plane z = 0 (below the bowl off centre, as a planar track has it), each
model at its free row's horizon and Ru, the input cost and the tip offset swept; "above" lifted 10 mm out of
the static bowl, a check with no row of its own. So the trunk's free rows go into the
table before its obstacles and planar sweeps run.

Cost (measured: ``episode_cpu_s``, each episode's CPU time summed; the wall time at
``--n-jobs 1`` on this project's 2-core machine, shared with other work, was 1.3-2.3x
that): 2-3 s an episode on the pendulum and the arms, so a robot's whole free sweep
(every model, the whole grid with the tip offset off and on, 5 seeds) is 360-720 episodes
and 16-24 min of one core (about half at ``--n-jobs 2`` on an idle machine; the committed
arms' and pendulum's CSVs merge runs of earlier grids with ``--rescore``). Episodes with a
small Ru are the slowest (up to 20 s: more SCP iterations). The trunk's free grid (with the tip offset
and Ru down to 1e-8) is 840 episodes (Koopman MPC runs the offset off only: its state holds
the observed tip, and its 120 runs with it gave the same ISE to the bit); the 960 episodes
of the committed run took 1811 s of episode CPU (30 min of one core; 1.2 s an
aSSM episode on the sweep's short tracks, up to 10 s a TPWL one at a small Ru, its 28-D
subproblems going to Clarabel), about half of it at ``--n-jobs 2``; the planar family is
70 episodes (80 run: 2.2 min), the obstacles family 280 (320 run: 37 min of episode CPU, most
of it TPWL's).
"""
from __future__ import annotations

import argparse
import csv
import itertools
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402
from joblib import Parallel, delayed  # noqa: E402
from tqdm import tqdm  # noqa: E402

import assm_gym  # noqa: E402,F401
from assm_gym.tasks import Sphere, SphericalRandom, make_task  # noqa: E402
from baselines.koopman import load_koopman  # noqa: E402
from baselines.tpwl import load_tpwl  # noqa: E402
from controllers import load_pretrained, run_episode  # noqa: E402
from controllers.assm_mpc import ASSMMPC  # noqa: E402
from controllers.cli import workers  # noqa: E402
from controllers.mpc import MPC, closed_loop  # noqa: E402

HERE = Path(__file__).resolve().parent
ENV = {"double_pendulum": "assm_gym/DoublePendulum-Random-v0", "trunk": "assm_gym/Trunk-Random-v0",
       "short_arm": "assm_gym/ShortArm-Random-v0", "long_arm": "assm_gym/LongArm-Random-v0"}
TASK = {"double_pendulum": "pendulum_random", "trunk": "trunk_random",
        "short_arm": "short_arm_random", "long_arm": "long_arm_random"}
SSM_MODELS = ("adiabatic", "first", "zeroth")
MODELS = {r: SSM_MODELS + ("koopman",) + (("tpwl",) if r == "trunk" else ()) for r in ENV}
# grids: horizon (control steps) x Ru (per input unit^2) x the input cost, Qz fixed at the
# paper's (only Qz / Ru matters for a given horizon); the Ru ranges are wide enough for
# the model whose best lies furthest from the aSSM's (the Koopman MPC's, the zeroth
# order's), and a choice of Ru or margin on a grid's edge is printed as
# <model>_<key>_at_grid_edge=True (then widen that grid; the horizons are the paper's 0.02,
# 0.05 and 0.1 s); obstacles: the margin [workspace units] x the input cost
COSTS = ["total", "target"]
GRID = {
    # one horizon: the earlier sweep's 5 and 10 steps were within 1.25x for every aSSM
    # variant; the Koopman MPC's best Ru lies four decades below the aSSM's
    "double_pendulum": dict(horizon=[10], Ru=[1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6],
                            input_cost=COSTS, tip_offset=[False, True]),
    # every grid sweeps the tip offset (off, on); on the trunk with it the aSSM variants'
    # best Ru fell to 1e-6, so the grid reaches 1e-8
    "trunk": dict(horizon=[2, 5], Ru=[1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8], input_cost=COSTS,
                  tip_offset=[False, True]),
    # the arms' grids reach 1e-8: at 1e-6 the aSSM and zeroth (short arm) and the first and
    # zeroth orders (long arm) chose the edge
    "short_arm": dict(horizon=[5, 10], Ru=[1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8], input_cost=COSTS,
                      tip_offset=[False, True]),
    # the paper's 0.1 s horizon only: the long arm's episodes are the slowest; both
    # interpolations of its static SSMs (issue 26: over the workspace-wide probing, MIDW's
    # local weights and QPR's one quadratic differ most)
    "long_arm": dict(horizon=[5], Ru=[1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8], input_cost=COSTS,
                     interpolation=["qpr", "midw"], tip_offset=[False, True]),
}
# the models that have an interpolation of static SSMs (the zeroth order is one SSM)
INTERPOLATED = ("adiabatic", "first")
# the random-target generator with fewer Perlin cells over a proportionally shorter
# episode (the same target speed; a sweep of this machine's affordable length)
TASK_KW = {"double_pendulum": dict(period=15.0, n_cells=2), "trunk": dict(n_cells=4),
           "short_arm": dict(n_cells=2), "long_arm": dict(n_cells=1)}
OBSTACLE_GRID = dict(obstacle_margin=[0.1, 0.25, 0.5, 1.0], input_cost=COSTS,
                     tip_offset=[False, True])
OBSTACLE_HORIZON = 5  # the paper's 0.05 s horizon with constraints (trunk dt = 0.01 s)
# the check families (planar: x-y scored, the plane z = 0 below the bowl, as a planar
# track has it; above: the bowl lifted out of reach): each model's free row with each cost
CHECK_GRID = dict(input_cost=COSTS, tip_offset=[False, True])
LIFT = 10.0          # [mm] the above family's height over the bowl (reached in the first 2 s)
STATELESS = ("total", "target")   # input costs whose centre does not follow the state
# the input cost a model runs for each cost of the grid (None: it has none of that kind);
# the zeroth order's "total" is its "target" too where its one static input is 0 (model_costs)
SAME_COST = {"zeroth": {"static": "target"}, "koopman": {"static": "total"},
             "tpwl": {"static": "total", "target": None}}
DEEP = 0.05          # [mm] a violation deeper than this fails an obstacles run
EDGE_KEYS = ("Ru", "obstacle_margin")   # a best value on the grid's edge asks for a wider grid


@dataclass(frozen=True)
class BowlWithObstacles(SphericalRandom):
    """A training bowl track with five spheres of 1-5 mm cutting it (Pacman's recipe)."""

    name = "bowl_obstacles"
    _spheres: tuple = field(init=False, repr=False, compare=False, default=())

    def __post_init__(self):
        super().__post_init__()
        rng = np.random.default_rng(self.seed + 10_000)
        spheres = []
        for _ in range(5):
            rho = rng.uniform(1.0, 5.0)
            on_track = self(rng.uniform(0.15, 0.85) * self.duration)
            offset = rng.normal(size=3)
            offset *= rng.uniform(0.0, 0.8) * rho / np.linalg.norm(offset)
            spheres.append(Sphere(tuple(float(c) for c in on_track + offset), float(rho)))
        object.__setattr__(self, "_spheres", tuple(spheres))

    @property
    def obstacles(self):
        return self._spheres


@dataclass(frozen=True)
class PlanarBowl(SphericalRandom):
    """A training track in the plane z = 0, scored in x and y only (the planar family: the
    bowl track's x-y path; z is left free, and z = 0 is below the static bowl off centre)."""

    name = "planar_bowl"
    scored_axes = (0, 1)

    def _gamma(self, t):
        g = super()._gamma(t)
        g[..., 2] = 0.0
        return g


@dataclass(frozen=True)
class AboveBowl(SphericalRandom):
    """A training bowl track lifted by LIFT mm out of the static bowl (the above family:
    heights a static state does not reach), the lift ramped in over the first 2 s."""

    name = "above_bowl"

    def _gamma(self, t):
        g = super()._gamma(t)
        g[..., 2] += LIFT * np.minimum(np.asarray(t, float) / 2.0, 1.0)
        return g


def sweep_tasks(robot: str, family: str, seeds) -> list:
    if family == "planar":
        return [PlanarBowl(s, **TASK_KW["trunk"]) for s in seeds]
    if family == "above":
        return [AboveBowl(s, **TASK_KW["trunk"]) for s in seeds]
    if family == "obstacles":   # at the speed of the constrained family (Pacman's 21.8 mm/s)
        return [BowlWithObstacles(s, speed=21.8, **TASK_KW["trunk"]) for s in seeds]
    return [make_task(TASK[robot], s, randomized=False, **TASK_KW[robot]) for s in seeds]


def model_costs(robot: str, model: str, costs) -> list[str]:
    """The distinct input costs ``model`` runs for the grid's ``costs`` (SAME_COST; and the
    zeroth order's "total" is its "target" where its static input, the origin's, is 0)."""
    same = dict(SAME_COST.get(model, {}))
    if model == "zeroth":
        row = closed_loop(robot)
        if not np.any(load_pretrained(row.recipe, model, row.interpolation).u_s0_):
            same["total"] = "target"
    return list(dict.fromkeys(c for c in (same.get(c, c) for c in costs) if c is not None))


def model_mpc(robot: str, model: str, settings, interpolation: str = "-") -> MPC:
    """The MPC of one model of the robot (the shipped file the leaderboard's entry uses;
    ``interpolation`` "-": the closed-loop row's)."""
    if model == "koopman":
        return MPC(load_koopman(robot), settings, name="koopman-mpc")
    if model == "tpwl":
        return MPC(load_tpwl(), settings, name="tpwl")
    row = closed_loop(robot, model=model)
    interp = row.interpolation if interpolation == "-" else interpolation
    return ASSMMPC(load_pretrained(row.recipe, model, interp), settings)


def _episode(robot, family, model, setting, task):
    base = closed_loop(robot, "free", "tuned", model).settings   # the model's own free row
    if family == "obstacles":
        base = base.replace(horizon=OBSTACLE_HORIZON)
    t0, c0 = time.perf_counter(), time.process_time()
    knobs = {k: v for k, v in setting.items() if k != "interpolation"}
    mpc = model_mpc(robot, model, base.replace(**knobs), setting.get("interpolation", "-"))
    r = run_episode(mpc, ENV[robot], seed=0, options={"task": task})
    m = r.metrics
    return {"model": model, **setting, "seed": task.seed, "ise": m["ise"],
            "max_violation": m["max_violation"], "violation_ratio": m["violation_ratio"],
            "solve_ms_median": m["solve_ms_median"], "solver_failures": m["solver_failures"],
            "obstacle_softened": m["obstacle_softened"], "diverged": bool(r.diverged),
            "wall_s": round(time.perf_counter() - t0, 2),
            "cpu_s": round(time.process_time() - c0, 2)}


def summarise(rows: list[dict], keys: list[str]) -> list[dict]:
    """One record per (model, setting): the median and quartiles of the ISE over the seeds,
    the failed share, and the score (median / the model's best median over the grid)."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["model"],) + tuple(r[k] for k in keys), []).append(r)
    out = []
    for (model, *setting), rs in groups.items():
        ise = np.array([math.inf if r["diverged"] else r["ise"] for r in rs], float)
        q25, med, q75 = (float(np.percentile(ise, q)) if np.all(np.isfinite(ise))
                         else float(np.quantile(ise, q / 100, method="nearest"))
                         for q in (25, 50, 75))
        failed = float(np.mean([r["max_violation"] > DEEP or r["diverged"] for r in rs]))
        out.append({"model": model, **dict(zip(keys, setting)), "n_seeds": len(rs),
                    "median_ise": med, "q25_ise": q25, "q75_ise": q75,
                    "iqr_rel": (q75 - q25) / med if 0 < med < math.inf else math.nan,
                    "failed_share": failed})
    best = {}
    for s in out:
        best[s["model"]] = min(best.get(s["model"], math.inf), s["median_ise"])
    for s in out:
        b = best[s["model"]]
        s["score"] = s["median_ise"] / b if 0 < b < math.inf else math.inf
    return sorted(out, key=lambda s: (s["model"], s["failed_share"], s["score"]))


def choose(summary: list[dict], model: str) -> dict | None:
    """The model's chosen record: the fewest failed seeds, then the lowest score, among the
    settings whose input cost does not follow the state (``None`` if it has none)."""
    ok = [s for s in summary if s["model"] == model and s.get("input_cost", "total") in STATELESS]
    return min(ok, key=lambda s: (s["failed_share"], s["score"]), default=None)


def leave_one_out(rows: list[dict], keys: list[str], model: str, chosen: dict) -> int:
    """How many seeds can be left out, one at a time, without changing the model's choice."""
    seeds = sorted({r["seed"] for r in rows})
    same = 0
    for s in seeds:
        c = choose(summarise([r for r in rows if r["seed"] != s], keys), model)
        same += c is not None and all(c[k] == chosen[k] for k in keys)
    return same


def _value(text: str):
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return {"True": True, "False": False}.get(text, text)


def rescored(paths, keys: list[str], jobs: list[tuple]) -> list[dict]:
    """The episodes of earlier per-episode CSVs that ``jobs`` would run (the last copy of
    each), in the jobs' order; raises naming what is missing."""
    want = [(m, *(setting[k] for k in keys), task.seed) for _, _, m, setting, task in jobs]
    found = {}
    for path in paths:
        with open(path, newline="") as f:
            for r in csv.DictReader(f):
                r = {k: _value(v) for k, v in r.items()}
                key = (r["model"], *(r[k] for k in keys), r["seed"])
                found[key] = r
    if missing := [k for k in want if k not in found]:
        raise SystemExit(f"{len(missing)} episodes are in no CSV given, e.g. {missing[:3]}")
    return [found[k] for k in want]      # in the order a run would give them


def _write(path: Path, rows: list[dict]) -> None:
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def _fmt(x) -> str:
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog=__doc__[__doc__.index("\n"):__doc__.index("Protocol")])
    ap.add_argument("--robot", choices=sorted(ENV), required=True)
    ap.add_argument("--family", choices=("free", "obstacles", "planar", "above"), default="free")
    ap.add_argument("--models", nargs="+", help="a subset of the robot's MPC models "
                    "(default: all of them, the protocol)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[101, 102, 103, 104, 105],
                    help="training seeds of the random-target generator (never 200-209)")
    ap.add_argument("--input-cost", nargs="+", choices=("total", "static", "target"),
                    help="the grid's input costs (default: total target)")
    ap.add_argument("--horizon", type=int, nargs="+", help="the grid's horizons (default: GRID)")
    ap.add_argument("--Ru", type=float, nargs="+", help="the grid's Ru values (default: GRID)")
    ap.add_argument("--obstacle-margin", type=float, nargs="+",
                    help="the obstacles family's margins [workspace units] (default: "
                         "OBSTACLE_GRID); widen it where a choice lies on its edge")
    ap.add_argument("--tip-offset", choices=("off", "on"), nargs="+",
                    help="the grid's tip offsets (the cost sees the predicted tips shifted by "
                         "the observed tip's offset from the model's; docs/mpc.md): 'off', 'on' "
                         "or both (default: GRID's, both; Koopman runs 'off' only: its state "
                         "holds the observed tip)")
    ap.add_argument("--observer", choices=("chart", "ekf", "mhe"), nargs="+",
                    help="also sweep the estimate of r0 (docs/mpc.md; 'chart' the model's own, "
                         "'ekf', 'mhe'; Koopman and TPWL have none to choose) (default: not "
                         "swept, each model's free row's)")
    ap.add_argument("--n-jobs", type=workers, default=1)
    ap.add_argument("--rescore", type=Path, nargs="+", metavar="CSV",
                    help="score the episodes of earlier runs' per-episode CSVs (those in this "
                    "grid, models and seeds) instead of running them; writes --out")
    ap.add_argument("--out", type=Path, help="the per-episode CSV (default: "
                    "benchmarks/results/mpc_sweep_<robot>_<family>.csv; the summary beside it)")
    args = ap.parse_args(argv)
    if args.family != "free" and args.robot != "trunk":
        ap.error(f"the {args.family} family exists for the trunk only")
    if any(200 <= s <= 209 for s in args.seeds):
        ap.error("seeds 200-209 are the test set: choose no setting on them")
    models = args.models or list(MODELS[args.robot])
    if bad := sorted(set(models) - set(MODELS[args.robot])):
        ap.error(f"unknown models for {args.robot}: {bad}; known: {MODELS[args.robot]}")
    grid = dict({"obstacles": OBSTACLE_GRID, "planar": CHECK_GRID, "above": CHECK_GRID}.get(
        args.family, GRID[args.robot]))
    for k in ("input_cost", "horizon", "Ru", "obstacle_margin"):
        if getattr(args, k) and k in grid:
            grid[k] = getattr(args, k)
    if args.tip_offset:
        grid["tip_offset"] = [v == "on" for v in dict.fromkeys(args.tip_offset)]
    if args.observer:
        grid["observer"] = list(dict.fromkeys(args.observer))
    keys = list(grid)
    tasks = sweep_tasks(args.robot, args.family, args.seeds)
    jobs = []
    for m in models:
        g = dict(grid, input_cost=model_costs(args.robot, m, grid["input_cost"]))
        if "interpolation" in g and m not in INTERPOLATED:
            g["interpolation"] = ["-"]          # none to choose: run once
        if "observer" in g and m not in SSM_MODELS:
            g["observer"] = ["chart"]           # the state is observed: run once
        if "tip_offset" in g and m == "koopman":
            g["tip_offset"] = [False]           # its state holds the observed tip: d = 0
        jobs += [(args.robot, args.family, m, dict(zip(keys, vals)), t)
                 for vals in itertools.product(*g.values()) for t in tasks]
    t0, c0 = time.perf_counter(), time.process_time()
    if args.rescore:
        rows = rescored(args.rescore, keys, jobs)
    else:
        rows = list(tqdm(Parallel(n_jobs=args.n_jobs, return_as="generator")(
            delayed(_episode)(*j) for j in jobs), total=len(jobs), desc="episodes"))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0   # cpu: this process's
    out = args.out or HERE / "results" / f"mpc_sweep_{args.robot}_{args.family}.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    summary = summarise(rows, keys)
    chosen = {m: choose(summary, m) for m in models}
    for s in summary:
        s["chosen"] = s is chosen[s["model"]]
    _write(out, rows)
    _write(out.with_name(out.stem + "_summary.csv"), summary)
    print(f"{args.robot} / {args.family}: ISE over seeds {args.seeds} per model, best first")
    cols = keys + ["median_ise", "q25_ise", "q75_ise", "iqr_rel", "failed_share", "score"]
    for m in models:
        print(f"-- {m}")
        print(" | ".join(cols))
        for s in (s for s in summary if s["model"] == m):
            print(" | ".join(_fmt(s[c]) for c in cols) + (" <- chosen" if s["chosen"] else ""))
    print(f"wrote {out} and its summary")
    for m in models:
        c = chosen[m]
        if c is None:
            print(f"{m}_chosen=none")
            continue
        for k in keys:
            print(f"{m}_{k}={c[k]}")
            vals = grid[k]
            if k in EDGE_KEYS and len(vals) > 1 and c[k] in (min(vals), max(vals)):
                print(f"{m}_{k}_at_grid_edge=True")
        print(f"{m}_score={c['score']:.3f}")
        print(f"{m}_median_ise={c['median_ise']:.4g}")
        print(f"{m}_iqr_ise={c['q75_ise'] - c['q25_ise']:.4g}")
        print(f"{m}_iqr_rel={c['iqr_rel']:.3f}")
        print(f"{m}_failed_share={c['failed_share']:.2f}")
        print(f"{m}_loo_same={leave_one_out(rows, keys, m, c)}/{len(args.seeds)}")
    print(f"episodes={len(rows)}")
    # each episode's own CPU time, summed (a machine's cost, whoever else shares it)
    print(f"episode_cpu_s={sum(r['cpu_s'] for r in rows):.0f}")
    if not args.rescore:
        print(f"wall_s={wall:.0f}")
        print(f"s_per_episode={wall / len(rows):.2f}")
        if args.n_jobs == 1:    # the workers' time is not this process's
            print(f"cpu_s={cpu:.0f}")


if __name__ == "__main__":
    main()
