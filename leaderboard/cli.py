"""``assm-leaderboard``: every entry on every track over seeds, cached, with tables and plots.

A run writes its output set into an untracked folder (``leaderboard/output/<mode>/``)
as a whole and ends by comparing its episodes with the committed reference
(``leaderboard/reference/``, :mod:`leaderboard.reference`), which only
``--update-reference`` writes.
"""
from __future__ import annotations

import argparse
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
from tqdm import tqdm

import assm_gym  # noqa: F401  (registers the env ids)
from controllers.cli import workers
from controllers.mpc import env_family

from . import backends, external, manifest, reference
from .cache import EpisodeCache, atomic_write, code_version, episode_key
from .entries import (ENTRIES, FULL_SEEDS, GENERALISATION_SEEDS, QUICK_ENVS, QUICK_SEEDS,
                      RANDOM_ENVS, default_envs, generalisation_envs, robots_of)
from .grid import NOISE_LEVELS, build_jobs, dropped_seeds
from .help import GENERALISATION_SPAN, MODES, epilog
from .mismatch import DRAWS as MISMATCH_DRAWS
from .mismatch import jobs as mismatch_jobs_of, nominal_jobs as mismatch_nominal_jobs
from .outputs import MARKER, build_outputs, write_folder


def output_root(package_dir: Path = Path(__file__).resolve().parent) -> Path:
    """Where runs write by default: ``leaderboard/output/`` in a source checkout (git
    ignores it), ``./leaderboard-output/`` in the working folder where the package is
    installed (a run writes nothing into site-packages)."""
    if (package_dir.parent / "pyproject.toml").is_file():
        return package_dir / "output"
    return Path.cwd() / "leaderboard-output"


OUTPUT = output_root()
CACHE = OUTPUT / "cache"



