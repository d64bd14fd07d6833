"""A run's manifest, and the committed reference's rows merged into a run of your entries.

A run with entries of your own (:mod:`leaderboard.external`) runs only those, on the
reference's (env, seed, noise) cells, and merges in the reference's rows of the built-in
entries (:func:`reference_records`): each row of the tables says ``reference`` or
``this run``. :func:`build` writes ``manifest.json`` (versions, the command, every
entry's origin and source hash, the model files' SHA-256, the cells), so that anyone can
rerun a row with one command; :func:`merged_note` says in the header whether the
installed package is the one that wrote the reference.
"""
from __future__ import annotations

import json
import math
import platform
import sys
from pathlib import Path

from . import reference
from .cache import ROOT, _all_models, code_version, model_version
from .reports import REFERENCE_ROW, SOURCE, THIS_RUN

__all__ = ["SOURCE", "THIS_RUN", "REFERENCE_ROW", "ran_now", "reference_records", "merged_note",
           "build"]

# columns of episodes.csv that stay strings when read back
_TEXT = {"controller", "family", "env_id", "noise", "status", "error", "training_budget",
         "max_steps", SOURCE}


def _value(key: str, v: str):
    if key in _TEXT:
        return v
    if key == "privileged":
        return v == "True"
    if key == "seed":
        return int(float(v))
    if v == "":
        return math.nan
    try:
        return float(v)
    except ValueError:
        return v


def reference_records(folder: Path, jobs, entries) -> list[dict]:
    """The reference's episodes of ``entries`` on the cells (env, seed, noise,
    ``--max-steps``) of ``jobs``, as records without paths (the tables and the bar and
    Pareto figures use them; the path figures show this run's episodes)."""
    rows = reference.read_episodes(folder) or []
    cells = {(j.env_id, j.seed, j.noise, "" if j.max_steps is None else str(j.max_steps))
             for j in jobs}
    names = {e.name for e in entries}
    out = []
    for r in rows:
        cell = (r["env_id"], int(float(r["seed"])), r["noise"], r.get("max_steps", "") or "")
        if r["controller"] in names and cell in cells:
            row = {k: _value(k, v) for k, v in r.items() if v is not None}
            row[SOURCE] = REFERENCE_ROW
            out.append({"row": row, "task": None, "tube_radius": None, "t": None, "tips": None,
                        "targets": None})
    return out


def attach_cached_paths(records: list[dict], cache, entries: dict) -> int:
    """Give reference records the tip paths of the same episodes where this package ran
    and cached them (the key holds this code version, so only this code's episodes
    match); returns how many got one. The rows stay the reference's."""
    from dataclasses import replace

    from .cache import episode_key
    from .grid import Job
    found = 0
    for rec in records:
        row = rec["row"]
        entry = entries.get(row["controller"])
        if entry is None:
            continue
        steps = int(row["max_steps"]) if str(row.get("max_steps", "")).strip() else None
        job = Job(entry, row["env_id"], int(row["seed"]), row["noise"], float(row["noise_bound"]),
                  steps)
        job = replace(job, key=episode_key(entry, job.env_id, job.seed, job.noise_bound,
                                           job.options))
        cached = cache.get(job)
        if cached is not None and cached.get("tips") is not None:
            rec.update({k: cached[k] for k in ("task", "tube_radius", "t", "tips", "targets")})
            found += 1
    return found


def _reference_manifest(folder: Path) -> dict | None:
    p = Path(folder) / "manifest.json"
    try:
        return json.loads(p.read_text()) if p.is_file() else None
    except (OSError, json.JSONDecodeError):
        return None


def ran_now(row: dict) -> bool:
    """Whether an episode row ran in this run (not merged from the reference)."""
    return row.get(SOURCE, THIS_RUN) == THIS_RUN


