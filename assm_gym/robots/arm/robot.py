"""The arm robot: the Robot contract on a PyElastica Cosserat rod (see the package docstring)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.optimize import least_squares

import elastica as ea
from elastica.boundary_conditions import OneEndFixedBC

from ..base import Robot, SimulationDiverged
from ..params import Parameter
from .kernels import ArmSimulator, PointCouples, fast_substeps, rod_arrays, state_ok
from .spec import LONG_ARM, SHORT_ARM, ArmSpec
from .statics import static_sweep

__all__ = ["ElasticArm", "ShortArm", "LongArm", "free_vibration"]


class ElasticArm(Robot):
    """A soft elastic arm (see the module docstring): the Robot contract on PyElastica.

    Args:
        n_elem: number of rod elements.
        dt: control period [s]; the input is held over it.
        substep_dt: PyElastica substep [s]; default 0.9 of the stability limit
            (undamped: 0.45 of it), shortened so that ``dt`` is a whole number of
            substeps.
        damping: False removes the damper (the conservative rod, for validation).
        fast: True runs each control step as one jitted loop over PyElastica's kernels,
            False through the public ``PositionVerlet.step`` (same trajectory).
        max_speed: a node speed above this [m/s] (or any non-finite value) raises
            :class:`SimulationDiverged`.
        torque_limit: the bound of each couple component [N m]; default the calibrated
            ``spec.torque_limit``, ``spec.seed_torque_limit`` gives the paper's (the
            default substep stays stable under bang-bang couples at the calibrated bound,
            ``tests/test_arms.py``).
        physical: physical parameters by name (:meth:`physical_parameters`: ``E`` [Pa],
            ``rho`` [kg/m^3], ``radius`` [m], ``damping`` (the dissipation nu)
            [kg/(m s)]); unnamed ones nominal (``spec``). The default substep follows
            them (0.9 of the stability limit scaled by the fit of
            :meth:`ArmSpec.stability_limit`), so a stiffer or lighter rod stays stable.
    """

    spec: ArmSpec = SHORT_ARM
    n_w = 3
    units = "m"
    input_units = "N m"

    def __init__(self, n_elem: int = 20, dt: float = 0.02, substep_dt: float | None = None,
                 damping: bool = True, fast: bool = True, max_speed: float = 1e3,
                 torque_limit: float | None = None, physical: dict | None = None) -> None:
        super().__init__()
        spec = self.spec
        self._nominal_spec = spec
        self._physical = {"E": spec.youngs_modulus, "rho": spec.density,
                          "radius": spec.radius, "damping": spec.dissipation}
        if n_elem < 4 or dt <= 0 or max_speed <= 0:
            raise ValueError("n_elem >= 4, dt > 0 and max_speed > 0 are required")
        self.name = spec.name
        self.n_elem = int(n_elem)
        self.n_points = spec.n_points
        self.n_u = 2 * spec.n_points
        self.torque_limit = float(spec.torque_limit if torque_limit is None else torque_limit)
        if self.torque_limit <= 0:
            raise ValueError("torque_limit must be positive")
        self.u_low = np.full(self.n_u, -self.torque_limit)
        self.u_high = np.full(self.n_u, self.torque_limit)
        self.length_scale = float(spec.length)
        self.radius = float(spec.radius)
        self.damping = bool(damping)
        self.fast = bool(fast)
        self.max_speed = float(max_speed)
        self.dt = float(dt)
        self._substep_arg = substep_dt
        if substep_dt is not None and substep_dt <= 0:
            raise ValueError("substep_dt must be positive")
        self._set_substep()
        self.dl = spec.length / self.n_elem
        # couple points: arc lengths and the element each one acts on
        self.couple_arclengths = spec.length * np.arange(1, self.n_points + 1) / self.n_points
        self.couple_elements = np.array(
            [min(self.n_elem - 1, max(0, math.ceil(s / self.dl - 1e-9) - 1))
             for s in self.couple_arclengths], dtype=np.int64)
        self._couples = np.zeros((2, self.n_points))
        self._init_kwargs = dict(n_elem=n_elem, dt=dt, substep_dt=substep_dt, damping=damping,
                                 fast=fast, max_speed=max_speed, torque_limit=torque_limit)
        self._build()
        self._rest = self.state
        self._t = np.float64(0.0)
        if physical:
            self.set_physical(physical)

    def _set_substep(self) -> None:
        """n_substeps and substep_dt from the given substep or, by default, 0.9 (undamped:
        0.45) of the stability limit: the measured one of the nominal rod, scaled by the
        fit's ratio of the current rod to the nominal one (1 / sqrt(E / rho) for the
        bending term) when its parameters differ."""
        substep_dt = self._substep_arg
        if substep_dt is None:
            nominal = self._nominal_spec
            limit = nominal.stability_limit(self.n_elem)
            if self.spec != nominal:
                fit = lambda sp: ArmSpec.stability_limit(dataclasses.replace(sp, stable_dt=()),
                                                         self.n_elem)
                limit *= fit(self.spec) / fit(nominal)
            substep_dt = (0.9 if self.damping else 0.45) * limit
        self.n_substeps = max(1, int(math.ceil(self.dt / substep_dt - 1e-9)))
        self.substep_dt = self.dt / self.n_substeps

    # -- physical parameters ----------------------------------------------------------
    def physical_parameters(self) -> dict:
        """``E``, ``rho``, ``radius``, ``damping``: nominal the arm's ``spec``; valid from
        a quarter to four times the nominal E and rho (the substep follows them), half
        to twice the radius (r / L <= 0.1 keeps the short arm a slender rod), 0.3 to
        five times the nominal dissipation (the measured substep limit holds for the
        damped rod: under bang-bang couples at the bound 0.9 of it stays stable down to
        0.3 of the nominal damping, not at 0.1; docs/robots.md)."""
        sp = self._nominal_spec
        return {p.name: p for p in (
            Parameter("E", sp.youngs_modulus, "Pa", 0.25 * sp.youngs_modulus,
                      4.0 * sp.youngs_modulus, "Young's modulus (shear modulus E / 3)"),
            Parameter("rho", sp.density, "kg/m^3", 0.25 * sp.density, 4.0 * sp.density,
                      "density"),
            Parameter("radius", sp.radius, "m", 0.5 * sp.radius, 2.0 * sp.radius,
                      "cross-section radius"),
            Parameter("damping", sp.dissipation, "kg/(m s)", 0.3 * sp.dissipation,
                      5.0 * sp.dissipation,
                      "dissipation per unit length nu (force nu v, couple nu omega)"),
        )}

    def _apply_physical(self, values: dict) -> None:
        """A new spec with the values, the substep for it, and the PyElastica rod rebuilt
        from it (a few ms; the jitted loops take the rod's arrays as arguments, so
        nothing recompiles); the rest state is the straight rod again."""
        self._physical.update(values)
        p = self._physical
        self.spec = dataclasses.replace(self._nominal_spec, youngs_modulus=p["E"],
                                        density=p["rho"], radius=p["radius"],
                                        dissipation=p["damping"])
        self.radius = float(p["radius"])
        self._set_substep()
        self._build()
        self._rest = self.state

    # PyElastica's simulator holds closures (not picklable, and a plain deepcopy would
    # share them with the original rod): copies rebuild the simulator and load the state.
    def __getstate__(self) -> dict:
        return {"kwargs": self._init_kwargs, "state": self.state, "time": self.time,
                "t": float(self._t), "couples": self._couples.copy(),
                "physical": self.physical}

    def __setstate__(self, d: dict) -> None:
        self.__init__(**d["kwargs"], physical=d.get("physical"))
        self.state = d["state"]
        self.time, self._t = d["time"], np.float64(d["t"])
        self._couples[:] = d["couples"]

    # -- construction -----------------------------------------------------------------
    def _build(self) -> None:
        spec = self.spec
        sim = ArmSimulator()
        rod = ea.CosseratRod.straight_rod(
            self.n_elem, np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]),
            spec.length, spec.radius, spec.density, youngs_modulus=spec.youngs_modulus,
            shear_modulus=spec.shear_modulus)
        sim.append(rod)
        sim.constrain(rod).using(OneEndFixedBC, constrained_position_idx=(0,),
                                 constrained_director_idx=(0,))
        sim.add_forcing_to(rod).using(PointCouples, self.couple_elements, self._couples)
        gamma = spec.dissipation * self.dl
        if self.damping:
            sim.dampen(rod).using(ea.AnalyticalLinearDamper,
                                  translational_damping_constant=gamma,
                                  rotational_damping_constant=gamma,
                                  time_step=self.substep_dt)
        sim.finalize()
        self._sim, self._rod = sim, rod
        self._stepper = ea.PositionVerlet()
        self._block = next(iter(sim.final_systems()))
        # the same damping factors as AnalyticalLinearDamper (physical protocol)
        self._coef_t = np.exp(-gamma / rod.mass * self.substep_dt)
        inv_moi = np.ascontiguousarray(np.diagonal(rod.inv_mass_second_moment_of_inertia).T)
        self._coef_r = np.exp(-gamma * inv_moi * self.substep_dt)
        self._fixed_pos = rod.position_collection[..., 0].copy()
        self._fixed_dir = rod.director_collection[..., 0].copy()
        # the fused loop's grouped arguments (views of the memory block, built once)
        self._damping_args = (self.damping, self._coef_t, self._coef_r)
        self._clamp = (self._fixed_pos, self._fixed_dir)
        self._point_couples = (self.couple_elements, self._couples)
        self._arrays = rod_arrays(self._block)

    # -- the contract -----------------------------------------------------------------
    def reset(self) -> None:
        self.state = self._rest
        self._couples[:] = 0.0
        self.time = 0.0
        self._t = np.float64(0.0)

    def _substeps(self, n: int) -> None:
        if self.fast:
            fast_substeps(n, np.float64(self.substep_dt), self._damping_args, self._clamp,
                          self._point_couples, self._arrays)
            self._t = np.float64(self._t + n * self.substep_dt)
        else:
            t, h, step, sim = self._t, self.substep_dt, self._stepper.step, self._sim
            for _ in range(n):
                t = step(sim, t, h)
            self._t = t

    def step(self, u) -> int:
        """Hold the couples ``u`` [N m] for ``dt``; returns the number of clipped components."""
        u, n_clipped = self.check_input(u)
        self._couples[:] = u.reshape(self.n_points, 2).T
        with np.errstate(all="ignore"):
            self._substeps(self.n_substeps)
        self._check_finite()
        self.time += self.dt
        return n_clipped

    def _check_finite(self) -> None:
        rod = self._rod
        if not state_ok(rod.position_collection, rod.director_collection,
                        rod.velocity_collection, rod.omega_collection, self.max_speed):
            raise SimulationDiverged(
                f"{self.name}: the rod blew up at t = {self.time:.3f} s (non-finite state "
                f"or a node faster than {self.max_speed:g} m/s); substep "
                f"{self.substep_dt:.3g} s, n_elem {self.n_elem}")

    def tip(self) -> np.ndarray:
        """Tip (last node) position [m], base at the origin, rest tip at (0, 0, L)."""
        return self._rod.position_collection[:, -1].copy()

    def centerline(self) -> np.ndarray:
        """Node positions, shape ``(n_elem + 1, 3)`` [m]."""
        return self._rod.position_collection.T.copy()

    @property
    def state(self) -> np.ndarray:
        """Flat copy of (positions, directors, velocities, angular velocities)."""
        r = self._rod
        return np.concatenate([r.position_collection.ravel(), r.director_collection.ravel(),
                               r.velocity_collection.ravel(), r.omega_collection.ravel()])

    @state.setter
    def state(self, value) -> None:
        r = self._rod
        value = np.asarray(value, dtype=float)
        parts = (r.position_collection, r.director_collection, r.velocity_collection,
                 r.omega_collection)
        sizes = [p.size for p in parts]
        if value.shape != (sum(sizes),) or not np.all(np.isfinite(value)):
            raise ValueError(f"{self.name}: state must be {sum(sizes)} finite values, "
                             f"got shape {value.shape}")
        offset = 0
        for p, n in zip(parts, sizes):
            p[...] = value[offset:offset + n].reshape(p.shape)
            offset += n

    # -- statics ----------------------------------------------------------------------
    def element_couples(self, u) -> np.ndarray:
        """The external couples per element, ``(3, n_elem)`` material frame [N m]."""
        u, _ = self.check_input(u)
        c = np.zeros((3, self.n_elem))
        pairs = u.reshape(self.n_points, 2)
        for k, e in enumerate(self.couple_elements):
            c[:2, e] += pairs[k]
        return c

    def _static(self, u):
        """(directors, positions, converged) of the static rod under ``u`` (clipped)."""
        rod = self._rod
        c = self.element_couples(u)
        _, directors, positions, ok = static_sweep(
            c, np.ascontiguousarray(rod.bend_matrix), rod.rest_voronoi_lengths,
            rod.rest_lengths, self._fixed_dir, self._fixed_pos)
        return directors, positions, ok

    def static_tip(self, u) -> np.ndarray:
        """The tip [m] of the static state under constant couples ``u`` [N m] (the
        sweep of :meth:`equilibrium`, without its check; the state is untouched)."""
        directors, positions, ok = self._static(u)
        if not ok:
            return super().static_tip(u)
        return positions[:, -1].copy()

    def static_residual(self, u, state=None) -> float:
        """Largest net force [N] or couple [N m] on a free node/element of ``state``
        (default: the current one) under ``u``, by PyElastica's own internal loads."""
        saved = self.state
        try:
            if state is not None:
                self.state = state
            rod = self._rod
            rod.compute_internal_forces_and_torques(np.float64(0.0))
            torque = rod.internal_torques[:, 1:] + self.element_couples(u)[:, 1:]
            return float(max(np.max(np.abs(rod.internal_forces[:, 1:])), np.max(np.abs(torque))))
        finally:
            self.state = saved

    def equilibrium(self, u, method: str = "static") -> np.ndarray:
        """The static state under constant couples ``u`` [N m] (clipped like :meth:`step`).

        ``method="static"``: the tip-to-base sweep of the discrete couple balance
        (milliseconds), verified against PyElastica's internal torques; falls back to
        settling if the check fails. ``"settle"``: :meth:`settle` from the rest state.
        The robot's own state is left untouched.
        """
        if method not in ("static", "settle"):
            raise ValueError("method is 'static' or 'settle'")
        if method == "static":
            directors, positions, ok = self._static(u)
            if ok:
                n = self.n_elem
                x = np.concatenate([positions.ravel(), directors.ravel(),
                                    np.zeros(3 * (n + 1)), np.zeros(3 * n)])
                if self.static_residual(u, x) < 1e-7 * (1.0 + self.torque_limit):
                    return x
        saved, t, tt = self.state, self.time, self._t
        try:
            self.reset()
            self.settle(u)
            return self.state
        finally:
            self.state, self.time, self._t = saved, t, tt

    def static_input(self, z, u0=None, reg: float = 1e-4) -> np.ndarray:
        """The couples [N m] whose static tip is closest to ``z`` [m].

        Bounded least squares over :meth:`static_tip` of the tip error / L plus
        ``reg`` * u / bound (the inputs are redundant: this picks the smallest couples
        among the near-optimal ones; it moves the tip by ~reg^2 L), started at ``u0``,
        within the input box.
        """
        z = np.asarray(z, dtype=float)
        s, L = self.torque_limit, self.length_scale
        x0 = np.zeros(self.n_u) if u0 is None else np.clip(np.asarray(u0, float) / s, -1, 1)

        def residual(x):
            return np.concatenate([(self.static_tip(x * s) - z) / L, reg * x])

        sol = least_squares(residual, x0, bounds=(-1.0, 1.0), xtol=1e-12, ftol=1e-12,
                            gtol=1e-12, max_nfev=100 * self.n_u)
        return self.check_input(sol.x * s)[0]

    def settle(self, u, tol: float = 1e-9, t_max: float | None = None) -> float:
        """Hold ``u`` [N m] from the current state until every node is slower than
        ``tol`` [m/s] (checked each control step); returns the time it took [s].

        Raises ``RuntimeError`` if that takes longer than ``t_max`` (default 200 s
        times L).
        """
        t_max = 200.0 * self.length_scale if t_max is None else float(t_max)
        t0 = self.time
        while True:
            self.step(u)
            v = self._rod.velocity_collection
            if float(np.max(np.sqrt(np.sum(v * v, axis=0)))) < tol:
                return self.time - t0
            if self.time - t0 > t_max:
                raise RuntimeError(f"{self.name}: not settled after {t_max} s")

    # -- rendering --------------------------------------------------------------------
    def skeleton(self, n_ring: int = 12) -> list[np.ndarray]:
        """Polylines [m]: the centerline ``(n_elem + 1, 3)`` first, then one ring of the
        rod's radius around each couple point (the tip ring last), ``(n_ring + 1, 3)``."""
        rod = self._rod
        x = rod.position_collection
        lines = [x.T.copy()]
        phi = np.linspace(0.0, 2 * np.pi, n_ring + 1)
        cos, sin = np.cos(phi)[:, None], np.sin(phi)[:, None]
        for e in self.couple_elements:
            d1, d2 = rod.director_collection[0, :, e], rod.director_collection[1, :, e]
            centre = x[:, e + 1]
            lines.append(centre + self.radius * (cos * d1 + sin * d2))
        return lines