def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="assm-leaderboard", epilog=epilog(), formatter_class=argparse.RawDescriptionHelpFormatter,
        description=textwrap.fill(
            "Run every leaderboard entry on the tracking envs through the episode harness, "
            "over seeds and feedback-noise levels, write tables and figures, and compare "
            "them with the committed reference.", 86))
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--quick", action="store_true", help="the quick subset (see below)")
    mode.add_argument("--full", action="store_true",
                      help="the whole grid over several seeds, with the generalisation grid")
    mode.add_argument("--generalisation", action="store_true",
                      help=f"the generalisation grid alone: seeds {GENERALISATION_SPAN} of "
                           "each robot's random-target env")
    mode.add_argument("--mismatch", action="store_true",
                      help="the mismatch condition alone: every entry on every track on "
                           "drawn robots (part of --full)")
    p.add_argument("--envs", nargs="+", metavar="ID",
                   help="env ids, with or without the 'assm_gym/' prefix (default: the mode's)")
    p.add_argument("--controllers", nargs="+", metavar="NAME",
                   help=f"entry names (default: all of {', '.join(ENTRIES)}; --quick: the "
                        "quick ones), or installed packages' entries (--list)")
    p.add_argument("--seeds", type=int, nargs="+", metavar="S",
                   help="episode seeds, >= 0 (default: the mode's; neither mode: 0)")
    p.add_argument("--noise", nargs="+", choices=NOISE_LEVELS, default=list(NOISE_LEVELS),
                   help="feedback-noise levels (default: both)")
    p.add_argument("--draws", type=int, default=None, metavar="K",
                   help="robots drawn per track and seed in the mismatch condition (--full, "
                        f"--mismatch; default: {MISMATCH_DRAWS})")
    p.add_argument("--no-mismatch", action="store_true",
                   help="--full without the mismatch condition (the nominal grid: tracks, "
                        "noise and generalisation; not with --update-reference, whose "
                        "reference holds it)")
    p.add_argument("--max-steps", type=int, metavar="N",
                   help="truncate every episode after N control steps (smoke runs; "
                        "the scores then cover the first N steps only; default: none)")
    p.add_argument("--n-jobs", type=workers, default=1,
                   help="parallel episodes of the local backend (joblib processes; -1: all "
                        "cores; default: 1)")
    p.add_argument("--backend", choices=backends.BACKENDS, default="local",
                   help="local processes (default) or a Dask distributed cluster")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="the Dask scheduler's address (e.g. tcp://host:8786), with --backend "
                        "dask (default: none)")
    p.add_argument("--out", type=Path,
                   help=f"output folder, replaced as a whole (default: {OUTPUT}/MODE; "
                        "MODE-yours for a run with entries of your own, so that it leaves "
                        "the mode's board as it is)")
    p.add_argument("--cache", type=Path, default=CACHE,
                   help=f"episode cache folder (default: {CACHE})")
    p.add_argument("--retry-failed", action="store_true",
                   help="run again the stored episodes that failed (status failed or diverged)")
    p.add_argument("--rtol", type=float, default=reference.DEFAULT_RTOL,
                   help="relative tolerance of the reproduction check "
                        f"(default: {reference.DEFAULT_RTOL:g})")
    ext = p.add_argument_group(
        "your own entries (docs/leaderboard.md): scored against the committed reference, "
        "whose rows are merged in unless --rerun-reference")
    ext.add_argument("--entry", action="append", default=[], metavar="[NAME=]PATH[@WHERE]",
                     help="a controller of yours: PATH is pkg.module:attr or file.py:attr, a "
                          "factory(env_id) -> Controller or a Controller subclass; NAME the row "
                          "(default: its name); WHERE robots or env ids, comma separated "
                          f"(default: every track of the robots it allows); repeatable")
    ext.add_argument("--agent", action="append", default=[], metavar="[NAME=]MODEL.zip[@WHERE]",
                     help="a stable-baselines3 model: raw (the env's own observation and action) "
                          "or with its card MODEL.json beside it (assm-train's tracking "
                          "features); repeatable")
    ext.add_argument("--agent-algo", metavar="ALGO", choices=external.ALGOS,
                     help=f"the SB3 algorithm of --agent, one of {', '.join(external.ALGOS)} "
                          "(default: read from the zip)")
    ext.add_argument("--model", action="append", default=[], metavar="[NAME=]MODEL.npz[@WHERE]",
                     help="the aSSM MPC on a model file you learned (assm-learn; any variant), or "
                          "the Koopman MPC on an assm-koopman file, with the closed-loop table's "
                          "tuned settings; runs on the tracks of the model's robot; repeatable")
    ext.add_argument("--rerun-reference", action="store_true",
                     help="run the built-in entries too instead of merging the reference's rows "
                          "(default: off)")
    ext.add_argument("--rerun-own", action="store_true",
                     help="run your own entries (--entry, --agent, --model, installed ones) again "
                          "even where the cache holds their episodes: the cache key sees their "
                          "source files and model files, not data files they read themselves "
                          "(default: off)")
    ext.add_argument("--step-time-limit", type=float, metavar="SECONDS",
                     help="fail an episode whose act() takes longer than this (default: none)")
    ext.add_argument("--list", action="store_true",
                     help="list the built-in entries and installed packages' entries "
                          f"(entry-point group {external.GROUP}) with where they run, and exit")
    p.add_argument("--update-reference", action="store_true",
                   help="also write this run's output set as the committed reference of its "
                        "mode (--quick or --full, nothing narrowed; default: off)")
    return p


def _mode(args) -> str:
    return next((m for m in MODES if getattr(args, m)), "custom")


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


def _check_out(parser, out: Path) -> None:
    """OUT is replaced as a whole: refuse the reference, a file, or a folder with other
    content than an earlier output set."""
    if out.resolve().is_relative_to(reference.REFERENCE):
        parser.error(f"--out {out} is inside the reference ({reference.REFERENCE}), which runs "
                     "only read; --update-reference writes it")
    if out.exists() and not out.is_dir():
        parser.error(f"--out {out} is a file")
    if out.is_dir() and any(out.iterdir()) and not (out / MARKER).is_file():
        parser.error(f"--out {out} holds files but no {MARKER}: it is replaced as a whole, so "
                     "give a new, empty or earlier output folder")
    _check_writable(parser, out.parent, "output")


