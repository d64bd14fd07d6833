"""The paper's soft elastic arms: Cosserat rods on PyElastica (pinned 1.0.x).

A straight rod of length L and radius r, base clamped at the origin, pointing along +z
(rest directors: d1 = +x "normal", d2 = +y "binormal", d3 = +z tangent), no gravity.
Inputs are follower point couples [N m] in the normal (d1) and binormal (d2) material
directions at ``n_points`` equidistant points s_k = k L / n_points, k = 1..n_points (the
last one at the tip); the couple of point k acts on the element whose distal node is
the first node at or beyond s_k. Input order: u = (n_1, b_1, n_2, b_2, ...).

Input set: a box, |u_i| <= ``torque_limit`` for every component (45 N m short arm,
20 N m long arm: calibrated so that the static workspace holds the paper's tracks, a
documented departure from the paper's 15 / 3 N m, which are ``spec.seed_torque_limit``
and reach only 0.46 / 0.55 m radially; docs/arms.md, ``benchmarks/arm_workspace.py``).
``u_low``/``u_high`` (the env's action space) are exactly that box; larger components
are clipped to it one by one (1e308 becomes the bound) and :meth:`ElasticArm.step`
returns how many were.

Damping (the paper's "dissipation per unit length" nu): PyElastica's
``AnalyticalLinearDamper`` with translational and rotational damping constants both
nu * dl (dl = L / n_elem), i.e. a damping force nu * v per unit length on the
centerline and a damping couple nu * omega per unit length on the cross-sections.

Time stepping: PyElastica's ``PositionVerlet`` with a fixed substep of about 0.9 of the
stability limit measured here (pyelastica 1.0.0, damped rod under constant, opposing,
and bang-bang random couples at the bound, 6 s each); ``dt`` (the control period,
default 0.02 s) is an integer number of substeps. Two equivalent integrators: the
public ``stepper.step(sim, t, dt)`` loop, and one numba-jitted loop that calls the
same PyElastica kernels in the same order for all substeps of a control step
(``fast=True``, the default; ``tests/test_arms.py`` checks that both give the same
trajectory to 1e-10; they differ only in the last bits of numpy's SIMD ``pow`` inside
``AnalyticalLinearDamper``). The jitted functions compile on first use (about 20 s on
a busy machine) and are cached in ``__pycache__`` after that.

Statics: with no external forces the internal force of the discrete rod vanishes at
equilibrium (sigma = 0), so the static state under constant couples solves the
discrete couple balance alone; :meth:`ElasticArm.equilibrium` does that by one sweep
from the tip to the base (a 3x3 Newton solve per Voronoi node) and checks the result
against PyElastica's own internal torques. :meth:`ElasticArm.settle` finds it instead
by time stepping.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from scipy.optimize import least_squares

import elastica as ea
from elastica.boundary_conditions import OneEndFixedBC
from elastica.rod.cosserat_rod import (
    _compute_internal_forces,
    _compute_internal_torques,
    _update_accelerations,
    _zeroed_out_external_forces_and_torques,
)
from elastica.rod.data_structures import (
    overload_operator_dynamic_numba,
    overload_operator_kinematic_numba,
)

from .base import Robot, SimulationDiverged

__all__ = ["ArmSpec", "ElasticArm", "ShortArm", "LongArm", "SHORT_ARM", "LONG_ARM"]


@dataclass(frozen=True)
class ArmSpec:
    """Physical parameters of one arm (SI units), from the paper (section 6)."""

    name: str
    length: float            # undeformed length L [m]
    radius: float            # cross-section radius r [m]
    youngs_modulus: float    # E [Pa]
    dissipation: float       # nu, damping per unit length [kg/(m s)]
    poisson_ratio: float     # [-]; shear modulus G = E / (2 (1 + poisson))
    density: float           # rho [kg/m^3]
    n_points: int            # couple points along the arm
    torque_limit: float      # calibrated bound on each couple component [N m] (docs/arms.md)
    seed_torque_limit: float  # the paper's bound [N m] (15 short, 3 long), kept as an option
    # measured stability limits of the damped PositionVerlet substep [s], by n_elem
    stable_dt: tuple = ()

    @property
    def shear_modulus(self) -> float:
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def area(self) -> float:
        return math.pi * self.radius ** 2

    @property
    def second_moment(self) -> float:
        """I = pi r^4 / 4 [m^4]."""
        return math.pi * self.radius ** 4 / 4.0

    def euler_bernoulli_frequency(self, mode: int = 1) -> float:
        """Cantilever bending frequency f_k = (beta_k L)^2 / (2 pi) sqrt(E I / (rho A L^4)) [Hz]."""
        beta_l = (1.8751040687119611, 4.6940911329741745, 7.8547574382376126)[mode - 1]
        return beta_l ** 2 / (2 * math.pi) * math.sqrt(
            self.youngs_modulus * self.second_moment / (self.density * self.area * self.length ** 4))

    def stability_limit(self, n_elem: int) -> float:
        """The largest stable substep [s]: measured where available, else the fit.

        The fit, 1 / dt^2 = 0.942 (E/rho) / dl^2 + 0.658 G / (rho r^2), matches the four
        measurements (both arms, n_elem 20 and 50) within 6%.
        """
        table = dict(self.stable_dt)
        if n_elem in table:
            return table[n_elem]
        dl = self.length / n_elem
        inv2 = (0.942 * self.youngs_modulus / self.density / dl ** 2
                + 0.658 * self.shear_modulus / (self.density * self.radius ** 2))
        return 1.0 / math.sqrt(inv2)


SHORT_ARM = ArmSpec("short_arm", length=1.0, radius=0.05, youngs_modulus=10e6,
                    dissipation=7.0, poisson_ratio=0.5, density=1000.0, n_points=3,
                    torque_limit=45.0, seed_torque_limit=15.0, stable_dt=((20, 4.9e-4), (50, 1.9e-4)))
LONG_ARM = ArmSpec("long_arm", length=3.0, radius=0.05, youngs_modulus=20e6,
                   dissipation=5.0, poisson_ratio=0.5, density=1000.0, n_points=4,
                   torque_limit=20.0, seed_torque_limit=3.0, stable_dt=((20, 6.1e-4), (50, 3.8e-4)))


# ----------------------------------------------------------------------------- PyElastica
class _ArmSimulator(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
    """The PyElastica system collection of one arm."""


@numba.njit(cache=True)
def _add_point_couples(external_torques, elements, couples):
    """external_torques[0:2, elements[k]] += couples[:, k] (material frame) [N m]."""
    for k in range(elements.shape[0]):
        external_torques[0, elements[k]] += couples[0, k]
        external_torques[1, elements[k]] += couples[1, k]


class PointCouples(ea.NoForces):
    """Follower point couples in the d1 (normal) and d2 (binormal) material directions.

    Args:
        elements: element index of each point, shape ``(n_points,)``.
        couples: shared array ``(2, n_points)`` [N m] read at every substep; the robot
            writes its (clipped) input there.
    """

    def __init__(self, elements: np.ndarray, couples: np.ndarray) -> None:
        super().__init__()
        self.elements = elements
        self.couples = couples

    def apply_torques(self, system, time: np.float64 = np.float64(0.0)) -> None:
        _add_point_couples(system.external_torques, self.elements, self.couples)


_constrain_values = OneEndFixedBC.compute_constrain_values
_constrain_rates = OneEndFixedBC.compute_constrain_rates


@numba.njit(cache=True)
def _fast_substeps(n_steps, dt, damped, coef_t, coef_r, fixed_pos, fixed_dir,
                   elements, couples,
                   position, velocity, omega, acceleration, alpha, directors,
                   v_w, dvdt_dwdt, volume, lengths, tangents, radius, rest_lengths,
                   rest_voronoi_lengths, dilatation, voronoi_dilatation, sigma,
                   rest_sigma, shear_matrix, internal_stress, internal_forces,
                   bend_matrix, rest_kappa, kappa, mass_second_moment_of_inertia,
                   inv_mass_second_moment_of_inertia, internal_couple, dilatation_rate,
                   internal_torques, mass, external_forces, external_torques,
                   ghost_elems_idx, ghost_voronoi_idx):
    """``n_steps`` PositionVerlet substeps of one clamped rod, exactly as
    ``PositionVerlet.step`` does them for this system collection: half kinematic step,
    clamp values, internal forces and torques, point couples, accelerations and rates,
    clamp rates, analytical damping, half kinematic step, clamp values, zero the
    external loads. Same PyElastica kernels, same order."""
    half = 0.5 * dt
    n_nodes = velocity.shape[1]
    n_elems = omega.shape[1]
    for _ in range(n_steps):
        overload_operator_kinematic_numba(half, position, directors, velocity, omega)
        _constrain_values(position, fixed_pos, directors, fixed_dir)
        _compute_internal_forces(position, volume, lengths, tangents, radius, rest_lengths,
                                 rest_voronoi_lengths, dilatation, voronoi_dilatation,
                                 directors, sigma, rest_sigma, shear_matrix,
                                 internal_stress, internal_forces, ghost_elems_idx)
        _compute_internal_torques(position, velocity, tangents, lengths, rest_lengths,
                                  directors, rest_voronoi_lengths, bend_matrix, rest_kappa,
                                  kappa, voronoi_dilatation, mass_second_moment_of_inertia,
                                  omega, internal_stress, internal_couple, dilatation,
                                  dilatation_rate, internal_torques, ghost_voronoi_idx)
        _add_point_couples(external_torques, elements, couples)
        _update_accelerations(acceleration, internal_forces, external_forces, mass, alpha,
                              inv_mass_second_moment_of_inertia, internal_torques,
                              external_torques, dilatation)
        overload_operator_dynamic_numba(dt, v_w, dvdt_dwdt)
        _constrain_rates(velocity, omega)
        if damped:
            for i in range(3):
                for k in range(n_nodes):
                    velocity[i, k] *= coef_t[k]
            for i in range(3):
                for k in range(n_elems):
                    omega[i, k] *= coef_r[i, k] ** dilatation[k]
        overload_operator_kinematic_numba(half, position, directors, velocity, omega)
        _constrain_values(position, fixed_pos, directors, fixed_dir)
        _zeroed_out_external_forces_and_torques(external_forces, external_torques)


@numba.njit(cache=True)
def _solve3(A, b):
    """x = A^-1 b for a 3x3 system (Cramer's rule)."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    inv = np.empty((3, 3))
    inv[0, 0] = c00
    inv[1, 0] = c01
    inv[2, 0] = c02
    inv[0, 1] = A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]
    inv[1, 1] = A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]
    inv[2, 1] = A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]
    inv[0, 2] = A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]
    inv[1, 2] = A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]
    inv[2, 2] = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    x = np.empty(3)
    for i in range(3):
        x[i] = (inv[i, 0] * b[0] + inv[i, 1] * b[1] + inv[i, 2] * b[2]) / det
    return x


