"""The output set of a run (tables and figures), drawn in memory and written as a whole.

:func:`build_outputs` renders every file of a run into a dict (path relative to the
output folder -> bytes); :func:`write_folder` writes such a dict as one folder: into a
temporary sibling folder first, which is then renamed into place, so an interrupt
leaves either the previous set or the new one, never a mix of both.
"""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from . import plots, reports
from . import mismatch
from .cache import atomic_write
from .entries import ENTRIES, RANDOM_ENVS

FIGURES = "figures"
DIR_MODE = 0o755
# the files a run writes; a folder holding anything else is not replaced (cli checks)
MARKER = "leaderboard.md"


def _first_paths(records, env_id, noise) -> list[dict]:
    """Per controller, its record of the lowest seed that has a path, on (env, noise)."""
    first: dict[str, dict] = {}
    for r in sorted(records, key=lambda r: r["row"]["seed"]):
        row = r["row"]
        if row["env_id"] == env_id and row["noise"] == noise and r["tips"] is not None:
            first.setdefault(row["controller"], r)
    return list(first.values())


def _figures(records, rows, cells) -> tuple[dict[str, bytes], dict[str, list[tuple[str, str]]]]:
    """Every PNG: (path relative to OUT -> bytes, env id -> [(label, path)])."""
    palette = plots.colors((r["row"]["controller"] for r in records), known=ENTRIES)
    pngs: dict[str, bytes] = {}
    links: dict[str, list[tuple[str, str]]] = {}

    def put(env_id, label, name, data):
        pngs[f"{FIGURES}/{name}"] = data
        links.setdefault(env_id, []).append((label, f"{FIGURES}/{name}"))

    for env_id, noise in dict.fromkeys((r["row"]["env_id"], r["row"]["noise"]) for r in records):
        shown = _first_paths(records, env_id, noise)
        if not shown:
            continue
        short = env_id.split("/")[-1]
        suffix = "" if noise == "none" else f"-{noise}-noise"
        seed = " (lowest seed)" if env_id in RANDOM_ENVS.values() else ""
        put(env_id, "paths" + suffix.replace("-", " ") + seed, f"{short}-paths{suffix}.png",
            plots.paths(env_id, noise, shown, palette))
        if shown[0]["task"].robot == "trunk" and shown[0]["tips"].shape[1] == 3:
            put(env_id, "z(t)" + suffix.replace("-", " "), f"{short}-z{suffix}.png",
                plots.z_of_t(env_id, noise, shown, palette))
    for env_id in dict.fromkeys(c["env_id"] for c in cells):
        cs = [c for c in cells if c["env_id"] == env_id]
        short = env_id.split("/")[-1]
        units = next((r["task"].units for r in records
                      if r["row"]["env_id"] == env_id and r["task"] is not None), None) \
            or _units(env_id)
        if env_id in RANDOM_ENVS.values():
            names = [c["controller"] for c in reports.generalisation_order(cs)]
            put(env_id, "relative ISE per seed (boxes)", f"{short}-generalisation.png",
                plots.generalisation_box(env_id, [r for r in rows if r["env_id"] == env_id],
                                         names, palette))
        else:
            put(env_id, "relative ISE", f"{short}-relative-ise.png",
                plots.relative_bars(env_id, cs, palette))
        put(env_id, "Pareto", f"{short}-pareto.png", plots.pareto(env_id, cs, palette, units))
    return pngs, links


def _units(env_id: str) -> str:
    """The workspace units of a registered env's task (without building the env)."""
    from assm_gym.envs.registry import ENVS
    from assm_gym.tasks import make_task
    try:
        return make_task(ENVS[env_id.split("/", 1)[1]][1]).units
    except (KeyError, IndexError, ValueError):
        return ""


def build_outputs(records: list[dict], header: str = "") -> dict[str, bytes]:
    """episodes.csv, leaderboard.csv, leaderboard.md and figures/*.png of ``records``."""
    rows = reports.add_relative_ise([dict(r["row"]) for r in records])
    nominal, _ = mismatch.split(rows)        # the mismatch condition: its own section
    cells = reports.aggregate(nominal)
    files, links = _figures([r for r in records if not mismatch.is_mismatch(r["row"]["noise"])],
                            nominal, cells)
    units = {r["row"]["env_id"]: r["task"].units for r in records if r["task"] is not None}
    for env_id in {r["row"]["env_id"] for r in records} - set(units):  # only failed / merged rows
        units[env_id] = _units(env_id)
    files["episodes.csv"] = reports.to_csv(rows, reports.episode_columns(rows)).encode()
    files["leaderboard.csv"] = reports.to_csv(cells, reports.cell_columns(cells)).encode()
    files[MARKER] = reports.to_markdown(cells, units, links, header,
                                        generalisation=RANDOM_ENVS.values()).encode()
    # the mismatch condition: mismatch.csv, its figures and a section of leaderboard.md
    palette = plots.colors((r["row"]["controller"] for r in records), known=ENTRIES)
    extra, section = mismatch.outputs(rows, units, palette)
    files.update(extra)
    if section:
        files[MARKER] += ("\n" + section).encode()
    return files


def write_folder(folder: Path, files: dict[str, bytes]) -> list[Path]:
    """Write ``files`` (relative path -> bytes) as the whole content of ``folder``.

    They go into a temporary sibling folder (``.<name>.*.tmp``), which replaces
    ``folder`` by a rename once every file is written (files 0644, folders 0755); the
    previous folder is moved aside first and removed last. An interrupt before the
    rename leaves the previous set in place (and removes the temporary folder).
    """
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.", suffix=".tmp"))
    aside = None
    try:
        os.chmod(tmp, DIR_MODE)
        for name, data in files.items():
            (tmp / name).parent.mkdir(mode=DIR_MODE, parents=True, exist_ok=True)
            atomic_write(tmp / name, data)
        if folder.exists():
            aside = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.", suffix=".old"))
            os.rename(folder, aside / folder.name)
        os.rename(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if aside is not None and not folder.exists() and (aside / folder.name).exists():
            os.rename(aside / folder.name, folder)  # put the previous set back
            shutil.rmtree(aside, ignore_errors=True)
        raise
    if aside is not None:
        shutil.rmtree(aside, ignore_errors=True)
    return sorted(folder / name for name in files)
