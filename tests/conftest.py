"""Fixtures shared by several test modules."""
from __future__ import annotations

import pytest


@pytest.fixture
def counted(monkeypatch):
    """The episodes the leaderboard's local backend runs (joblib with n_jobs=1 runs them
    in-process), in the order they ran."""
    from leaderboard import backends

    calls = []
    real = backends.run_job

    def run_job(job):
        calls.append(job)
        return real(job)

    monkeypatch.setattr(backends, "run_job", run_job)
    return calls
