"""The arms' PyElastica pieces and jitted loops: the point couples and the fused substeps.

The fused loop takes the rod's arrays in a few grouped tuples (built once per rod by
:func:`rod_arrays`; they are views of PyElastica's memory block, so they follow every
state assignment made in place).
"""
from __future__ import annotations

import numba
import numpy as np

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

__all__ = ["ArmSimulator", "PointCouples", "rod_arrays", "fast_substeps", "state_ok"]


class ArmSimulator(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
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


def rod_arrays(b) -> tuple:
    """The grouped arrays of memory block ``b`` that :func:`fast_substeps` reads and writes:
    (kinematics, geometry, strains, loads, inertia, ghosts)."""
    kinematics = (b.position_collection, b.velocity_collection, b.omega_collection,
                  b.acceleration_collection, b.alpha_collection, b.director_collection,
                  b.v_w_collection, b.dvdt_dwdt_collection)
    geometry = (b.volume, b.lengths, b.tangents, b.radius, b.rest_lengths,
                b.rest_voronoi_lengths, b.dilatation, b.voronoi_dilatation, b.dilatation_rate)
    strains = (b.sigma, b.rest_sigma, b.shear_matrix, b.bend_matrix, b.rest_kappa, b.kappa)
    loads = (b.internal_stress, b.internal_forces, b.internal_couple, b.internal_torques,
             b.external_forces, b.external_torques)
    inertia = (b.mass, b.mass_second_moment_of_inertia, b.inv_mass_second_moment_of_inertia)
    ghosts = (b.ghost_elems_idx, b.ghost_voronoi_idx)
    return kinematics, geometry, strains, loads, inertia, ghosts


@numba.njit(cache=True)
def fast_substeps(n_steps, dt, damping, clamp, point_couples, rod):
    """``n_steps`` PositionVerlet substeps of one clamped rod, exactly as
    ``PositionVerlet.step`` does them for this system collection: half kinematic step,
    clamp values, internal forces and torques, point couples, accelerations and rates,
    clamp rates, analytical damping, half kinematic step, clamp values, zero the
    external loads. Same PyElastica kernels, same order.

    Args: ``dt`` substep [s]; ``damping`` (on, translational factors per node,
    rotational factors (3, n_elem)); ``clamp`` (fixed position, fixed directors);
    ``point_couples`` (elements, couples (2, n_points) [N m]); ``rod`` the tuples of
    :func:`rod_arrays`.
    """
    damped, coef_t, coef_r = damping
    fixed_pos, fixed_dir = clamp
    elements, couples = point_couples
    kinematics, geometry, strains, loads, inertia, ghosts = rod
    position, velocity, omega, acceleration, alpha, directors, v_w, dvdt_dwdt = kinematics
    (volume, lengths, tangents, radius, rest_lengths, rest_voronoi_lengths, dilatation,
     voronoi_dilatation, dilatation_rate) = geometry
    sigma, rest_sigma, shear_matrix, bend_matrix, rest_kappa, kappa = strains
    (internal_stress, internal_forces, internal_couple, internal_torques, external_forces,
     external_torques) = loads
    mass, mass_second_moment_of_inertia, inv_mass_second_moment_of_inertia = inertia
    ghost_elems_idx, ghost_voronoi_idx = ghosts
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
def state_ok(position, directors, velocity, omega, max_speed) -> bool:
    """Every entry finite and every node slower than ``max_speed`` [m/s] (one pass)."""
    for a in (position, velocity, omega):
        for i in range(a.shape[0]):
            for k in range(a.shape[1]):
                if not np.isfinite(a[i, k]):
                    return False
    for i in range(3):
        for j in range(3):
            for k in range(directors.shape[2]):
                if not np.isfinite(directors[i, j, k]):
                    return False
    limit = max_speed * max_speed
    for k in range(velocity.shape[1]):
        if velocity[0, k] ** 2 + velocity[1, k] ** 2 + velocity[2, k] ** 2 >= limit:
            return False
    return True
