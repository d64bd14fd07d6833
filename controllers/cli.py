"""Argument types shared by the command lines (``assm-probe``, ``assm-train``,
``assm-tpwl``): a bad value is refused at parsing, with what is valid, before any work
starts."""
from __future__ import annotations

import argparse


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
