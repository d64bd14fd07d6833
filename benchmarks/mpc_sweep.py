"""The recorded sweep that chooses the MPC's "tuned" settings, on training tasks only.

    python benchmarks/mpc_sweep.py --robot trunk                     # ~5 min on 2 cores
    python benchmarks/mpc_sweep.py --robot trunk --family obstacles
    python benchmarks/mpc_sweep.py --robot trunk --family planar     # the planar row's cost
    python benchmarks/mpc_sweep.py --robot trunk --family above      # a check: out of reach
    python benchmarks/mpc_sweep.py --robot short_arm --n-jobs 2

Protocol (the same for every robot and every model variant, so no variant is favoured):
the tasks are seeds of the robot's random-target task (``*-Random-v0``'s generator,
seeds 101, 102, ...), never the seven evaluation tracks; for the trunk's other families
the same bowl tracks changed as the family asks: "obstacles" at the constrained family's
speed (21.8 mm/s) with five spheres cut into them as the Pacman-with-obstacles recipe
places them; "planar" scored in x-y with the target in the plane z = 0 (below the bowl
off centre, as a planar track has it); "above" lifted 10 mm out of the static bowl.
Every setting of the grid runs every aSSM variant (adiabatic, first, zeroth order) on
every seed; a variant's score of a setting is its median ISE over the seeds divided by
its best median ISE over the grid; a setting's score is the geometric mean over the
variants (a diverged run counts as an infinite ISE; obstacles family: a seed with a
violation deeper than 0.05 mm counts as failed, and the share of failed runs is compared
first). The setting with the lowest score is chosen among those whose input cost has a
centre that does not follow the state ("total", the paper's ||u||, or "target", the
deviation from the model's static input at each target; "static", the deviation from
the static input of the current state, is swept for the record: see docs/mpc.md), one
per (robot, family), and written into controllers/mpc/settings.py by hand (its TABLE
cites this sweep). The planar and above families keep the free row's horizon and Ru and
sweep the input cost only; "above" is a check with no row of its own. Results go to
``benchmarks/results/mpc_sweep_<robot>_<family>.csv``; the last lines are the chosen
settings as name=value.
"""
from __future__ import annotations

import argparse
import csv
import itertools
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402
from joblib import Parallel, delayed  # noqa: E402
from tqdm import tqdm  # noqa: E402

import assm_gym  # noqa: E402,F401
from assm_gym.tasks import Sphere, SphericalRandom, make_task  # noqa: E402
from controllers import load_pretrained, run_episode  # noqa: E402
from controllers.assm_mpc import ASSMMPC  # noqa: E402
from controllers.mpc import closed_loop  # noqa: E402

HERE = Path(__file__).resolve().parent
ENV = {"double_pendulum": "assm_gym/DoublePendulum-Random-v0", "trunk": "assm_gym/Trunk-Random-v0",
       "short_arm": "assm_gym/ShortArm-Random-v0", "long_arm": "assm_gym/LongArm-Random-v0"}
TASK = {"double_pendulum": "pendulum_random", "trunk": "trunk_random",
        "short_arm": "short_arm_random", "long_arm": "long_arm_random"}
# grids: horizon (control steps) x Ru (per input unit^2) x the input cost ("total" is the
# paper's ||u||, "static" the deviation from the local static input, "target" from the
# model's static input at each target; for the zeroth order, whose static input is the
# origin's, all three are the same), Qz fixed at the paper's (only Qz / Ru matters for a
# given horizon); obstacles: the margin [workspace units] x the input cost
GRID = {
    "double_pendulum": dict(horizon=[5, 10], Ru=[1e-1, 1e-2, 1e-3],
                            input_cost=["total", "static", "target"]),
    "trunk": dict(horizon=[2, 5], Ru=[1e-3, 1e-4, 1e-5, 1e-6],
                  input_cost=["total", "static", "target"]),
    "short_arm": dict(horizon=[5, 10], Ru=[1e-4, 1e-5, 1e-6, 1e-7],
                      input_cost=["total", "static", "target"]),
    # the long arm's episodes are the slowest: the paper's 0.1 s horizon only
    "long_arm": dict(horizon=[5], Ru=[1e-5, 1e-6, 1e-7], input_cost=["total", "static", "target"]),
}
# the random-target generator with fewer Perlin cells over a proportionally shorter
# episode (the same target speed; a sweep of this machine's affordable length)
TASK_KW = {"double_pendulum": dict(period=15.0, n_cells=2), "trunk": dict(n_cells=4),
           "short_arm": dict(n_cells=2), "long_arm": dict(n_cells=1)}
