"""The paper's soft elastic arms: Cosserat rods on PyElastica (pinned 1.0.x).

Modules: ``spec`` (physical parameters), ``kernels`` (the point couples and the jitted
substep loop), ``statics`` (the static sweep), ``robot`` (the Robot contract).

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
and bang-bang random couples at the paper's bound, 6 s each; bang-bang couples on the
corners of the calibrated box stay stable, ``tests/test_arms.py``); ``dt`` (the control period,
default 0.02 s) is an integer number of substeps. Two equivalent integrators: the
public ``stepper.step(sim, t, dt)`` loop, and one numba-jitted loop that calls the
same PyElastica kernels in the same order for all substeps of a control step
(``fast=True``, the default; its arrays are passed as a few grouped tuples built
once per rod; ``tests/test_arms.py`` checks that both give the same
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

from .kernels import PointCouples
from .robot import ElasticArm, LongArm, ShortArm, free_vibration
from .spec import LONG_ARM, SHORT_ARM, ArmSpec
from .statics import static_sweep

__all__ = ["ArmSpec", "ElasticArm", "ShortArm", "LongArm", "SHORT_ARM", "LONG_ARM",
           "PointCouples", "free_vibration", "static_sweep"]
