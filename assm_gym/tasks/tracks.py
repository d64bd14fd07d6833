"""The paper's tracks (its sections "Closed-loop control results for soft trunk" and
"Controlling soft elastic arms"; docs/tasks.md) and the random-target variants.

Every class is a frozen dataclass: plain data, picklable, printable. Numbers are the
paper's; where it is silent the choice is stated in the class docstring.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from .base import Sphere, Task, arclengths, constant_speed_polyline, set_fields
from .perlin import UnitSignals


# ----------------------------------------------------------------------------- trunk
@dataclass(frozen=True)
class Figure8(Task):
    """Trunk figure-8 [mm]: x = -40 sin th, y = 40 sin 2 th, z = 0, th = 2 pi t / 10.

    One 10 s period, clockwise, from the origin; mean speed 37.72 mm/s (paper 37.7).
    Planar: scored (and tracked) in x and y only, as the paper plots and compares it; the
    trunk cannot hold z = 0 at 40 mm off centre (its static tips lie on a bowl, z rising
    about 10 mm there).
    """

    name, robot, units = "figure8", "trunk", "mm"
    scored_axes = (0, 1)
    amplitude: float = 40.0   # [mm]
    period: float = 10.0      # [s]

    def __post_init__(self):
        set_fields(self, duration=self.period)

    def _gamma(self, t):
        th = 2 * np.pi * t / self.period
        a = self.amplitude
        return np.stack([-a * np.sin(th), a * np.sin(2 * th), np.zeros_like(th)], axis=-1)


@dataclass(frozen=True)
class SphericalRandom(Task):
    """Trunk random track on a bowl [mm]: x = s a, y = s b, z = R - sqrt(R^2 - x^2 - y^2).

    a, b: Perlin signals starting at 0, scaled jointly so that sqrt(a^2 + b^2) <= 1
    (the paper scales each to [-1, 1]; jointly keeps the track on the bowl, whose rim
    is at radius s and height h). R = (h^2 + s^2) / (2 h) = 50 mm. The duration is
    set so that the mean speed is exactly ``speed`` (paper: 50.16 mm/s slow, twice
    that for the fast variant, which is the same track traversed twice as fast).
    """

    name, robot, units = "spherical_random", "trunk", "mm"
    speed: float = 50.16      # mean target speed [mm/s]
    s: float = 40.0           # maximal radial span [mm]
    h: float = 20.0           # maximal height [mm]
    n_cells: int = 8          # Perlin lattice cells over the track
    _path: UnitSignals = field(init=False, repr=False, compare=False, default=None)

    def __post_init__(self):
        set_fields(self, _path=UnitSignals(2, self.n_cells, self.seed, joint=True), duration=1.0)
        set_fields(self, duration=self._measure_length() / self.speed)

    @property
    def R(self) -> float:
        """Radius of the bowl's sphere [mm]."""
        return (self.h ** 2 + self.s ** 2) / (2 * self.h)

    def _gamma(self, t):
        ab = self._path(t / self.duration) * self.s
        r2 = np.sum(ab ** 2, axis=-1)
        z = self.R - np.sqrt(self.R ** 2 - r2)
        return np.concatenate([ab, z[..., None]], axis=-1)


@dataclass(frozen=True)
class Pacman(Task):
    """Trunk Pacman [mm]: origin -> up and out to a circle -> 300 degrees around -> back.

    The circle (radius 30 mm) lies at ``height``; its 60 degree mouth faces +x. Constant
    speed. height 25 mm: 235 mm long, 22.9 mm/s (10.27 s). With ``n_obstacles`` (the
    obstacle variant: height 15 mm, 224 mm, 21.8 mm/s, five spheres) spheres of radius
    1-5 mm are placed at seeded random points of the track between 15% and 85% of its
    length, each centre offset from the track by less than 0.8 of its radius, so every
    sphere cuts the track and none sits on the start.
    """

    name, robot, units = "pacman", "trunk", "mm"
    height: float = 25.0      # [mm]
    radius: float = 30.0      # [mm]
    mouth_deg: float = 60.0   # [deg]
    speed: float = 22.9       # [mm/s]
    n_obstacles: int = 0
    _points: np.ndarray = field(init=False, repr=False, compare=False, default=None)
    _arclen: np.ndarray = field(init=False, repr=False, compare=False, default=None)
    _obstacles: tuple = field(init=False, repr=False, compare=False, default=())

    def __post_init__(self):
        half = math.radians(self.mouth_deg) / 2
        phi = np.linspace(half, 2 * np.pi - half, 2001)
        arc = np.stack([self.radius * np.cos(phi), self.radius * np.sin(phi),
                        np.full_like(phi, self.height)], axis=-1)
        pts = np.vstack([np.zeros(3), arc, np.zeros(3)])
        length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=-1)))
        set_fields(self, _points=np.asfortranarray(pts), _arclen=arclengths(pts),
                   duration=length / self.speed)
        rng = np.random.default_rng(self.seed)
        obstacles = []
        for _ in range(self.n_obstacles):
            rho = rng.uniform(1.0, 5.0)
            on_track = self(rng.uniform(0.15, 0.85) * self.duration)
            offset = rng.normal(size=3)
            offset *= rng.uniform(0.0, 0.8) * rho / np.linalg.norm(offset)
            obstacles.append(Sphere(tuple(float(c) for c in on_track + offset), float(rho)))
        set_fields(self, _obstacles=tuple(obstacles))

    @property
    def obstacles(self):
        return self._obstacles

    def _gamma(self, t):
        return constant_speed_polyline(self._points, t, self.duration, self._arclen)