OBSTACLE_GRID = dict(obstacle_margin=[0.1, 0.25, 0.5], input_cost=["total", "static", "target"])
# the check families (planar: x-y scored, the plane z = 0 below the bowl, as a planar
# track has it; above: the bowl lifted out of reach): the chosen point with each cost
CHECK_GRID = dict(input_cost=["total", "static", "target"])
LIFT = 10.0          # [mm] the above family's height over the bowl (reached in the first 2 s)
VARIANTS = ("adiabatic", "first", "zeroth")
STATELESS = ("total", "target")   # input costs whose centre does not follow the state
DEEP = 0.05          # [mm] a violation deeper than this fails an obstacles run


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


def _episode(robot, family, variant, setting, task):
    row = closed_loop(robot, "obstacles" if family == "obstacles" else "free")
    model = load_pretrained(row.recipe, variant, row.interpolation)
    mpc = ASSMMPC(model, row.settings, **setting)
    r = run_episode(mpc, ENV[robot], seed=0, options={"task": task})
    m = r.metrics
    return {"variant": variant, **setting, "seed": task.seed, "ise": m["ise"],
            "max_violation": m["max_violation"], "violation_ratio": m["violation_ratio"],
            "solve_ms_median": m["solve_ms_median"], "solver_failures": m["solver_failures"],
            "obstacle_softened": m["obstacle_softened"],
            "diverged": bool(r.diverged)}


def score(rows: list[dict], keys: list[str]) -> list[tuple]:
    """(setting, failed share, score) per setting, best first (the module's protocol)."""
    settings = sorted({tuple(r[k] for k in keys) for r in rows})
    med = {}
    for s in settings:
        for v in VARIANTS:
            rs = [r for r in rows if r["variant"] == v and tuple(r[k] for k in keys) == s]
            if rs:
                ise = [math.inf if r["diverged"] else r["ise"] for r in rs]
                med[s, v] = (float(np.median(ise)),
                             float(np.mean([r["max_violation"] > DEEP or r["diverged"] for r in rs])))
    best = {v: min(med[s, v][0] for s in settings if (s, v) in med) for v in VARIANTS
            if any((s, v) in med for s in settings)}
    out = []
    for s in settings:
        vs = [v for v in best if (s, v) in med]
        failed = float(np.mean([med[s, v][1] for v in vs]))
        with np.errstate(invalid="ignore", divide="ignore"):
            g = float(np.exp(np.mean([np.log(med[s, v][0] / best[v]) for v in vs])))
        g = g if np.isfinite(g) else math.inf       # a variant diverged on most seeds
        out.append((s, failed, g))
    return sorted(out, key=lambda x: (x[1], x[2]))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", choices=sorted(ENV), required=True)
    ap.add_argument("--family", choices=("free", "obstacles", "planar", "above"), default="free")
    ap.add_argument("--seeds", type=int, nargs="+", default=[101, 102])
    ap.add_argument("--n-jobs", type=int, default=1)
    args = ap.parse_args(argv)
    if args.family != "free" and args.robot != "trunk":
        ap.error(f"the {args.family} family exists for the trunk only")
    grid = {"obstacles": OBSTACLE_GRID, "planar": CHECK_GRID, "above": CHECK_GRID}.get(
        args.family, GRID[args.robot])
    keys = list(grid)
    settings = [dict(zip(keys, vals)) for vals in itertools.product(*grid.values())]
    tasks = sweep_tasks(args.robot, args.family, args.seeds)
    jobs = [(args.robot, args.family, v, s, t) for s in settings for v in VARIANTS for t in tasks]
    rows = list(tqdm(Parallel(n_jobs=args.n_jobs, return_as="generator")(
        delayed(_episode)(*j) for j in jobs), total=len(jobs), desc="episodes"))
    out = HERE / "results" / f"mpc_sweep_{args.robot}_{args.family}.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, out)
    print(f"{args.robot} / {args.family}: median ISE over seeds {args.seeds} per variant")
    print(" | ".join(keys + list(VARIANTS) + ["failed share", "score"]))
    ranked = score(rows, keys)
    for s, failed, g in ranked:
        meds = []
        for v in VARIANTS:
            ise = [r["ise"] for r in rows if r["variant"] == v and tuple(r[k] for k in keys) == s]
            meds.append(f"{np.median(ise):.4g}")
        print(" | ".join([str(x) for x in s] + meds + [f"{failed:.2f}", f"{g:.3f}"]))
    print(f"wrote {out}")
    # "static" is swept for the record only: its centre, the static input of the state
    # the robot is in, follows the state, so input directions the tracking cost does not
    # see (redundant inputs, unscored axes, unreachable targets) drift (docs/mpc.md);
    # "total" and "target" have centres that do not depend on the state
    chosen = next(s for s, _, _ in ranked
                  if "input_cost" not in keys or s[keys.index("input_cost")] in STATELESS)
    for k, v in zip(keys, chosen):
        print(f"chosen_{k}={v}")


if __name__ == "__main__":
    main()
