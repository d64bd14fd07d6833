"""``assm-leaderboard``: every entry on every track over seeds, cached, with tables and plots."""
from __future__ import annotations

import argparse
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
from tqdm import tqdm

import assm_gym  # noqa: F401  (registers the env ids)

from . import backends, plots, reports
from .cache import EpisodeCache, atomic_write, code_version, episode_key
from .entries import ENTRIES, FULL_SEEDS, NOISE, QUICK_ENVS, QUICK_SEEDS, default_envs
from .grid import NOISE_LEVELS, build_jobs

RESULTS = Path(__file__).parent / "results"
FIGURES = "figures"

_QUICK = textwrap.fill(", ".join(e.split("/")[-1] for e in QUICK_ENVS), 76,
                       break_on_hyphens=False, initial_indent=" " * 11, subsequent_indent=" " * 11)
EPILOG = f"""\
modes:
  --quick  every entry (but the slow ones: Entry.quick) on these envs, seeds {list(QUICK_SEEDS)}, full-length episodes, with and
           without the paper's noise (what `make leaderboard` runs; minutes on 2 cores):
{_QUICK}
  --full   every entry on every env it runs on, seeds {list(FULL_SEEDS)}, both noise levels
  neither  --envs (default: every env an entry runs on) x --seeds (default 0)
  --envs/--controllers/--seeds given with a mode override the mode's choice.

noise: "none" and "paper": the paper's feedback-noise bound per env
  ({', '.join(f"{k.split('/')[-1]} {v:g}" for k, v in NOISE.items())}, workspace units;
  the env widens the tube by the bound); "paper" runs only on those envs.

cache: every finished episode is stored in --cache (default OUT/cache) under a key of
  (entry, env id, seed, noise, --max-steps, code version, model files); a rerun skips
  stored episodes and an interrupted run (Ctrl-C) resumes. Failed episodes are stored
  too (status column); --retry-failed runs them again.

outputs in OUT (each written atomically, 0644, after the grid has finished):
  episodes.csv     one row per episode (metrics of the harness, relative ISE against
                   the aSSM MPC and zero input, status and error)
  leaderboard.csv  per (env, noise, controller): median, q25, q75 over seeds
  leaderboard.md   a table per track, controllers ranked by median ISE
  figures/*.png    per track: paths (target, tube, obstacles), z(t) (3-D trunk tracks),
                   relative-ISE bars, Pareto plot of mean solve time against ISE

entries: {', '.join(ENTRIES)} (leaderboard/entries.py)
"""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="assm-leaderboard", epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Run every leaderboard entry on the tracking envs through the episode "
                    "harness, over seeds and feedback-noise levels, and write tables and "
                    "figures.")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="the quick subset (see below)")
    mode.add_argument("--full", action="store_true", help="the whole grid over several seeds")
    p.add_argument("--envs", nargs="+", metavar="ID",
                   help="env ids, with or without the 'assm_gym/' prefix")
    p.add_argument("--controllers", nargs="+", metavar="NAME",
                   help=f"entry names (default: all of {', '.join(ENTRIES)})")
    p.add_argument("--seeds", type=int, nargs="+", metavar="S", help="episode seeds (>= 0)")
    p.add_argument("--noise", nargs="+", choices=NOISE_LEVELS, default=list(NOISE_LEVELS),
                   help="feedback-noise levels (default: both)")
    p.add_argument("--max-steps", type=int, metavar="N",
                   help="truncate every episode after N control steps (smoke runs; "
                        "the scores then cover the first N steps only)")
    p.add_argument("--n-jobs", type=int, default=1,
                   help="parallel episodes of the local backend (joblib processes; -1: all cores)")
    p.add_argument("--backend", choices=backends.BACKENDS, default="local",
                   help="local processes (default) or a Dask distributed cluster")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="the Dask scheduler's address (e.g. tcp://host:8786), with --backend dask")
    p.add_argument("--out", type=Path, default=RESULTS,
                   help="output folder (default: leaderboard/results/ of the package)")
    p.add_argument("--cache", type=Path, help="episode cache folder (default OUT/cache)")
    p.add_argument("--retry-failed", action="store_true",
                   help="run again the stored episodes that failed (status error or diverged)")
    return p


