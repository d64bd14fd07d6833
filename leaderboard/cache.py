"""Atomic files and the episode cache: one file per finished episode, keyed by what made it.

The key of an episode hashes the entry name, the env id, the seed, the noise bound, the
episode options (``max_steps``), the code version (the package version and every source
file of ``assm_gym``, ``controllers``, ``baselines`` and the leaderboard's entries and
episode runner) and the entry's model files; for an external entry also its ``source``
(a hash of its module's files or package version, its settings and model files,
:mod:`leaderboard.external`), so a changed gain reruns. A rerun skips every episode whose key is
stored; an interrupted run resumes where it stopped; any code or model change reruns.
"""
from __future__ import annotations

import hashlib
import json
import os
import pickle
import tempfile
from functools import lru_cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SOURCES = ("assm_gym", "controllers", "baselines")
OWN_SOURCES = ("leaderboard/entries.py", "leaderboard/grid.py")
MODEL_SUFFIXES = (".npz", ".zip", ".pt", ".pkl", ".json")
FILE_MODE = 0o644


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    The file gets ordinary permissions (0644), not ``mkstemp``'s 0600.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _hash_files(paths) -> str:
    h = hashlib.sha256()
    for p in sorted(Path(p) for p in paths):
        h.update(str(p.relative_to(ROOT) if p.is_relative_to(ROOT) else p.name).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


@lru_cache(maxsize=1)
def code_version() -> str:
    """The package version plus a hash of every source file an episode runs."""
    try:
        pkg = version("assm-gym")
    except PackageNotFoundError:
        pkg = "unknown"
    files = [p for d in SOURCES if (ROOT / d).is_dir() for p in (ROOT / d).rglob("*.py")]
    files += [ROOT / f for f in OWN_SOURCES]
    return f"{pkg}+{_hash_files(files)}"


@lru_cache(maxsize=1)
def _all_models() -> str:
    files = [p for d in SOURCES if (ROOT / d).is_dir() for p in (ROOT / d).rglob("*")
             if p.suffix in MODEL_SUFFIXES and p.is_file()]
    return _hash_files(files)


def model_version(entry, env_id: str) -> str:
    """A hash of the model files ``entry`` loads on ``env_id`` (every shipped model file
    where the entry does not say)."""
    if entry.models is None:
        return _all_models()
    try:
        return _hash_files(entry.models(env_id))
    except OSError as exc:  # the episode then fails and says why
        return f"missing: {exc}"


def episode_key(entry, env_id: str, seed: int, noise: float, options: dict) -> str:
    """The cache key of one episode (a hex digest)."""
    parts = {"entry": entry.name, "env_id": env_id, "seed": seed, "noise": noise,
             "options": options, "code": code_version(), "models": model_version(entry, env_id)}
    if getattr(entry, "source", ""):   # an external entry: its sources and settings
        parts["source"] = entry.source
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:24]


class EpisodeCache:
    """Finished episodes on disk: ``<folder>/<entry>/<env>/<key>.pkl`` (pickled dicts)."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)

    def path(self, job) -> Path:
        return self.folder / job.entry.name / job.env_id.split("/")[-1] / f"{job.key}.pkl"

    def get(self, job):
        """The stored record of ``job``, or ``None`` (also for an unreadable file)."""
        p = self.path(job)
        if not p.is_file():
            return None
        try:
            with p.open("rb") as f:
                return pickle.load(f)
        except Exception:  # a truncated or foreign file: run the episode again
            return None

    def put(self, job, record) -> None:
        atomic_write(self.path(job), pickle.dumps(record, protocol=pickle.HIGHEST_PROTOCOL))