class ShortArm(ElasticArm):
    """The short arm: 1 m, E 10 MPa, nu 7 kg/(m s), 3 couple points, |u_i| <= 45 N m."""

    spec = SHORT_ARM
    name = "short_arm"
    length_scale = SHORT_ARM.length


class LongArm(ElasticArm):
    """The long arm: 3 m, E 20 MPa, nu 5 kg/(m s), 4 couple points, |u_i| <= 20 N m."""

    spec = LONG_ARM
    name = "long_arm"
    length_scale = LONG_ARM.length


def free_vibration(cls: type[ElasticArm], n_elem: int, periods: float,
                   physical: dict | None = None, damping: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] and tips [m] of the undamped arm released from a small static bend.

    The bend is the damped arm's equilibrium under equal binormal couples of 5% of
    the paper's bound (``spec.seed_torque_limit``) split over the points (the tip-force-like shape, close to mode 1); the
    series covers ``periods`` Euler-Bernoulli periods. Used to check the first bending
    frequency against beam theory. ``physical``: the arm's physical parameters (both
    arms); ``damping=True`` releases the damped arm instead (its decay).
    """
    damped = cls(n_elem=n_elem, physical=physical)
    u = np.zeros(damped.n_u)
    u[1::2] = 0.05 * damped.spec.seed_torque_limit / damped.n_points
    arm = cls(n_elem=n_elem, damping=damping, physical=physical)
    arm.state = damped.equilibrium(u)
    n = int(periods / arm.spec.euler_bernoulli_frequency() / arm.dt)
    tips = np.empty((n + 1, 3))
    tips[0] = arm.tip()
    for k in range(n):
        arm.step(np.zeros(arm.n_u))
        tips[k + 1] = arm.tip()
    return np.arange(n + 1) * arm.dt, tips
