"""A one-line note on stderr when a robot's numba kernels are about to be compiled.

The trunk's FE kernels and the arms' fused substeps are ``numba.njit(cache=True)``: the
first process on an install compiles them (20-40 s per robot) and stores them in
``__pycache__``; later processes load them in about a second. Without the note a first
``gym.make`` of a soft robot would seem to hang.
"""
from __future__ import annotations

import sys
from types import ModuleType

_NOTED: set[str] = set()


def has_cached_kernel(module: ModuleType) -> bool | None:
    """Whether any of ``module``'s cached numba kernels is in numba's on-disk cache for its
    current source. None where the module has no kernel numba caches, or where numba's
    cache is not laid out as this reads it (its index is private API: then no note)."""
    from numba.core.dispatcher import Dispatcher

    found = None
    for obj in vars(module).values():
        cache_file = getattr(getattr(obj, "_cache", None), "_cache_file", None)
        if not isinstance(obj, Dispatcher) or cache_file is None:
            continue
        try:
            index = cache_file._load_index()      # {} when absent or for another source
        except Exception:                          # noqa: BLE001 - a layout this does not know
            return None
        if index:
            return True
        found = False
    return found


def note_first_compile(robot: str, module: ModuleType, stream=None) -> bool:
    """Print, once per process and robot, that ``robot``'s kernels (those of ``module``)
    compile now, if none of them is cached. Returns whether it printed."""
    if robot in _NOTED:
        return False
    _NOTED.add(robot)
    if has_cached_kernel(module) is not False:
        return False
    print(f"assm_gym: compiling the {robot} robot's numba kernels on first use (20-40 s; "
          f"numba caches them for later processes)", file=stream or sys.stderr, flush=True)
    return True
