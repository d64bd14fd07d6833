"""``assm-leaderboard``: run controllers on env ids and write tables and plots."""
from __future__ import annotations

import argparse
import csv
import io
import math
import os
import tempfile
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed
from tqdm import tqdm

import assm_gym  # noqa: F401  (registers the env ids)
from controllers import run_episode

from .entries import ENTRIES, REFERENCE, default_envs, make_controller

RESULTS = Path(__file__).parent / "results"
COLUMNS = ["env", "controller", "privileged", "seeds", "ise", "normalised_ise", "relative_ise",
           "rmse", "violation_ratio", "max_violation", "tube_fraction", "sync_tube_fraction",
           "solve_ms_median", "solve_ms_mean", "solve_ms_p95", "n_clipped", "diverged", "completed"]


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _run(controller: str, env_id: str, seed: int):
    return run_episode(make_controller(controller, env_id), env_id, seed=seed)


def aggregate(results) -> list[dict]:
    """One row per (env, controller): metrics averaged over seeds, relative ISE added."""
    groups: dict[tuple[str, str], list] = {}
    for r in results:
        groups.setdefault((r.env_id, r.controller), []).append(r)
    rows = []
    for (env_id, name), rs in groups.items():
        row = {"env": env_id.split("/")[-1], "controller": name, "privileged": rs[0].privileged,
               "seeds": len(rs)}
        for key in COLUMNS[4:]:  # the metric columns (relative_ise is added below)
            if key in rs[0].metrics:
                row[key] = float(np.mean([r.metrics[key] for r in rs]))
        row["diverged"] = int(sum(r.diverged for r in rs))
        rows.append(row)
    for row in rows:
        ref = REFERENCE.get(f"assm_gym/{row['env']}")
        ref_rows = [q for q in rows if q["env"] == row["env"] and q["controller"] == ref]
        row["relative_ise"] = row["ise"] / ref_rows[0]["ise"] if ref_rows else math.nan
    return rows


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.4g}"
    return str(v)


def to_markdown(rows: list[dict]) -> str:
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(_fmt(row.get(c, math.nan)) for c in COLUMNS) + " |" for row in rows]
    return ("# assm-gym leaderboard\n\nISE in workspace units^2 s (trunk mm, arms m, pendulum rad); "
            "relative ISE against the env's reference controller; solve times of act() in ms; "
            "privileged controllers read the simulator.\n\n" + "\n".join(lines) + "\n")


def to_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({c: row.get(c, "") for c in COLUMNS})
    return buf.getvalue()


def plot_paths(results) -> bytes:
    """A PNG: per env, the target and each controller's tip path (first seed)."""
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    envs = list(dict.fromkeys(r.env_id for r in results))
    fig = Figure(figsize=(9, 3.6 * len(envs)), dpi=100)
    axes = fig.subplots(len(envs), 2, squeeze=False)
    for row, env_id in zip(axes, envs):
        rs = [r for r in results if r.env_id == env_id]
        first = {}
        for r in rs:
            first.setdefault(r.controller, r)
        w = rs[0].tips.shape[1]
        views = [(0, 1), (0, 2)] if w == 3 else [(0, 1)]
        _, g = rs[0].task.samples(2001)
        for ax, (i, j) in zip(row, views):
            ax.plot(g[:, i], g[:, j], "k--", lw=1, label="target")
            for s in rs[0].task.obstacles:
                ax.add_patch(Circle((s.center[i], s.center[j]), s.radius, color="r", alpha=0.3))
            for name, r in first.items():
                ax.plot(r.tips[:, i], r.tips[:, j], lw=1.2, label=name)
            ax.set_title(f"{env_id.split('/')[-1]}  ({'xyz'[i]}-{'xyz'[j]})" if w == 3
                         else env_id.split("/")[-1])
            ax.set_aspect("equal", adjustable="datalim")
        row[0].legend(fontsize=7)
        if len(views) == 1:
            for name, r in first.items():
                row[1].plot(r.t, np.linalg.norm(r.tips - r.targets, axis=1), label=name)
            row[1].set_xlabel("t [s]")
            row[1].set_ylabel("tracking error")
            row[1].set_yscale("log")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="assm-leaderboard",
        description="Run controllers on tracking envs through the harness; write "
                    "leaderboard.md, leaderboard.csv and paths.png.")
    parser.add_argument("--envs", nargs="+", default=None,
                        help="env ids (default: every env an entry runs on)")
    parser.add_argument("--controllers", nargs="+", default=None,
                        help=f"controller names (default: all of {sorted(ENTRIES)})")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="episode seeds")
    parser.add_argument("--n-jobs", type=int, default=1, help="parallel episodes (joblib)")
    parser.add_argument("--out", type=Path, default=RESULTS, help="output folder")
    args = parser.parse_args(argv)

    envs = [e if e.startswith("assm_gym/") else f"assm_gym/{e}" for e in (args.envs or default_envs())]
    names = args.controllers or list(ENTRIES)
    for n in names:
        if n not in ENTRIES:
            parser.error(f"unknown controller {n!r}; valid: {sorted(ENTRIES)}")
    jobs = [(n, e, s) for e in envs for n in names if e in ENTRIES[n][1] for s in args.seeds]
    if not jobs:
        parser.error("no (controller, env) pair to run: see leaderboard/entries.py")
    results = list(tqdm(Parallel(n_jobs=args.n_jobs, return_as="generator")(
        delayed(_run)(*job) for job in jobs), total=len(jobs), desc="episodes"))
    rows = aggregate(results)
    atomic_write(args.out / "leaderboard.md", to_markdown(rows).encode())
    atomic_write(args.out / "leaderboard.csv", to_csv(rows).encode())
    atomic_write(args.out / "paths.png", plot_paths(results))
    print(to_markdown(rows))
    print(f"wrote {args.out}/leaderboard.md, leaderboard.csv, paths.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