def _env_ids(parser, names) -> list[str]:
    valid = sorted(k for k in gym.registry if k.startswith("assm_gym/"))
    ids = [n if n.startswith("assm_gym/") else f"assm_gym/{n}" for n in names]
    unknown = [n for n, i in zip(names, ids) if i not in valid]
    if unknown:
        parser.error(f"unknown env id(s) {unknown}; valid: "
                     f"{[v.split('/', 1)[1] for v in valid]}")
    return list(dict.fromkeys(ids))


def _check_writable(parser, folder: Path, what: str) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".write-test"
        atomic_write(probe, b"")
        probe.unlink()
    except OSError as exc:
        parser.error(f"cannot write the {what} folder {folder}: {exc.strerror or exc}")


def _arguments(argv):
    """Parse and check every argument; fails (exit 2) before any episode runs."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.controllers:
        unknown = [n for n in args.controllers if n not in ENTRIES]
        if unknown:
            parser.error(f"unknown controller(s) {unknown}; valid: {list(ENTRIES)}")
    default = [n for n, e in ENTRIES.items() if e.quick or not args.quick]
    entries = [ENTRIES[n] for n in dict.fromkeys(args.controllers or default)]
    if args.envs:
        envs = _env_ids(parser, args.envs)
    else:
        envs = list(QUICK_ENVS) if args.quick else default_envs(entries)
    seeds = args.seeds or list(FULL_SEEDS if args.full else QUICK_SEEDS if args.quick else [0])
    if any(s < 0 for s in seeds):
        parser.error(f"seeds must be >= 0, got {seeds}")
    if args.n_jobs == 0 or args.n_jobs < -1:
        parser.error(f"--n-jobs must be >= 1 (or -1 for all cores), got {args.n_jobs}")
    if args.max_steps is not None and args.max_steps < 1:
        parser.error(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.backend == "dask":
        if not args.scheduler:
            parser.error("--backend dask needs --scheduler ADDRESS")
        try:
            from distributed import Client
        except ImportError:
            parser.error('--backend dask needs dask.distributed: pip install "assm-gym[dist]"')
        try:
            Client(args.scheduler, timeout=5, set_as_default=False).close()
        except (OSError, ValueError, TypeError) as exc:
            parser.error(f"cannot reach the Dask scheduler {args.scheduler!r}: {exc}")
    elif args.scheduler:
        parser.error("--scheduler is for --backend dask")
    args.cache = args.cache or args.out / "cache"
    _check_writable(parser, args.out, "output")
    _check_writable(parser, args.cache, "cache")
    jobs = build_jobs(entries, envs, list(dict.fromkeys(seeds)), args.noise, args.max_steps)
    if not jobs:
        parser.error(f"no episode to run: none of {[e.name for e in entries]} runs on "
                     f"{[e.split('/')[-1] for e in envs]} (see leaderboard/entries.py)")
    idle = [e.split("/")[-1] for e in envs if not any(j.env_id == e for j in jobs)]
    if idle:
        print(f"note: no selected controller runs on {idle}", file=sys.stderr)
    return args, jobs


def run_grid(jobs, cache: EpisodeCache, backend="local", n_jobs=1, scheduler=None,
             retry_failed=False) -> list[dict]:
    """Every job's record, from the cache or run (and stored as soon as it finishes)."""
    keyed = [replace(j, key=episode_key(j.entry, j.env_id, j.seed, j.noise_bound,
                                        {"max_steps": j.max_steps})) for j in jobs]
    records: dict[str, dict] = {}
    for job in keyed:
        record = cache.get(job)
        if record is not None and not (retry_failed and record["row"]["status"] != "ok"):
            records[job.key] = record
    todo = [j for j in keyed if j.key not in records]
    print(f"{len(keyed)} episodes: {len(keyed) - len(todo)} stored in {cache.folder}, "
          f"{len(todo)} to run", file=sys.stderr)
    bar = tqdm(total=len(keyed), initial=len(keyed) - len(todo), desc="episodes", unit="ep")
    try:
        for job, record in backends.run(todo, backend, n_jobs, scheduler):
            cache.put(job, record)
            records[job.key] = record
            bar.set_postfix_str(f"{job.entry.name} {job.env_id.split('/')[-1]}: "
                                f"{record['row']['status']}", refresh=False)
            bar.update()
    finally:
        bar.close()
    return [records[j.key] for j in keyed]