def pacman_obstacles(seed: int = 0, **kw) -> Pacman:
    """The paper's constrained Pacman: height 15 mm, 21.8 mm/s, five spheres."""
    return Pacman(seed, height=15.0, speed=21.8, n_obstacles=5, **kw)


# ------------------------------------------------------------------------------ arms
@dataclass(frozen=True)
class Trifolium(Task):
    """Short-arm Trifolium [m]: r = r0 (1 + cos(6 pi t/T + pi)), z = sqrt(1 - r^2).

    x = r cos(2 pi t/T), y = r sin(2 pi t/T); r0 = 0.45 m, T = 10 s; 7.56 m long
    (75.6 cm/s by this formula; the paper quotes 56.8 cm/s). Tube 15 cm (2% of length).
    """

    name, robot, units = "trifolium", "short_arm", "m"
    r0: float = 0.45
    period: float = 10.0

    def __post_init__(self):
        set_fields(self, duration=self.period)

    @property
    def tube_radius(self) -> float:
        return 0.15

    def _gamma(self, t):
        w = 2 * np.pi * t / self.period
        r = self.r0 * (1 + np.cos(3 * w + np.pi))
        return np.stack([r * np.cos(w), r * np.sin(w), np.sqrt(1 - r ** 2)], axis=-1)


@dataclass(frozen=True)
class Spiral(Task):
    """Long-arm spiral [m] on the sphere of radius 3 m about the base, at constant speed.

    From the undeformed tip (0, 0, 3) the polar angle grows linearly with the azimuth
    until the height is ``z_end`` = 2.3 m; the number of turns (about 1.3) is solved so
    that the track is ``target_length`` = 8.75 m long; mean speed 1.033 m/s (8.47 s).
    Tube 17.5 cm (2% of length).
    """

    name, robot, units = "spiral", "long_arm", "m"
    sphere_radius: float = 3.0
    z_end: float = 2.3
    target_length: float = 8.75
    speed: float = 1.033
    _table: tuple = field(init=False, repr=False, compare=False, default=None)

    def __post_init__(self):
        pe = math.acos(self.z_end / self.sphere_radius)
        u = np.linspace(0.0, 1.0, 20001)

        def curve(turns):
            psi, phi = 2 * np.pi * turns * u, pe * u
            return self.sphere_radius * np.stack(
                [np.sin(phi) * np.cos(psi), np.sin(phi) * np.sin(psi), np.cos(phi)], axis=-1)

        def length(turns):
            return float(np.sum(np.linalg.norm(np.diff(curve(turns), axis=0), axis=-1)))

        turns = brentq(lambda n: length(n) - self.target_length, 0.1, 10.0, xtol=1e-10)
        points = np.asfortranarray(curve(turns))     # contiguous columns for np.interp
        set_fields(self, _table=(turns, points, arclengths(points)),
                   duration=self.target_length / self.speed)

    @property
    def turns(self) -> float:
        return self._table[0]

    @property
    def tube_radius(self) -> float:
        return 0.175

    def _gamma(self, t):
        return constant_speed_polyline(self._table[1], t, self.duration, self._table[2])


# ------------------------------------------------------------------- random targets
@dataclass(frozen=True)
class PerlinBox(Task):
    """Random smooth track of the workspace in a box (the pendulum's rod angles [rad]).

    Each coordinate is ``half_width`` times a Perlin signal starting at 0 (so the
    track starts at the rest state) and spanning [-1, 1].
    """

    name, robot, units = "perlin_box", "double_pendulum", "rad"
    half_width: float = math.pi / 9
    dims: int = 2
    period: float = 30.0
    n_cells: int = 4

    def __post_init__(self):
        set_fields(self, duration=self.period)
        set_fields(self, _path=UnitSignals(self.dims, self.n_cells, self.seed))

    def _gamma(self, t):
        return self.half_width * self._path(t / self.duration)


@dataclass(frozen=True)
class PerlinCap(Task):
    """Random smooth track on a cap of revolution about the base (the arms' random targets).

    Direction: polar angle phi = ``max_polar`` * |(a, b)|, azimuth atan2(b, a), with (a, b)
    jointly scaled Perlin signals; distance from the base R (1 - ``shrink`` phi^2) [m]
    with R = ``sphere_radius`` (``shrink`` = 0: a spherical cap; > 0 follows the arms'
    static workspace, a shell that draws inwards as the arm bends,
    ``benchmarks/arm_workspace.py``); starts at (0, 0, R). Duration set so that the mean
    speed is ``speed``.
    """

    name, robot, units = "perlin_cap", ("short_arm", "long_arm"), "m"
    sphere_radius: float = 1.0
    max_polar: float = 0.6     # [rad]
    speed: float = 0.5         # [m/s]
    n_cells: int = 6
    shrink: float = 0.0        # [1/rad^2]

    def __post_init__(self):
        set_fields(self, _path=UnitSignals(2, self.n_cells, self.seed, joint=True), duration=1.0)
        set_fields(self, duration=self._measure_length() / self.speed)

    def _gamma(self, t):
        ab = self._path(t / self.duration)
        phi = self.max_polar * np.linalg.norm(ab, axis=-1)
        psi = np.arctan2(ab[..., 1], ab[..., 0])
        r = self.sphere_radius * (1.0 - self.shrink * phi ** 2)
        return r[..., None] * np.stack(
            [np.sin(phi) * np.cos(psi), np.sin(phi) * np.sin(psi), np.cos(phi)], axis=-1)
