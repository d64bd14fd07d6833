"""The table of leaderboard entries: controller name -> (factory, env ids it runs on).

A factory takes the env id and returns a fresh Controller (built inside the worker
process, so entries need not pickle). The reference controller of each env (for the
relative ISE) is the first entry listed for it in :data:`REFERENCE`.
"""
from __future__ import annotations

from typing import Callable

from controllers import Controller, QuasiStaticPD, ZeroInput

TRACKS = ("assm_gym/DoublePendulum-Track-v0", "assm_gym/ShortArm-Trifolium-v0",
          "assm_gym/LongArm-Spiral-v0")

ENTRIES: dict[str, tuple[Callable[[str], Controller], tuple[str, ...]]] = {
    "zero-input": (lambda env_id: ZeroInput(), TRACKS),
    "quasi-static-pd": (lambda env_id: QuasiStaticPD(), TRACKS),
}

# env id -> the controller whose ISE is the denominator of the relative ISE.
REFERENCE: dict[str, str] = {env_id: "quasi-static-pd" for env_id in TRACKS}


def make_controller(name: str, env_id: str) -> Controller:
    """A fresh controller ``name`` for ``env_id``; raises listing the valid names."""
    try:
        factory, _ = ENTRIES[name]
    except KeyError:
        raise KeyError(f"unknown controller {name!r}; valid: {sorted(ENTRIES)}") from None
    return factory(env_id)


def default_envs() -> list[str]:
    """Every env id some entry runs on, in table order."""
    seen: dict[str, None] = {}
    for _, envs in ENTRIES.values():
        seen.update(dict.fromkeys(envs))
    return list(seen)
