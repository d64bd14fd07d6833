"""The epilog of ``assm-leaderboard --help``: the modes, noise, outputs, reference, cache
and kernels in words, with the values of the tables they come from."""
from __future__ import annotations

import textwrap

from . import reference
from .entries import (ENTRIES, FULL_SEEDS, GENERALISATION_SEEDS, NOISE, QUICK_ENVS, QUICK_SEEDS,
                      RANDOM_ENVS)
from .mismatch import DRAWS, RANGES

MODES = ("quick", "full", "generalisation", "mismatch")

_QUICK = textwrap.fill(", ".join(e.split("/")[-1] for e in QUICK_ENVS), 76,
                       break_on_hyphens=False, initial_indent=" " * 19, subsequent_indent=" " * 19)
_RANDOM = textwrap.fill(", ".join(e.split("/")[-1] for e in RANDOM_ENVS.values()) + ",", 76,
                        break_on_hyphens=False, initial_indent=" " * 19,
                        subsequent_indent=" " * 19)
_COMPARED = ", ".join(reference.COMPARED)
_RANGES = "\n".join(" " * 19 + f"{robot}: " + ", ".join(f"{k} +-{v:g}" for k, v in r.items())
                    for robot, r in RANGES.items())
GENERALISATION_SPAN = f"{GENERALISATION_SEEDS[0]}-{GENERALISATION_SEEDS[-1]}"
EPILOG = f"""\
modes:
  --quick          every entry (but the slow ones: Entry.quick) on these envs, seeds
                   {list(QUICK_SEEDS)}, full-length episodes, with and without the paper's noise
                   (what `make leaderboard` runs):
{_QUICK}
  --full           every entry on every track it runs on, seeds {list(FULL_SEEDS)},
                   both noise levels, and the generalisation grid
  --generalisation the generalisation grid alone: every entry on seeds {GENERALISATION_SPAN} of each
                   robot's random-target env
{_RANDOM}
                   where it runs on a track of that robot of the same task family
  --mismatch       the mismatch condition alone: every entry on every track, models
                   learned on the nominal robot, on --draws robots (default {DRAWS}) drawn
                   per track from the robot's default ranges (relative half-widths):
{_RANGES}
                   with the nominal episodes the ratios need; part of --full
  neither          --envs (default: every track an entry runs on) x --seeds (default 0)
  --envs/--controllers/--seeds given with a mode override the mode's choice. Without
  noise a fixed track gives the same episode for every seed: it runs its first seed
  only, and the run says which seeds it dropped (stderr and the header of leaderboard.md).
  A controller named in --controllers that does not run on a robot of --envs fails at
  once, listing the robots and envs it runs on.

noise: "none" and "paper": the paper's feedback-noise bound per env
  ({', '.join(f"{k.split('/')[-1]} {v:g}" for k, v in NOISE.items())}, workspace units;
  the env widens the tube by the bound); "paper" runs only on those envs.

outputs (OUT, default leaderboard/output/MODE/ in a source checkout, untracked;
  ./leaderboard-output/MODE/ where the package is pip-installed; MODE one of
  {', '.join(MODES)} or custom, MODE-yours with entries of your own):
  the whole set is drawn in memory, written into a temporary sibling folder and
  renamed into place after the grid has finished, so an interrupt never mixes two runs
  (OUT is replaced as a whole: it must be new, empty or an earlier output)
  episodes.csv      one row per episode (metrics of the harness, relative ISE against
                    the aSSM MPC and zero input, status and error)
  leaderboard.csv   per (env, noise, controller): median, q25, q75 over seeds
  leaderboard.md    a table per track, controllers ranked by median ISE, and a table per
                    robot of the generalisation grid, ranked by the median ISE relative
                    to the aSSM's
  figures/*.png     per track: paths (target, tube, obstacles), z(t) (3-D trunk tracks),
                    relative-ISE bars, Pareto plot of median solve time against ISE; per
                    robot of the generalisation grid: boxes of the relative ISE per seed
  reproduction.txt  the reproduction verdict (also printed last)
  manifest.json     versions, the command, each entry's origin and source hash, model
                    file hashes and the cells: what reruns the run's rows

reference: leaderboard/reference/quick/ and full/ are the committed output sets of
  --quick and --full. A run only reads them: it ends by comparing the episodes it shares
  with the reference of its mode (full for --generalisation and custom runs) on
  {_COMPARED} and the status, and prints "reproduced" or
  the table cells that differ by more than --rtol. --update-reference (with --quick or
  --full, nothing narrowed) also writes this run's set as the new reference, to be
  committed:
      assm-leaderboard --full --n-jobs 2 --update-reference
      assm-leaderboard --quick --n-jobs 2 --update-reference   (from the cache: seconds)

cache: every finished episode is stored in --cache (default leaderboard/output/cache/,
  or ./leaderboard-output/cache/ where pip-installed; shared by every mode) under a key
  of (entry, env id, seed, noise, --max-steps, --step-time-limit, code version, model
  files; for your own entries also their source files or package version and
  settings); a rerun skips stored episodes and an interrupted run (Ctrl-C) resumes.
  Failed episodes are stored too (status column: failed or diverged, with the
  message); --retry-failed runs them again, --rerun-own runs your own entries again
  (after changing a data file they read). Exit status 1:
  some episodes of this run failed (every table is still written).

kernels: before the local workers start, the numba kernels of the robots and of the aSSM
  are compiled once in the main process, which says so, robot by robot (a first run:
  tens of seconds each, 60-70 s in all for the quick grid on a 2-core machine; numba
  caches them on disk, later runs load them in about a second). joblib may replace a worker process between two episodes
  (its memory guard); that loses no episode, and its "A worker stopped" warning is not
  shown.

entries (leaderboard/entries.py; --list says where each runs):
{textwrap.fill(', '.join(ENTRIES), 86, initial_indent="  ", subsequent_indent="  ")}

your own entries (docs/leaderboard.md): --entry, --agent and --model add rows; a run
  with them runs only them, on the reference's cells of its mode, and merges in the
  reference's rows of the built-in entries (marked "reference" / "this run"; the header
  says whether this package wrote the reference); --rerun-reference runs everything.
  Installed packages add entries by the entry-point group assm_gym.entries. An entry
  whose import fails, whose factory returns no Controller, or whose controller raises,
  returns a wrong shape or NaN, or passes --step-time-limit gets status failed on its
  own cells; the others are kept. Each run writes manifest.json (versions, command,
  entries, model file hashes, cells).
      assm-leaderboard --quick --entry examples/my_pd.py:MyPD
      assm-leaderboard --quick --agent ppo.zip --model mine=models/trunk_adiabatic_midw.npz
"""


def epilog() -> str:
    """The help text after the options (kept as written by the raw description formatter)."""
    return EPILOG
