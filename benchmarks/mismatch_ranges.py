"""The mismatch condition's ranges and K, chosen on training tasks (never the evaluation tracks).

On the MPC sweep's training tasks of each robot (``*-Random-v0``'s generator at task seeds
101, 102, ...: benchmarks/mpc_sweep.py; not the test seeds 200-209 nor the seven tracks),
every named entry runs on the nominal robot and on ``--draws`` robots drawn from the
default ranges of :data:`leaderboard.mismatch.RANGES` scaled by each of ``--scales`` (0.5:
half-widths halved). Per robot, entry and scale it prints the ratio of mismatched to
nominal ISE (median and interquartile range over seeds and draws), the share of episodes
that failed, and how far the median over the first K draws of each seed lies from the
median over all of them (K = 1 .. draws): the figure that sets K.

The rule (docs/mismatch.md): keep a robot's ranges if every drawn episode
finishes at both scales (the perturbed physics stays valid and trackable) and the ratio's
interquartile range is wider at scale 1 than at 0.5 for every studied entry (the ranges
move the ISE); the K columns show how far a median over K draws is from the median over
all of them (docs/mismatch.md: no K below 6 is within 10% everywhere; K = 3 is the
default for cost).

    python benchmarks/mismatch_ranges.py --robots double_pendulum short_arm long_arm trunk \
        --controllers assm-mpc koopman-mpc --seeds 101 102 --draws 6 --max-steps 500 --n-jobs 2
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

from controllers import run_episode  # noqa: E402
from assm_gym.tasks import make_task  # noqa: E402
from leaderboard.entries import ENTRIES  # noqa: E402
from leaderboard.mismatch import RANGES  # noqa: E402
from mpc_sweep import ENV, TASK, TASK_KW  # noqa: E402

TRACK_OF = {"double_pendulum": "assm_gym/DoublePendulum-Track-v0",
            "trunk": "assm_gym/Trunk-SphericalRandom-v0",
            "short_arm": "assm_gym/ShortArm-Trifolium-v0", "long_arm": "assm_gym/LongArm-Spiral-v0"}


def episode(name: str, robot: str, seed: int, randomize, robot_seed, max_steps: int) -> float:
    """ISE of entry ``name`` on the training task of ``seed`` (nan if it failed)."""
    env_id = ENV[robot]
    task = make_task(TASK[robot], seed, randomized=False, **TASK_KW[robot])
    kwargs = {"max_episode_steps": max_steps, **({"randomize": randomize} if randomize else {})}
    options = {"task": task, **({"robot_seed": robot_seed} if randomize else {})}
    try:
        # the entry's controller of the robot's track (its row of the closed-loop table)
        ctrl = ENTRIES[name].factory(TRACK_OF[robot])
        r = run_episode(ctrl, env_id, seed=0, options=options, env_kwargs=kwargs)
    except Exception as exc:  # noqa: BLE001  (counted as a failure)
        print(f"  {name} {robot} seed {seed} draw {robot_seed}: {type(exc).__name__}: {exc}",
              file=sys.stderr)
        return math.nan
    return math.nan if r.diverged else float(r.metrics["ise"])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", nargs="+", default=list(RANGES), choices=list(RANGES))
    p.add_argument("--controllers", nargs="+", default=["assm-mpc", "koopman-mpc"])
    p.add_argument("--seeds", type=int, nargs="+", default=[101, 102])
    p.add_argument("--draws", type=int, default=6)
    p.add_argument("--scales", type=float, nargs="+", default=[0.5, 1.0])
    p.add_argument("--max-steps", type=int, default=500)
    p.add_argument("--out", type=Path, default=ROOT / "benchmarks/results/mismatch_ranges.json")
    p.add_argument("--n-jobs", type=int, default=1, help="episodes run in parallel (default 1)")
    a = p.parse_args(argv)
    t0 = time.perf_counter()
    # every episode of the study, nominal ones with spec None; run in parallel, in order
    cells = [(robot, name, seed)
             for robot in a.robots for name in a.controllers for seed in a.seeds]
    jobs = [(robot, name, seed, None, None, None) for robot, name, seed in cells]
    jobs += [(robot, name, seed, scale, {k: scale * v for k, v in RANGES[robot].items()}, (seed, k))
             for robot, name, seed in cells for scale in a.scales for k in range(a.draws)]
    ises = Parallel(n_jobs=a.n_jobs)(delayed(episode)(name, robot, seed, spec, draw, a.max_steps)
                                     for robot, name, seed, _, spec, draw in jobs)
    nominal = {job[:3]: ise for job, ise in zip(jobs, ises) if job[3] is None}
    results = [{"robot": robot, "controller": name, "seed": seed, "scale": scale, "draw": draw[1],
                "nominal_ise": nominal[robot, name, seed], "ise": ise,
                "ratio": ise / nominal[robot, name, seed]}
               for (robot, name, seed, scale, _, draw), ise in zip(jobs, ises) if scale is not None]
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps({"args": {k: (str(v) if isinstance(v, Path) else v)
                                          for k, v in vars(a).items()},
                                 "ranges": RANGES, "episodes": results}, indent=1) + "\n")
    print(f"{'robot':16s} {'controller':12s} scale  ratio median [IQR]    failed  "
          + "  ".join(f"K={k}" for k in range(1, a.draws + 1)))
    for robot in a.robots:
        for name in a.controllers:
            for scale in a.scales:
                rs = [r for r in results if (r["robot"], r["controller"], r["scale"]) == (robot, name, scale)]
                v = np.array([r["ratio"] for r in rs], float)
                ok = v[np.isfinite(v)]
                med, q1, q3 = np.percentile(ok, [50, 25, 75]) if ok.size else (math.nan,) * 3
                ks = []
                for K in range(1, a.draws + 1):
                    sub = np.array([r["ratio"] for r in rs if r["draw"] < K], float)
                    sub = sub[np.isfinite(sub)]
                    ks.append(abs(np.median(sub) / med - 1) if sub.size and med else math.nan)
                print(f"{robot:16s} {name:12s} {scale:5.2f}  {med:6.3f} [{q1:.3f}, {q3:.3f}]  "
                      f"{np.sum(~np.isfinite(v))}/{v.size}   " + "  ".join(f"{x:4.0%}" for x in ks))
                tag = f"{robot}_{name.replace('-', '_')}_x{scale:g}"
                print(f"{tag}_ratio_median={med:.4g}", file=sys.stderr)
    print(f"wall_s={time.perf_counter() - t0:.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
