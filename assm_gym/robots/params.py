"""Physical parameters as data: each robot's table, checked values and per-episode draws.

Every robot declares its physical parameters (:meth:`~assm_gym.robots.Robot.physical_parameters`):
a :class:`Parameter` per name with its nominal value, unit and the range over which the
robot's physics stays valid (docs/robots.md, "Physical parameters"). They are set with
the robot's ``physical={name: value}`` keyword (also through an env's ``robot_kwargs``)
or :meth:`~assm_gym.robots.Robot.set_physical`, and drawn per episode by an env's
``randomize=`` (:class:`Randomizer`).

A ``randomize`` spec maps a parameter name to one of

- a number w >= 0: a uniform draw in base * [1 - w, 1 + w] (a relative half-width
  around the robot's own value, its nominal one unless set otherwise);
- a pair (low, high): a uniform draw in [low, high], in the parameter's unit;
- an object with ``rvs(random_state=rng)`` (a frozen ``scipy.stats`` distribution);
- a callable ``f(rng) -> value`` (``rng`` a ``numpy.random.Generator``).

The first two are checked against the valid range at once; every drawn value is
checked when it is drawn. Unknown names, ranges outside the valid one and non-finite
values raise ``ValueError`` listing the valid names and ranges.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

__all__ = ["Parameter", "Randomizer", "check_physical", "describe", "parse_randomize",
           "parse_randomize_text", "robot_seed_sequence"]

# mixed into the seed of the parameter draws, so that they never share a stream with the
# env's own draws (tracks, feedback noise): a randomised env keeps the nominal env's
# tracks and noise for the same seed
_DRAW_TAG = 0x6D69736D   # "mism"


@dataclass(frozen=True)
class Parameter:
    """One physical parameter of a robot.

    Attributes:
        name: the key in ``physical=`` and ``randomize=`` (e.g. ``"E"``).
        nominal: the value of the suite's robot, in ``unit``.
        unit: its unit (``"kPa"``, ``"kg/m^3"``, ``"-"`` ...).
        low, high: the range over which the robot's physics stays valid, inclusive.
        description: what it is, in words.
    """

    name: str
    nominal: float
    unit: str
    low: float
    high: float
    description: str = ""

    def check(self, value, robot: str = "robot") -> float:
        """``value`` as a float, or ``ValueError`` if it is non-finite or out of range."""
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{robot}: parameter {self.name!r} must be a number in "
                             f"[{self.low:g}, {self.high:g}] {self.unit}, got {value!r}") from None
        if not math.isfinite(v) or not self.low <= v <= self.high:
            raise ValueError(f"{robot}: parameter {self.name!r} = {v:g} {self.unit} is outside "
                             f"its valid range [{self.low:g}, {self.high:g}] {self.unit}")
        return v


def describe(table: Mapping[str, Parameter]) -> str:
    """One line per parameter: ``name [unit]: nominal, valid low .. high``."""
    return "; ".join(f"{p.name} [{p.unit}]: nominal {p.nominal:g}, valid {p.low:g} .. {p.high:g}"
                     for p in table.values())


def _unknown(robot: str, names, table) -> ValueError:
    return ValueError(f"{robot}: unknown physical parameter(s) {sorted(names)}; valid: "
                      f"{describe(table)}")


def check_physical(robot: str, table: Mapping[str, Parameter], values: Mapping) -> dict:
    """``values`` checked against ``table``: a dict of floats, or ``ValueError`` naming
    every valid parameter with its range."""
    values = dict(values or {})
    unknown = set(values) - set(table)
    if unknown:
        raise _unknown(robot, unknown, table)
    return {k: table[k].check(v, robot) for k, v in values.items()}


def robot_seed_sequence(seed) -> np.random.SeedSequence:
    """The seed sequence of the parameter draws of ``seed`` (an int or a sequence of
    ints, e.g. ``(episode seed, draw index)``), disjoint from the env's own streams."""
    entropy = [int(s) for s in (seed if isinstance(seed, (tuple, list)) else (seed,))]
    if any(s < 0 for s in entropy):
        raise ValueError(f"a robot seed must be >= 0, got {seed!r}")
    return np.random.SeedSequence(entropy + [_DRAW_TAG])


@dataclass(frozen=True)
class _Uniform:
    """A uniform draw in [low, high] (picklable, unlike a lambda: envs are pickled)."""
    low: float
    high: float

    def __call__(self, rng) -> float:
        return self.low + (self.high - self.low) * rng.random()


@dataclass(frozen=True)
class _Rvs:
    """A draw of a distribution object with ``rvs(random_state=rng)``."""
    dist: object

    def __call__(self, rng) -> float:
        return self.dist.rvs(random_state=rng)