def _figures(records, cells) -> tuple[dict[str, bytes], dict[str, list[tuple[str, str]]]]:
    """Every PNG: (path relative to OUT -> bytes, env id -> [(label, path)])."""
    palette = plots.colors(r["row"]["controller"] for r in records)
    pngs: dict[str, bytes] = {}
    links: dict[str, list[tuple[str, str]]] = {}

    def put(env_id, label, name, data):
        pngs[f"{FIGURES}/{name}"] = data
        links.setdefault(env_id, []).append((label, f"{FIGURES}/{name}"))

    for env_id, noise in dict.fromkeys((r["row"]["env_id"], r["row"]["noise"]) for r in records):
        short = env_id.split("/")[-1]
        first: dict[str, dict] = {}  # per controller, its lowest seed that has a path
        for r in sorted(records, key=lambda r: r["row"]["seed"]):
            row = r["row"]
            if row["env_id"] == env_id and row["noise"] == noise and r["tips"] is not None:
                first.setdefault(row["controller"], r)
        if not first:
            continue
        shown = list(first.values())
        suffix = "" if noise == "none" else f"-{noise}-noise"
        put(env_id, "paths" + suffix.replace("-", " "), f"{short}-paths{suffix}.png",
            plots.paths(env_id, noise, shown, palette))
        if shown[0]["task"].robot == "trunk" and shown[0]["tips"].shape[1] == 3:
            put(env_id, "z(t)" + suffix.replace("-", " "), f"{short}-z{suffix}.png",
                plots.z_of_t(env_id, noise, shown, palette))
    for env_id in dict.fromkeys(c["env_id"] for c in cells):
        cs = [c for c in cells if c["env_id"] == env_id]
        short = env_id.split("/")[-1]
        units = next((r["task"].units for r in records
                      if r["row"]["env_id"] == env_id and r["task"] is not None), "")
        put(env_id, "relative ISE", f"{short}-relative-ise.png", plots.relative_bars(env_id, cs, palette))
        put(env_id, "Pareto", f"{short}-pareto.png", plots.pareto(env_id, cs, palette, units))
    return pngs, links


def write_outputs(records: list[dict], out: Path, header: str = "") -> list[Path]:
    """episodes.csv, leaderboard.csv, leaderboard.md and figures/ in ``out``.

    Everything is drawn first and written only then (each file atomically), and PNGs of
    earlier runs that this run does not draw are removed, so the set stays consistent.
    """
    rows = reports.add_relative_ise([dict(r["row"]) for r in records])
    cells = reports.aggregate(rows)
    files, links = _figures(records, cells)
    units = {r["row"]["env_id"]: r["task"].units for r in records if r["task"] is not None}
    files["episodes.csv"] = reports.to_csv(rows, reports.episode_columns(rows)).encode()
    files["leaderboard.csv"] = reports.to_csv(cells, reports.cell_columns(cells)).encode()
    files["leaderboard.md"] = reports.to_markdown(cells, units, links, header).encode()
    for name, data in files.items():
        atomic_write(out / name, data)
    written = {out / name for name in files}
    if (out / FIGURES).is_dir():
        for stale in set((out / FIGURES).glob("*.png")) - written:
            stale.unlink()
    return sorted(written)


def main(argv=None) -> int:
    args, jobs = _arguments(argv)
    cache = EpisodeCache(args.cache)
    try:
        records = run_grid(jobs, cache, args.backend, args.n_jobs, args.scheduler, args.retry_failed)
    except KeyboardInterrupt:
        print(f"\ninterrupted: finished episodes are stored in {cache.folder}; rerun the same "
              "command to resume", file=sys.stderr)
        return 130
    seeds = sorted({j.seed for j in jobs})
    header = (f"Grid: {len(jobs)} episodes, seeds {seeds}, noise {sorted({j.noise for j in jobs})}"
              + (f", truncated at {jobs[0].max_steps} steps" if jobs[0].max_steps else "")
              + f"; code version `{code_version()}`. Command: `assm-leaderboard "
              + " ".join(argv if argv is not None else sys.argv[1:]) + "`.")
    written = write_outputs(records, args.out, header)
    failed = [r["row"] for r in records if r["row"]["status"] != "ok"]
    print((args.out / "leaderboard.md").read_text())
    for row in failed:
        print(f"failed: {row['controller']} on {row['env_id']} seed {row['seed']} noise "
              f"{row['noise']}: {row['status']} ({row['error']})", file=sys.stderr)
    print(f"wrote {len(written)} files in {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
