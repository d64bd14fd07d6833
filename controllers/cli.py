"""Argument types shared by the command lines (``assm-probe``, ``assm-learn``,
``assm-train``, ``assm-tpwl``, ``assm-leaderboard``, the benchmarks): a bad value is refused
at parsing, with what is valid, before any work starts; and the presets' table of their
help texts."""
from __future__ import annotations

import argparse
import textwrap


def at_least(low: int):
    """An argparse type: an integer >= ``low``."""
    def integer(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < low:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {text!r}")
        return value
    integer.__name__ = f"integer >= {low}"
    return integer


def positive(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def workers(text: str) -> int:
    """An argparse type: a count of parallel workers >= 1, or -1 for every core (joblib's)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value == 0 or value < -1:
        raise argparse.ArgumentTypeError(f"a count >= 1, or -1 for every core; got {text!r}")
    return value


def _shown(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def presets_epilog(head: str, presets: dict, keys=None, names: dict | None = None) -> str:
    """A help epilog: ``head`` (wrapped), then one line per preset, ``NAME: key=value, ...``
    (``keys``: the keys shown, in this order, default every key of each preset; ``names``:
    the option name shown for a key, default the key with hyphens)."""
    names = names or {}
    lines = [textwrap.fill(head, 86)]
    for name, preset in presets.items():
        shown = [k for k in (keys or preset) if k in preset]
        vals = ", ".join(f"{names.get(k, k.replace('_', '-'))}={_shown(preset[k])}" for k in shown)
        lines.append(textwrap.fill(vals, 86, initial_indent=f"  {name}: ", subsequent_indent="    "))
    return "\n".join(lines)