def parse_randomize(robot: str, table: Mapping[str, Parameter], spec: Mapping | None,
                    base: Mapping[str, float]) -> dict[str, Callable]:
    """The samplers of a ``randomize`` spec (module docstring): name -> ``f(rng) -> value``,
    in the table's order. ``base`` holds the robot's own values (the centres of relative
    half-widths). Raises ``ValueError`` for an unknown name, a bad spec or a range that
    leaves the valid one."""
    if spec is None:
        return {}
    if isinstance(spec, str):
        raise TypeError("randomize is a dict {name: half-width | (low, high) | distribution}, "
                        f"got the string {spec!r} (assm-train parses 'E=0.2,damping=0.3')")
    spec = dict(spec)
    unknown = set(spec) - set(table)
    if unknown:
        raise _unknown(robot, unknown, table)
    out = {}
    for name in table:
        if name not in spec:
            continue
        p, s = table[name], spec[name]
        if hasattr(s, "rvs"):
            out[name] = _Rvs(s)
            continue
        if callable(s):
            out[name] = s
            continue
        if isinstance(s, (tuple, list)) and len(s) == 2:
            lo, hi = (float(v) for v in s)
            what = f"the range ({s[0]!r}, {s[1]!r})"
        elif isinstance(s, (int, float, np.number)) and not isinstance(s, bool):
            w = float(s)
            if not (math.isfinite(w) and w >= 0):
                raise ValueError(f"{robot}: randomize[{name!r}] must be a finite relative "
                                 f"half-width >= 0, got {s!r}")
            c = float(base[name])
            lo, hi = c * (1 - w), c * (1 + w)
            what = f"the half-width {w:g} about {c:g} {p.unit} ({lo:g} .. {hi:g})"
        else:
            raise ValueError(f"{robot}: randomize[{name!r}] must be a relative half-width, a "
                             "(low, high) pair, a distribution with rvs() or a callable of "
                             f"an rng, got {s!r}")
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ValueError(f"{robot}: randomize[{name!r}]: {what} is not a finite range")
        if lo < p.low or hi > p.high:
            raise ValueError(f"{robot}: randomize[{name!r}]: {what} leaves the valid range "
                             f"[{p.low:g}, {p.high:g}] {p.unit} of {name!r}; valid: "
                             f"{describe(table)}")
        out[name] = _Uniform(lo, hi)
    return out


def parse_randomize_text(text: str) -> dict:
    """``"E=0.2,damping=0.3"`` -> ``{"E": 0.2, "damping": 0.3}`` (relative half-widths);
    ``"E=9e6:11e6"`` gives the range (9e6, 11e6). For command lines (``assm-train
    --randomize``, ``benchmarks/env_speed.py``); the names are checked by the robot."""
    out: dict = {}
    for item in filter(None, (t.strip() for t in str(text).split(","))):
        name, sep, value = item.partition("=")
        try:
            if not sep or not name.strip():
                raise ValueError
            lo, colon, hi = value.partition(":")
            out[name.strip()] = (float(lo), float(hi)) if colon else float(value)
        except ValueError:
            raise ValueError(f"cannot read {item!r} of --randomize {text!r}: give NAME=HALFWIDTH "
                             "or NAME=LOW:HIGH, comma-separated, e.g. E=0.2,damping=0.3") from None
    return out


class Randomizer:
    """Draws a robot's physical parameters per episode.

    Args:
        robot: the robot whose parameters are drawn (its table and own values).
        spec: the ``randomize`` dict (module docstring); ``None`` or empty: no draws.
    """

    def __init__(self, robot, spec: Mapping | None) -> None:
        self.robot_name = robot.name
        self.table = robot.physical_parameters()
        self.base = dict(robot.physical)
        self.samplers = parse_randomize(robot.name, self.table, spec, self.base)
        self.spec = dict(spec or {})

    def __bool__(self) -> bool:
        return bool(self.samplers)

    def draw(self, seed) -> dict[str, float]:
        """Every parameter's value for one episode: the drawn ones from ``seed`` (see
        :func:`robot_seed_sequence`; the same seed gives the same robot), the others at
        their base value. A drawn value outside the valid range raises ``ValueError``."""
        rng = np.random.default_rng(robot_seed_sequence(seed))
        values = dict(self.base)
        for name, sample in self.samplers.items():
            v = sample(rng)
            try:
                values[name] = self.table[name].check(np.asarray(v).item(), self.robot_name)
            except ValueError as exc:
                raise ValueError(f"randomize[{name!r}] drew an invalid value: {exc}") from None
        return values