def _plan(args, entries) -> list[tuple[list[str], list[int]]]:
    """The grid's parts, each (env ids, seeds): the mode's, narrowed by --envs/--seeds."""
    envs = args.envs
    randoms = set(RANDOM_ENVS.values())
    if args.quick:
        parts = [(envs or list(QUICK_ENVS), list(QUICK_SEEDS))]
    elif args.full:
        tracks = [e for e in envs if e not in randoms] if envs else default_envs(entries)
        gens = [e for e in envs if e in randoms] if envs else generalisation_envs(entries)
        parts = [(tracks, list(FULL_SEEDS)), (gens, list(GENERALISATION_SEEDS))]
    elif args.generalisation:
        parts = [(envs or generalisation_envs(entries), list(GENERALISATION_SEEDS))]
    elif args.mismatch:
        return []                                   # its jobs: _mismatch_jobs
    else:
        parts = [(envs or default_envs(entries), [0])]
    seeds = list(dict.fromkeys(args.seeds)) if args.seeds else None
    return [(e, seeds or s) for e, s in parts if e]


def _mismatch_jobs(args, entries) -> list:
    """The mismatch condition's episodes (--full and --mismatch; :mod:`leaderboard.mismatch`),
    with the nominal ones its ratios need (--mismatch: the tracks' first seed)."""
    if not (args.full or args.mismatch) or args.no_mismatch:
        return []
    randoms = set(RANDOM_ENVS.values())
    tracks = [e for e in args.envs if e not in randoms] if args.envs else default_envs(entries)
    seeds = list(dict.fromkeys(args.seeds)) if args.seeds else list(FULL_SEEDS)
    jobs = mismatch_jobs_of(entries, tracks, seeds, args.draws, args.max_steps,
                           args.step_time_limit)
    return jobs + (mismatch_nominal_jobs(jobs) if args.mismatch else [])


def _check_pairs(parser, entries, envs) -> list[str]:
    """With both --controllers and --envs named: a controller that runs on no env of a
    requested env's robot fails at once (listing what it runs on); one that runs on the
    robot but not on a requested env is skipped there with a note (returned)."""
    notes = []
    for entry in entries:
        own = list(entry.envs) + generalisation_envs([entry])
        robots = robots_of(entry)
        bad = list(dict.fromkeys(env_family(e)[0] for e in envs if env_family(e)[0] not in robots))
        if bad:
            parser.error(f"{entry.name} does not run on the {', '.join(bad)}; it runs on the "
                         f"{', '.join(robots)}: {', '.join(e.split('/')[-1] for e in own)}")
        skipped = [e.split("/")[-1] for e in envs if not entry.runs_on(e)]
        if skipped:
            notes.append(f"note: {entry.name} does not run on {', '.join(skipped)} (it runs on "
                         f"{', '.join(e.split('/')[-1] for e in own)})")
    return notes