@numba.njit(cache=True)
def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


@numba.njit(cache=True)
def _matvec(A, x):
    y = np.zeros(3)
    for i in range(3):
        for j in range(3):
            y[i] += A[i, j] * x[j]
    return y


@numba.njit(cache=True)
def _static_sweep(couples, bend, lv, rest_lengths, dir0, pos0):
    """The static rod under element couples ``couples`` (3, n) [N m, material frame].

    With no external forces the internal force of the discrete rod vanishes at rest
    (sigma = 0, e = 1), and PyElastica's internal torque of element j reduces to
    B k_j - B k_{j-1} + (l_j q_j + l_{j-1} q_{j-1}) / 2 with q = k x B k (Voronoi
    curvatures k, bend matrices B, rest Voronoi lengths l; k_{n-1} = 0). Balancing it
    against C_j for j = n-1 .. 1 (element 0 is clamped) gives k_{j-1} from k_j: a 3x3
    Newton solve per node, tip to base. Then Q_{k+1} = exp(-[l_k k_k]x) Q_k (the
    inverse of PyElastica's curvature) and x_{k+1} = x_k + rest_length_k d3_k.
    Returns (kappa (3, n-1), directors (3, 3, n), positions (3, n+1), converged).
    """
    n = couples.shape[1]
    kappa = np.zeros((3, n - 1))
    carry = np.zeros(3)             # B k_j + l_j q_j / 2 of the node beyond
    ok = True
    J = np.empty((3, 3))
    B = np.empty((3, 3))
    target = np.empty(3)
    for j in range(n - 1, 0, -1):
        for r in range(3):
            target[r] = carry[r] + couples[r, j]
            for c in range(3):
                B[r, c] = bend[r, c, j - 1]
        l = lv[j - 1]
        k = _solve3(B, target)
        scale = 1.0
        for r in range(3):
            scale = max(scale, 1.0 + abs(target[r]))
        converged = False
        for _ in range(60):
            Bk = _matvec(B, k)
            q = _cross(k, Bk)
            err = 0.0
            f = np.empty(3)
            for r in range(3):
                f[r] = Bk[r] - 0.5 * l * q[r] - target[r]
                err = max(err, abs(f[r]))
            if err <= 1e-14 * scale:
                converged = True
                break
            # d(k x Bk) = dk x Bk + k x B dk
            for c in range(3):
                e = np.zeros(3)
                e[c] = 1.0
                Bc = np.array([B[0, c], B[1, c], B[2, c]])
                d1 = _cross(e, Bk)
                d2 = _cross(k, Bc)
                for r in range(3):
                    J[r, c] = Bc[r] - 0.5 * l * (d1[r] + d2[r])
            dk = _solve3(J, f)
            for r in range(3):
                k[r] -= dk[r]
        ok = ok and converged
        for r in range(3):
            kappa[r, j - 1] = k[r]
        Bk = _matvec(B, k)
        q = _cross(k, Bk)
        for r in range(3):
            carry[r] = Bk[r] + 0.5 * l * q[r]
    directors = np.empty((3, 3, n))
    for r in range(3):
        for c in range(3):
            directors[r, c, 0] = dir0[r, c]
    R = np.empty((3, 3))
    for m in range(n - 1):
        t0 = -kappa[0, m] * lv[m]
        t1 = -kappa[1, m] * lv[m]
        t2 = -kappa[2, m] * lv[m]
        angle = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
        if angle > 1e-300:
            a0, a1, a2 = t0 / angle, t1 / angle, t2 / angle
        else:
            a0, a1, a2 = 0.0, 0.0, 1.0
        s, c1 = np.sin(angle), 1.0 - np.cos(angle)
        # Rodrigues: I + s K + (1 - cos) K^2, K = [a]x
        R[0, 0] = 1.0 - c1 * (a1 * a1 + a2 * a2)
        R[1, 1] = 1.0 - c1 * (a0 * a0 + a2 * a2)
        R[2, 2] = 1.0 - c1 * (a0 * a0 + a1 * a1)
        R[0, 1] = -s * a2 + c1 * a0 * a1
        R[1, 0] = s * a2 + c1 * a0 * a1
        R[0, 2] = s * a1 + c1 * a0 * a2
        R[2, 0] = -s * a1 + c1 * a0 * a2
        R[1, 2] = -s * a0 + c1 * a1 * a2
        R[2, 1] = s * a0 + c1 * a1 * a2
        for r in range(3):
            for c in range(3):
                acc = 0.0
                for i in range(3):
                    acc += R[r, i] * directors[i, c, m]
                directors[r, c, m + 1] = acc
    positions = np.empty((3, n + 1))
    for i in range(3):
        positions[i, 0] = pos0[i]
    for m in range(n):
        for i in range(3):
            positions[i, m + 1] = positions[i, m] + rest_lengths[m] * directors[2, i, m]
    return kappa, directors, positions, ok


