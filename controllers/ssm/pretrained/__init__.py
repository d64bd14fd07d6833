"""Pretrained models shipped with the package (small npz files), see README.md here.

``load_pretrained("double_pendulum", "adiabatic", "qpr")`` loads
``double_pendulum_2d_adiabatic_qpr.npz`` (a robot name means its first recipe; a recipe
prefix such as ``"short_arm_4d"`` picks one); :func:`available` lists the files.
Rebuild them with ``python -m controllers.ssm.pretrained ROBOT``.
"""
from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).resolve().parent

# robot -> [(file prefix, learning overrides), ...]; probing uses the robot's preset
RECIPES: dict[str, list[tuple[str, dict]]] = {
    "double_pendulum": [("double_pendulum_2d", {})],
    "short_arm": [("short_arm_4d", {"dim": 4})],
    "long_arm": [("long_arm_4d", {"dim": 4})],
    "trunk": [("trunk_5d", {}), ("trunk_4d", {"preset": "trunk4d"})],
}


def available() -> list[str]:
    """Names (file stems) of the shipped model files."""
    return sorted(p.stem for p in HERE.glob("*.npz"))


def pretrained_path(name: str, variant: str = "adiabatic", interpolation: str = "qpr") -> Path:
    """Path of a shipped model file; raises FileNotFoundError listing what exists."""
    prefix = RECIPES[name][0][0] if name in RECIPES else name
    stem = f"{prefix}_zeroth" if variant == "zeroth" else f"{prefix}_{variant}_{interpolation}"
    path = HERE / f"{stem}.npz"
    if not path.is_file():
        raise FileNotFoundError(f"no pretrained model {stem}; available: {available()}")
    return path


def load_pretrained(name: str, variant: str = "adiabatic", interpolation: str = "qpr"):
    """Load a shipped model (see :func:`pretrained_path`)."""
    from ..models import load_model
    return load_model(pretrained_path(name, variant, interpolation))
