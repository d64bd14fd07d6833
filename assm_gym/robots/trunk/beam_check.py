"""The trunk mesh's stiffness checks, without gravity (where tension stiffening cannot hide
a mesh's stiffness):

- :func:`cylinder_beam_ratio`: a notch-free clamped cylinder meshed like the trunk under a
  tip force, against Euler-Bernoulli + Timoshenko shear;
- :func:`tip_compliance`: the notched trunk's lateral tip compliance at rest with this
  project's FE (linear tets, prism B-bar), for the shipped or a refined mesh;
- :func:`reference_tip_compliance`: the same load case solved by an independent FE library
  (scikit-fem, quadratic tetrahedra, which do not lock) on a refined mesh: the converged
  reference the shipped mesh is compared with (``benchmarks/trunk_validation.py``).
"""
from __future__ import annotations

import numpy as np
from scipy.sparse.linalg import spsolve

from .mesh import build_mesh
from .robot import Trunk


def _tip_load(m) -> np.ndarray:
    """1 mN along +x spread evenly over the nodes of the tip layer, (N, 3) [mN]."""
    tip_layer = m.layer_nodes(len(m.layer_s) - 1)
    f = np.zeros((m.n_nodes, 3))
    f[tip_layer, 0] = 1.0 / len(tip_layer)
    return f


def _compliance(r: Trunk) -> float:
    """Tip deflection [mm] of the linear model K0 dx = f under the 1 mN tip load."""
    f = _tip_load(r.mesh)
    dx = spsolve(r.warped_stiffness().tocsc(), f[r.n_fixed:].ravel()).reshape(-1, 3)
    return float(dx[r.tip_node - r.n_fixed, 0])


def cylinder_beam_ratio(n_rings, ds: float, E: float = 450.0, nu: float = 0.45,
                        radius: float = 10.0, volumetric: str = "prism") -> tuple[float, int]:
    """Euler-Bernoulli (+ Timoshenko shear) over FE tip deflection, and the node count.

    A notch-free cylinder of ``radius`` [mm] meshed by the trunk's own mesh code
    (cross-section ``n_rings``, e.g. the shipped ``(8,)``; axial spacing ``ds`` [mm]),
    clamped like the trunk, without gravity, loaded by 1 mN spread over its tip layer;
    E [kPa], Poisson ``nu``. Linear tetrahedra lock, so the ratio is above 1 and falls
    toward 1 as the mesh refines.
    """
    m = build_mesh(ds=ds, n_rings=n_rings, notched=False, r_base=radius, r_tip=radius)
    r = Trunk(mesh=m, gravity=0.0, nu=nu, E=E, volumetric=volumetric)
    delta = _compliance(r)
    P = m.nodes[m.outer_ring(0)][:, :2]            # the cross-section polygon
    xs, ys = P[:, 0], P[:, 1]
    xn, yn = np.roll(xs, -1), np.roll(ys, -1)
    cr = xs * yn - xn * ys
    A, Iy = cr.sum() / 2, (cr * (xs ** 2 + xs * xn + xn ** 2)).sum() / 12
    L = m.layer_s[-1] - m.layer_s[m.n_fixed // m.nodes_per_layer - 1]
    G, kappa = E / (2 * (1 + nu)), 6 * (1 + nu) / (7 + 6 * nu)
    return (L ** 3 / (3 * E * Iy) + L / (kappa * G * A)) / delta, m.n_nodes


def tip_compliance(**trunk_kwargs) -> tuple[float, int]:
    """Lateral tip compliance [mm/mN] of the notched trunk at rest without gravity (the
    linear model about the undeformed mesh, 1 mN spread over the tip layer), and the
    node count; ``trunk_kwargs`` as :class:`Trunk` (the default is the shipped mesh)."""
    r = Trunk(gravity=0.0, **trunk_kwargs)
    return _compliance(r), r.n_nodes


def reference_tip_compliance(ds: float = 5.0, ds_flank: float = 0.8, n_rings=2,
                             E: float = 450.0, nu: float = 0.45) -> tuple[float, int]:
    """The load case of :func:`tip_compliance` solved by scikit-fem with quadratic
    tetrahedra (P2, no volumetric locking at nu = 0.45) on the trunk mesh of the given
    resolution: the same geometry, clamp and nodal tip load, an independent
    discretisation and assembler. Returns (compliance [mm/mN], P2 nodes).
    Needs the ``reference`` extra (scikit-fem)."""
    try:
        import skfem
        from skfem.models.elasticity import lame_parameters, linear_elasticity
    except ImportError as e:  # pragma: no cover - depends on the extra
        raise ImportError("reference_tip_compliance needs scikit-fem: "
                          "pip install 'assm-gym[reference]'") from e
    m = build_mesh(ds=ds, ds_flank=ds_flank, n_rings=n_rings)
    mesh = skfem.MeshTet(m.nodes.T.copy(), m.tets.T.copy())
    basis = skfem.Basis(mesh, skfem.ElementVector(skfem.ElementTetP2()))
    K = skfem.asm(linear_elasticity(*lame_parameters(E, nu)), basis)
    f = np.zeros(basis.N)
    nodal = basis.nodal_dofs                        # (3, n_vertices): x, y, z dofs
    f[nodal[:, :m.n_nodes].T.ravel()] = _tip_load(m).ravel()
    s_fix = m.layer_s[m.n_fixed // m.nodes_per_layer - 1]
    clamped = np.flatnonzero(basis.doflocs[2] >= -s_fix - 1e-9)
    u = skfem.solve(*skfem.condense(K, f, D=clamped))
    return float(u[nodal[0, m.tip_node]]), basis.N // 3


__all__ = ["cylinder_beam_ratio", "tip_compliance", "reference_tip_compliance"]