def _arguments(argv, extra=None):
    """Parse and check every argument; fails (exit 2) before any episode runs.

    Returns (args, jobs, notes): ``notes`` are the lines that say what the grid left out
    (dropped seeds, skipped envs), printed now and kept for the header."""
    parser = _parser()
    args = parser.parse_args(argv)
    mode = _mode(args)
    if args.list:
        print(_listing())
        raise SystemExit(0)
    installed = external.entry_points()
    if args.controllers:
        unknown = [n for n in args.controllers if n not in ENTRIES and n not in installed]
        if unknown:
            parser.error(f"unknown controller(s) {unknown}; valid: {list(ENTRIES)}"
                         + (f" and installed: {list(installed)}" if installed else "")
                         + " (--list says where each runs)")
    args.external = list(extra or [])
    external.BROKEN.clear()            # this run's import errors only
    try:
        args.external += [external.import_entry(s) for s in args.entry]
        args.external += [external.agent_entry(s, args.agent_algo) for s in args.agent]
        args.external += [external.model_entry(s) for s in args.model]
        args.external += [external.import_entry(f"{n}={installed[n]}", kind="entry-point")
                          for n in dict.fromkeys(args.controllers or []) if n in installed]
        external.check_names(args.external)
    except external.EntryError as exc:
        parser.error(str(exc))
    if args.step_time_limit is not None and not args.step_time_limit > 0:
        parser.error(f"--step-time-limit must be > 0 seconds, got {args.step_time_limit}")
    named = [n for n in dict.fromkeys(args.controllers or []) if n in ENTRIES]
    default = [n for n, e in ENTRIES.items() if e.quick or not args.quick]
    # with entries of your own: the built-in ones named (default: the mode's) are merged
    # from the reference, not run, unless --rerun-reference
    builtin = [ENTRIES[n] for n in (named or default)]
    args.merged = builtin if args.external and not args.rerun_reference else []
    entries = (builtin if not args.merged else []) + args.external
    if args.envs:
        args.envs = _env_ids(parser, args.envs)
    if args.seeds and any(s < 0 for s in args.seeds):
        parser.error(f"seeds must be >= 0, got {args.seeds}")
    if args.draws is not None and (not (args.full or args.mismatch) or args.no_mismatch):
        parser.error("--draws is for the mismatch condition (--mismatch, or --full without "
                     "--no-mismatch)")
    args.draws = MISMATCH_DRAWS if args.draws is None else args.draws
    if args.draws < 1:
        parser.error(f"--draws must be >= 1, got {args.draws}")
    if args.no_mismatch and not args.full:
        parser.error("--no-mismatch is for --full (the mismatch condition is part of it)")
    if args.no_mismatch and args.update_reference:
        parser.error("--update-reference writes the whole full reference, the mismatch "
                     "condition included; not with --no-mismatch")
    if args.max_steps is not None and args.max_steps < 1:
        parser.error(f"--max-steps must be >= 1, got {args.max_steps}")
    if not args.rtol >= 0:
        parser.error(f"--rtol must be >= 0, got {args.rtol}")
    if args.update_reference and args.external:
        parser.error("--update-reference writes the built-in entries' reference; not with "
                     "entries of your own (--entry, --agent, --model, installed ones)")
    if args.update_reference:
        narrowed = [o for o, v in (("--envs", args.envs), ("--controllers", args.controllers),
                                   ("--seeds", args.seeds), ("--max-steps", args.max_steps),
                                   ("--noise", set(args.noise) != set(NOISE_LEVELS))) if v]
        if mode not in ("quick", "full") or narrowed:
            parser.error("--update-reference writes the reference of --quick or --full from "
                         "its whole grid" + (f"; not with {', '.join(narrowed)}" if narrowed else ""))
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
    notes = _check_pairs(parser, entries, args.envs) if (args.controllers or args.external) \
        and args.envs else []
    # a run with entries of your own writes beside the mode's board, not over it
    args.out = args.out or OUTPUT / (f"{mode}-yours" if args.external else mode)
    _check_out(parser, args.out)
    _check_writable(parser, args.cache, "cache")
    if args.update_reference:
        _check_writable(parser, reference.folder_for(mode).parent, "reference")
    mismatch_jobs = _mismatch_jobs(args, entries)      # --full and --mismatch
    jobs, plan = [], _plan(args, entries)
    for envs, seeds in plan:
        jobs += build_jobs(entries, envs, seeds, args.noise, args.max_steps, args.step_time_limit)
    jobs = list(dict.fromkeys(jobs))
    jobs = list(dict.fromkeys(jobs + mismatch_jobs))
    if not jobs:
        envs = [e.split("/")[-1] for part, _ in plan for e in part]
        parser.error(f"no episode to run: none of {[e.name for e in entries]} runs on "
                     f"{envs} (see leaderboard/entries.py)")
    ran = {j.env_id for j in jobs}
    idle = [e.split("/")[-1] for part, _ in plan for e in part if e not in ran]
    if idle:
        notes.append(f"note: no selected controller runs on {idle}")
    for envs, seeds in plan:
        groups: dict[tuple, list[str]] = {}  # the same seeds dropped: one note
        for env_id, lost in dropped_seeds([e for e in envs if e in ran], seeds, args.noise).items():
            groups.setdefault(tuple(lost), []).append(env_id.split("/")[-1])
        for lost, where in groups.items():
            notes.append(f"note: seed{'s' if len(lost) > 1 else ''} {', '.join(map(str, lost))} "
                         f"dropped on {', '.join(where)} without noise: a fixed track without "
                         f"noise repeats the same episode, seed {seeds[0]} stands for all")
    for e in args.external:
        if e.name in external.BROKEN:
            notes.append(f"note: entry `{e.name}` cannot be built here ({external.BROKEN[e.name]}); "
                         "its episodes are marked failed with that message")
    for note in notes:
        print(note, file=sys.stderr)
    return args, jobs, notes


