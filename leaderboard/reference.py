"""The committed reference results, and the check of a run against them.

``leaderboard/reference/quick/`` and ``leaderboard/reference/full/`` hold the output sets
of ``assm-leaderboard --quick`` and ``--full`` that the repository ships (tables and
figures). A run only reads them: it writes its own set elsewhere and ends by comparing
its episodes with the reference's (:func:`compare`). Only ``--update-reference`` (a
deliberate act of whoever reruns the reference) writes a reference folder.

The comparison matches the episodes both sets ran (the same entry, env, seed, noise
and ``--max-steps``) and compares their scores that do not depend on the wall clock
(:data:`COMPARED`, and the status) within a relative tolerance; every (env, noise,
controller) cell with an episode outside it is listed, with the reference's and this
run's medians over the shared seeds.
"""
from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REFERENCE = Path(__file__).resolve().parent / "reference"
#: mode -> the reference folder its runs compare with (a --generalisation or custom run's
#: episodes are a subset of the full grid's)
FOLDERS = {"quick": "quick", "full": "full", "generalisation": "full", "custom": "full",
           "mismatch": "full"}
#: episode scores compared (the relative ISEs follow from the ISE)
COMPARED = ("ise", "max_violation", "tube_fraction", "completed")
DEFAULT_RTOL = 0.01
ATOL = 1e-12  # [workspace units, squared for the ISE]: values this small count as equal


def folder_for(mode: str) -> Path:
    """The reference folder of a mode (``quick``, ``full``, ``generalisation``, ``custom``)."""
    return REFERENCE / FOLDERS[mode]


def _key(row) -> tuple:
    return (str(row["controller"]), str(row["env_id"]), str(row["noise"]), str(int(float(row["seed"]))),
            str(row.get("max_steps", "") or ""))


def _float(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _close(a: float, b: float, rtol: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= max(rtol * max(abs(a), abs(b)), ATOL)


def read_rows(data: bytes) -> list[dict]:
    """The rows of an ``episodes.csv`` (values as strings)."""
    return list(csv.DictReader(io.StringIO(data.decode())))


def read_episodes(folder: Path) -> list[dict] | None:
    """The rows of ``folder/episodes.csv`` (strings), or ``None`` if there is none."""
    path = Path(folder) / "episodes.csv"
    return read_rows(path.read_bytes()) if path.is_file() else None


def code_version_of(folder: Path) -> str | None:
    """The code version stamped in ``folder/leaderboard.md``'s header, if any."""
    path = Path(folder) / "leaderboard.md"
    if not path.is_file():
        return None
    m = re.search(r"code version `([^`]+)`", path.read_text())
    return m.group(1) if m else None


@dataclass(frozen=True)
class Verdict:
    """The outcome of :func:`compare`: ``reproduced`` is None where nothing could be
    compared; ``text`` says it in words (the cells that differ, one per line)."""

    reproduced: bool | None
    text: str
    differing: tuple[str, ...] = ()


def _median(values) -> float:
    v = [x for x in values if math.isfinite(x)]
    return float(np.median(v)) if v else math.nan


def _pct(ref: float, new: float) -> str:
    if not (math.isfinite(ref) and math.isfinite(new)) or ref == 0:
        return ""
    return f" ({100 * (new - ref) / abs(ref):+.1f}%)"


def compare(rows: list[dict], folder: Path, rtol: float = DEFAULT_RTOL,
            code_version: str = "") -> Verdict:
    """Compare a run's episode ``rows`` with the reference set in ``folder``.

    ``rtol``: relative tolerance of every score of :data:`COMPARED` (values within
    :data:`ATOL` also agree); the status must be the same.
    """
    folder = Path(folder)
    ref_rows = read_episodes(folder)
    if ref_rows is None:
        return Verdict(None, f"not compared: no reference in {folder} (episodes.csv)")
    ref = {_key(r): r for r in ref_rows}
    mine = {_key(r): r for r in rows}
    shared = [k for k in mine if k in ref]
    stamp = code_version_of(folder)
    head = (f"reproduction check against {folder} (reference code version {stamp or 'unknown'}"
            + (f", this run {code_version}" if code_version else "")
            + f"), relative tolerance {rtol:g} on {', '.join(COMPARED)} and the status:")
    extra = len(mine) - len(shared)
    others = (f"; {extra} episode(s) of this run are not in the reference (other entries, "
              "envs, seeds or --max-steps)") if extra else ""
    if not shared:
        return Verdict(None, f"{head}\nnot compared: this run shares no episode with the "
                             f"reference{others}")
    bad: dict[tuple, dict[str, list]] = {}
    for k in shared:
        a, b = ref[k], mine[k]
        cell = bad.setdefault((k[1], k[2], k[0]), {})
        if str(a["status"]) != str(b["status"]):
            cell.setdefault("status", []).append((k[3], a["status"], b["status"]))
        for m in COMPARED:
            if not _close(_float(a.get(m)), _float(b.get(m)), rtol):
                cell.setdefault(m, []).append((k[3], _float(a.get(m)), _float(b.get(m))))
    n_cells = len(bad)
    lines = []
    for (env_id, noise, name), diffs in bad.items():
        for m, items in diffs.items():
            seeds = ", ".join(s for s, _, _ in items)
            if m == "status":
                change = "; ".join(f"{x} -> {y}" for _, x, y in items)
            else:
                keys = [k for k in shared if (k[1], k[2], k[0]) == (env_id, noise, name)]
                r = _median(_float(ref[k].get(m)) for k in keys)
                n = _median(_float(mine[k].get(m)) for k in keys)
                change = f"median {r:.4g} -> {n:.4g}{_pct(r, n)}"
            lines.append(f"  {env_id.split('/')[-1]} | {name} | noise {noise}: {m} {change} "
                         f"(seed {seeds})")
    if not lines:
        return Verdict(True, f"{head}\nreproduced: the {len(shared)} episodes this run shares "
                             f"with the reference agree ({n_cells} table cells){others}")
    n_bad = sum(1 for d in bad.values() if d)
    return Verdict(False, f"{head}\nNOT reproduced: {n_bad} of {n_cells} table cells differ "
                          f"({len(shared)} shared episodes){others}:\n" + "\n".join(lines),
                   tuple(lines))
