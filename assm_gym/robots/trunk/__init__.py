"""The soft trunk: a corotational finite-element model with 8 cables.

Modules: :mod:`.mesh` (procedural notched tet mesh), :mod:`.fem` (numba kernels,
stiffness, banded solve), :mod:`.cables` (embedded cables), :mod:`.robot`
(:class:`Trunk`, the Robot).
"""
from .robot import Trunk

__all__ = ["Trunk"]