def run_grid(jobs, cache: EpisodeCache, backend="local", n_jobs=1, scheduler=None,
             retry_failed=False, rerun=()) -> list[dict]:
    """Every job's record, from the cache or run (and stored as soon as it finishes);
    ``rerun``: entry names whose stored episodes are run again."""
    keyed = [replace(j, key=episode_key(j.entry, j.env_id, j.seed, j.noise_bound, j.options))
             for j in jobs]
    records: dict[str, dict] = {}
    for job in keyed:
        record = None if job.entry.name in rerun else cache.get(job)
        if record is not None and not (retry_failed and record["row"]["status"] != "ok"):
            records[job.key] = record
    todo = [j for j in keyed if j.key not in records]
    print(f"{len(keyed)} episodes: {len(keyed) - len(todo)} stored in {cache.folder}, "
          f"{len(todo)} to run", file=sys.stderr)
    stale = sum(r["row"]["status"] != "ok" for r in records.values())
    if stale:
        print(f"note: {stale} of the stored episodes failed or diverged when they ran; they are "
              "served as stored (--retry-failed runs them again)", file=sys.stderr)
    finished = backends.run(todo, backend, n_jobs, scheduler)  # compiles the kernels first
    bar = tqdm(total=len(keyed), initial=len(keyed) - len(todo), desc="episodes", unit="ep")
    try:
        for job, record in finished:
            cache.put(job, record)
            records[job.key] = record
            bar.set_postfix_str(f"{job.entry.name} {job.env_id.split('/')[-1]} seed {job.seed} "
                                f"noise {job.noise}: {record['row']['status']}", refresh=False)
            bar.update()
    finally:
        bar.close()
    return [records[j.key] for j in keyed]


def _listing() -> str:
    """``--list``: every built-in and installed entry, where it runs, what it is."""
    lines = ["built-in entries (leaderboard/entries.py):"]
    lines += ["  " + external.describe(e) for e in ENTRIES.values()]
    found = external.entry_points()
    lines.append(f"installed entries (entry-point group {external.GROUP}):"
                 + ("" if found else " none"))
    for name in found:
        try:
            lines.append("  " + external.describe(external.installed_entries([name])[name]))
        except external.EntryError as exc:
            lines.append(f"  {name:24s} cannot be entered: {exc}")
    lines.append("run one with --controllers NAME; your own with --entry, --agent or --model")
    return "\n".join(lines)


def _header(args, jobs, notes, argv, merged_from=None) -> str:
    seeds = sorted({j.seed for j in jobs})
    lines = [f"Grid ({_mode(args)}): {len(jobs)} episodes, seeds {seeds}, noise "
             f"{sorted({j.noise for j in jobs})}"
             + (f", truncated at {jobs[0].max_steps} steps" if jobs[0].max_steps else "")
             + f"; code version `{code_version()}`. Command: `assm-leaderboard "
             + " ".join(str(a) for a in (argv if argv is not None else sys.argv[1:])) + "`"
             + _objects_note(args) + "."]
    if merged_from is not None:
        lines.append(manifest.merged_note(merged_from, [e.name for e in args.external]))
    for note in notes:
        text = note.removeprefix("note: ").rstrip(".")
        lines.append(text[:1].upper() + text[1:] + ".")
    return "\n\n".join(lines)