def merged_note(folder: Path, names) -> str:
    """The header's paragraph on merged reference rows and whether this package wrote them."""
    stamp = reference.code_version_of(folder)
    mine = code_version()
    text = (f"Rows marked `{THIS_RUN}` ({', '.join(f'`{n}`' for n in names)}) ran now; rows "
            f"marked `{REFERENCE_ROW}` are the committed reference's ({_rel(folder)}, code "
            f"version `{stamp or 'unknown'}`), not rerun (`--rerun-reference` reruns them).")
    differs = []
    if stamp and stamp != mine:
        pv, _, ph = stamp.partition("+")
        v, _, h = mine.partition("+")
        differs.append(f"package version {v}, the reference's {pv}" if pv != v else
                       f"source hash {h}, the reference's {ph}")
    ref = _reference_manifest(folder)
    if ref is not None and ref.get("models_hash") != _all_models():
        differs.append(f"shipped model files hash {_all_models()}, the reference's "
                       f"{ref.get('models_hash')}")
    if differs:
        text += (" **The installed package differs from the one that wrote the reference**: "
                 + "; ".join(differs) + "; its rows may not be what this package gives.")
    else:
        text += " The installed package's code is the reference's"
        text += ("; the reference records no model hashes (it predates manifests)."
                 if ref is None else ", and so are its model files.")
    return text


def _rel(p: Path) -> str:
    p = Path(p).resolve()
    return str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(p)


def _versions() -> dict:
    out = {"python": platform.python_version(), "platform": platform.platform()}
    from importlib.metadata import PackageNotFoundError, version
    for dist in ("assm-gym", "numpy", "scipy", "gymnasium", "numba", "pyelastica", "osqp",
                 "stable-baselines3", "torch"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            pass
    return out


def _files_of(entry, env_ids) -> list[dict]:
    seen: dict[str, dict] = {}
    if entry.models is None:
        return [{"path": "every shipped model file", "hash": _all_models()}]
    for env_id in env_ids:
        try:
            paths = entry.models(env_id)
        except OSError:
            continue
        for p in paths:
            p = Path(p)
            if str(p) not in seen and p.is_file():
                from .external import file_sha256
                seen[str(p)] = {"path": _rel(p), "sha256": file_sha256(p)}
    return list(seen.values())


def _rerun_text(entries) -> str:
    """How to rerun the rows of a run: the command, and for entries given as Python objects
    (the Python API), which it cannot name, that they go to ``leaderboard.evaluate`` again."""
    text = ("the same command from the same folder reruns every row of this run (each "
            "entry's origin names its file or package); --controllers/--envs/--seeds narrow it "
            "to one row")
    objects = [e["name"] for e in entries if e["kind"] == "python"]
    if objects:
        one = len(objects) == 1
        text += (f"; {', '.join(objects)} came as {'a Python object' if one else 'Python objects'} "
                 f"(leaderboard.evaluate) and {'is' if one else 'are'} not in the command: pass "
                 f"{'it' if one else 'them'} to evaluate() again with the same options")
    return text


def build(args, jobs, argv, folder: Path) -> bytes:
    """``manifest.json`` of a run (UTF-8 JSON bytes)."""
    argv = [str(a) for a in (argv if argv is not None else sys.argv[1:])]
    entries: dict[str, dict] = {}
    for job in jobs:
        e = job.entry
        d = entries.setdefault(e.name, {
            "name": e.name, "kind": e.kind or "built-in", "origin": e.origin,
            "family": e.family, "privileged": e.privileged, "source": e.source,
            "envs": [], "model_version": {}})
        if job.env_id not in d["envs"]:
            d["envs"].append(job.env_id)
            d["model_version"][job.env_id] = model_version(e, job.env_id)
    for job in jobs:
        d = entries[job.entry.name]
        d.setdefault("files", _files_of(job.entry, d["envs"]))
    cells = sorted({(j.env_id, j.seed, j.noise, j.max_steps) for j in jobs},
                   key=lambda c: (c[0], c[1], c[2], c[3] or 0))
    data = {
        "format": "assm-gym-leaderboard-manifest-1",
        "command": "assm-leaderboard " + " ".join(argv),
        "rerun": _rerun_text(entries.values()),
        "code_version": code_version(),
        "models_hash": _all_models(),
        "versions": _versions(),
        "reference": {"folder": _rel(folder), "code_version": reference.code_version_of(folder),
                      "merged": [e.name for e in getattr(args, "merged", [])]},
        "entries": list(entries.values()),
        "seeds": sorted({j.seed for j in jobs}),
        "cells": [{"env_id": e, "seed": s, "noise": n, "max_steps": m} for e, s, n, m in cells],
        "step_time_limit_s": getattr(args, "step_time_limit", None),
    }
    return (json.dumps(data, indent=1) + "\n").encode()
