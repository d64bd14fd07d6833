"""The trunk mesh's beam-theory check: a notch-free clamped cylinder under a tip force."""
from __future__ import annotations

import numpy as np
from scipy.sparse.linalg import spsolve

from .mesh import build_mesh
from .robot import Trunk


def cylinder_beam_ratio(n_rings: int, ds: float, E: float = 450.0, nu: float = 0.45,
                        radius: float = 10.0, volumetric: str = "prism") -> tuple[float, int]:
    """Euler-Bernoulli (+ Timoshenko shear) over FE tip deflection, and the node count.

    A notch-free cylinder of ``radius`` [mm] meshed by the trunk's own mesh code
    (``n_rings``, axial spacing ``ds`` [mm]), clamped like the trunk, without gravity,
    loaded by 1 mN spread over its tip layer; E [kPa], Poisson ``nu``. Linear
    tetrahedra lock, so the ratio is above 1 and falls toward 1 as the mesh refines.
    """
    m = build_mesh(ds=ds, n_rings=n_rings, notched=False, r_base=radius, r_tip=radius)
    r = Trunk(mesh=m, gravity=0.0, nu=nu, E=E, volumetric=volumetric)
    tip_layer = m.layer_nodes(len(m.layer_s) - 1)
    f = np.zeros((m.n_nodes, 3))
    f[tip_layer, 0] = 1.0 / len(tip_layer)
    dx = spsolve(r.warped_stiffness().tocsc(), f[r.n_fixed:].ravel()).reshape(-1, 3)
    delta = dx[r.tip_node - r.n_fixed, 0]
    P = m.nodes[m.outer_ring(0)][:, :2]            # the cross-section polygon
    xs, ys = P[:, 0], P[:, 1]
    xn, yn = np.roll(xs, -1), np.roll(ys, -1)
    cr = xs * yn - xn * ys
    A, Iy = cr.sum() / 2, (cr * (xs ** 2 + xs * xn + xn ** 2)).sum() / 12
    L = m.layer_s[-1] - m.layer_s[m.n_fixed // m.nodes_per_layer - 1]
    G, kappa = E / (2 * (1 + nu)), 6 * (1 + nu) / (7 + 6 * nu)
    return (L ** 3 / (3 * E * Iy) + L / (kappa * G * A)) / delta, m.n_nodes
