"""The leaderboard from Python (a notebook): :func:`evaluate` does what
``assm-leaderboard`` does, with Python objects as entries besides import paths.

    from leaderboard import evaluate
    board = evaluate(MyPD, quick=True, envs=["DoublePendulum-Track-v0"])
    board.table("DoublePendulum-Track-v0")      # rows ranked by median ISE
    print(board.markdown)                       # leaderboard.md
"""
from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

from . import cli, external, manifest
from .entries import Entry


@dataclass
class Board:
    """The outcome of :func:`evaluate`.

    Attributes:
        out: the output folder (leaderboard.md, episodes.csv, leaderboard.csv, figures/,
            manifest.json, reproduction.txt).
        episodes: one dict per episode (episodes.csv), each with its ``source``
            (``"this run"`` or ``"reference"``) where reference rows were merged.
        cells: one dict per (env, noise, controller) (leaderboard.csv).
        markdown: leaderboard.md.
        verdict: the reproduction check's text.
        failed: the episodes of this run whose status is ``failed`` (their ``error`` says
            why); empty when every one ran.

    Values are typed as a table reader would: numbers as int or float (an empty cell is
    ``None``), ``True``/``False`` as bool, the rest (names, ids, labels) as strings.
    """

    out: Path
    episodes: list[dict]
    cells: list[dict]
    markdown: str
    verdict: str
    failed: list[dict]

    def table(self, env_id: str, noise: str = "none") -> list[dict]:
        """The cells of one track and noise level, ranked as in leaderboard.md."""
        env_id = env_id if env_id.startswith("assm_gym/") else f"assm_gym/{env_id}"
        return [c for c in self.cells if c["env_id"] == env_id and c["noise"] == noise]

    def rank(self, name: str, env_id: str, noise: str = "none") -> int:
        """The 1-based rank of entry ``name`` on a track (by median ISE)."""
        names = [c["controller"] for c in self.table(env_id, noise)]
        if name not in names:
            raise KeyError(f"{name} has no row on {env_id} (noise {noise}); rows: {names}")
        return names.index(name) + 1


def _typed(value: str):
    """A CSV cell as a value: bool, int, float, None (empty) or the string itself."""
    if value in ("True", "False"):
        return value == "True"
    if value == "":
        return None
    for kind in (int, float):
        try:
            return kind(value)
        except ValueError:
            pass
    return value


def _rows(data: bytes) -> list[dict]:
    return [{k: _typed(v) for k, v in row.items()}
            for row in csv.DictReader(io.StringIO(data.decode()))]


def evaluate(*entries, quick: bool = False, full: bool = False, generalisation: bool = False,
             envs=None, controllers=None, seeds=None, noise=None, max_steps: int | None = None,
             agents=(), models=(), agent_algo: str | None = None, rerun_reference: bool = False,
             step_time_limit: float | None = None, out=None, cache=None, n_jobs: int = 1,
             rtol: float | None = None, retry_failed: bool = False,
             rerun_own: bool = False) -> Board:
    """Run the leaderboard on ``entries`` and return its :class:`Board`.

    Each of ``entries`` is an import path spec as for ``--entry``
    (``"[NAME=]pkg.module:attr[@WHERE]"`` or ``"file.py:attr"``), a Controller subclass, a
    factory ``f(env_id) -> Controller`` or an :class:`~leaderboard.entries.Entry`
    (:func:`leaderboard.external.entry_from` names one or says where it runs). ``agents``
    and ``models`` are specs as for ``--agent`` and ``--model``. The other arguments are the
    command's options (``quick=True`` is ``--quick``; ``out``/``cache`` default to the
    package's untracked output folders). Raises ``SystemExit`` (status 2, message on
    stderr) for bad arguments, as the command does.
    """
    argv: list[str] = []
    objects: list[Entry] = []
    for e in entries:
        if isinstance(e, str):
            argv += ["--entry", e]
        else:
            objects.append(external.entry_from(e))
    for flag, on in (("--quick", quick), ("--full", full), ("--generalisation", generalisation),
                     ("--rerun-reference", rerun_reference), ("--retry-failed", retry_failed),
                     ("--rerun-own", rerun_own)):
        if on:
            argv.append(flag)
    for flag, values in (("--envs", envs), ("--controllers", controllers), ("--seeds", seeds),
                         ("--noise", noise)):
        if values:
            argv += [flag, *map(str, values)]
    for flag, value in (("--max-steps", max_steps), ("--agent-algo", agent_algo),
                        ("--step-time-limit", step_time_limit), ("--out", out),
                        ("--cache", cache), ("--rtol", rtol)):
        if value is not None:
            argv += [flag, str(value)]
    for a in agents:
        argv += ["--agent", str(a)]
    for m in models:
        argv += ["--model", str(m)]
    argv += ["--n-jobs", str(n_jobs)]
    code = cli.main(argv, extra=objects)
    if code not in (0, 1):                 # 1: some episodes failed, the board is written
        raise RuntimeError(f"assm-leaderboard {' '.join(argv)} ended with status {code}")
    args = cli._LAST[0]
    files = args.files
    verdict = (Path(args.out) / "reproduction.txt").read_text()
    episodes = _rows(files["episodes.csv"])
    failed = [r for r in episodes if r["status"] == "failed" and manifest.ran_now(r)]
    return Board(Path(args.out), episodes, _rows(files["leaderboard.csv"]),
                 files["leaderboard.md"].decode(), verdict, failed)