# ----------------------------------------------------------------------------- the robot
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
    """

    spec: ArmSpec = SHORT_ARM
    n_w = 3
    units = "m"
    input_units = "N m"

    def __init__(self, n_elem: int = 20, dt: float = 0.02, substep_dt: float | None = None,
                 damping: bool = True, fast: bool = True, max_speed: float = 1e3,
                 torque_limit: float | None = None) -> None:
        super().__init__()
        spec = self.spec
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
        if substep_dt is None:
            substep_dt = (0.9 if damping else 0.45) * spec.stability_limit(self.n_elem)
        if substep_dt <= 0:
            raise ValueError("substep_dt must be positive")
        self.n_substeps = max(1, int(math.ceil(self.dt / substep_dt - 1e-9)))
        self.substep_dt = self.dt / self.n_substeps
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

    # PyElastica's simulator holds closures (not picklable, and a plain deepcopy would
    # share them with the original rod): copies rebuild the simulator and load the state.
    def __getstate__(self) -> dict:
        return {"kwargs": self._init_kwargs, "state": self.state, "time": self.time,
                "t": float(self._t), "couples": self._couples.copy()}

    def __setstate__(self, d: dict) -> None:
        self.__init__(**d["kwargs"])
        self.state = d["state"]
        self.time, self._t = d["time"], np.float64(d["t"])
        self._couples[:] = d["couples"]

    # -- construction -----------------------------------------------------------------
    def _build(self) -> None:
        spec = self.spec
        sim = _ArmSimulator()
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

    # -- the contract -----------------------------------------------------------------
    def reset(self) -> None:
        self.state = self._rest
        self._couples[:] = 0.0
        self.time = 0.0
        self._t = np.float64(0.0)

    def _substeps(self, n: int) -> None:
        if self.fast:
            b = self._block
            _fast_substeps(
                n, np.float64(self.substep_dt), self.damping, self._coef_t, self._coef_r,
                self._fixed_pos, self._fixed_dir,
                self.couple_elements, self._couples,
                b.position_collection, b.velocity_collection, b.omega_collection,
                b.acceleration_collection, b.alpha_collection, b.director_collection,
                b.v_w_collection, b.dvdt_dwdt_collection, b.volume, b.lengths, b.tangents,
                b.radius, b.rest_lengths, b.rest_voronoi_lengths, b.dilatation,
                b.voronoi_dilatation, b.sigma, b.rest_sigma, b.shear_matrix,
                b.internal_stress, b.internal_forces, b.bend_matrix, b.rest_kappa, b.kappa,
                b.mass_second_moment_of_inertia, b.inv_mass_second_moment_of_inertia,
                b.internal_couple, b.dilatation_rate, b.internal_torques, b.mass,
                b.external_forces, b.external_torques, b.ghost_elems_idx,
                b.ghost_voronoi_idx)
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
        x, v, w = rod.position_collection, rod.velocity_collection, rod.omega_collection
        with np.errstate(all="ignore"):
            ok = (np.all(np.isfinite(x)) and np.all(np.isfinite(v)) and np.all(np.isfinite(w))
                  and np.all(np.isfinite(rod.director_collection))
                  and float(np.max(np.sqrt(np.sum(v * v, axis=0)))) < self.max_speed)
        if not ok:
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
        _, directors, positions, ok = _static_sweep(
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


def free_vibration(cls: type[ElasticArm], n_elem: int, periods: float) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] and tips [m] of the undamped arm released from a small static bend.

    The bend is the damped arm's equilibrium under equal binormal couples of 5% of
    the paper's bound (``spec.seed_torque_limit``) split over the points (the tip-force-like shape, close to mode 1); the
    series covers ``periods`` Euler-Bernoulli periods. Used to check the first bending
    frequency against beam theory.
    """
    damped = cls(n_elem=n_elem)
    u = np.zeros(damped.n_u)
    u[1::2] = 0.05 * damped.spec.seed_torque_limit / damped.n_points
    arm = cls(n_elem=n_elem, damping=False)
    arm.state = damped.equilibrium(u)
    n = int(periods / arm.spec.euler_bernoulli_frequency() / arm.dt)
    tips = np.empty((n + 1, 3))
    tips[0] = arm.tip()
    for k in range(n):
        arm.step(np.zeros(arm.n_u))
        tips[k + 1] = arm.tip()
    return np.arange(n + 1) * arm.dt, tips