def _objects_note(args) -> str:
    names = [e.name for e in args.external if e.kind == "python"]
    return (f", with {', '.join(names)} passed as Python objects to leaderboard.evaluate (not "
            "in the command)") if names else ""


def main(argv=None, extra=None) -> int:
    """``assm-leaderboard``; ``extra``: entries of Python objects (the Python API,
    :func:`leaderboard.api.evaluate`) added to those of ``--entry``/``--agent``/``--model``."""
    args, jobs, notes = _arguments(argv, extra)
    cache = EpisodeCache(args.cache)
    try:
        records = run_grid(jobs, cache, args.backend, args.n_jobs, args.scheduler, args.retry_failed,
                           rerun={e.name for e in args.external} if args.rerun_own else ())
    except KeyboardInterrupt:
        print(f"\ninterrupted: finished episodes are stored in {cache.folder}; rerun the same "
              "command to resume", file=sys.stderr)
        return 130
    mode = _mode(args)
    folder = reference.folder_for(mode)
    merged_from = None
    if args.merged:
        merged_from = folder
        for r in records:
            r["row"][manifest.SOURCE] = manifest.THIS_RUN
        merged = manifest.reference_records(folder, jobs, args.merged)
        drawn = manifest.attach_cached_paths(merged, cache, ENTRIES)
        notes = notes + [f"note: path figures show this run's entries and {drawn} of the "
                         f"{len(merged)} reference rows (those this package has run and cached: "
                         "`make leaderboard` or --rerun-reference caches them)"]
        records = records + merged
    files = build_outputs(records, _header(args, jobs, notes, argv, merged_from))
    rows = [r for r in reference.read_rows(files["episodes.csv"]) if manifest.ran_now(r)]
    verdict = reference.compare(rows, folder, args.rtol, code_version())
    files["manifest.json"] = manifest.build(args, jobs, argv, folder)
    written = write_folder(args.out, {**files, "reproduction.txt": (verdict.text + "\n").encode()})
    print(files[MARKER].decode())
    failed = _report_failures(records)
    print(f"wrote {len(written)} files in {args.out}", file=sys.stderr)
    if args.update_reference:
        write_folder(folder, files)
        print(f"updated the reference {folder} with this run's {len(files)} files (commit it); "
              "the check below compares with the reference this run replaced", file=sys.stderr)
    print(verdict.text)
    args.records, args.files = records, files      # for the Python API
    _LAST[:] = [args]
    if failed:
        print(f"{failed} episode(s) of this run failed (listed above; every other cell is "
              "written): exit status 1", file=sys.stderr)
        return 1
    return 0


def _report_failures(records) -> int:
    """One line per entry and message of the episodes that did not end ``ok`` (failed or
    diverged), with the tracks; returns how many of this run's episodes *failed* (the exit
    status's count: a diverged episode is a result, a failed one is not)."""
    groups: dict[tuple, list[str]] = {}
    failed = 0
    for r in records:
        row = r["row"]
        if row["status"] == "ok":
            continue
        if row["status"] == "failed" and manifest.ran_now(row):
            failed += 1
        where = f"{row['env_id'].split('/')[-1]} seed {row['seed']} noise {row['noise']}"
        groups.setdefault((row["controller"], row["status"], row["error"]), []).append(where)
    for (name, status, error), cells in groups.items():
        shown = "; ".join(cells[:3]) + (f"; and {len(cells) - 3} more" if len(cells) > 3 else "")
        print(f"{status}: {name} on {len(cells)} episode(s) ({shown}): {error}", file=sys.stderr)
    return failed


_LAST: list = []   # the last main()'s parsed arguments, records and files (leaderboard.api)


if __name__ == "__main__":
    raise SystemExit(main())
