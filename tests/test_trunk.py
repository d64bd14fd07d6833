"""Fast checks of the soft trunk simulator (docs/robots.md, "The soft trunk").

Figures (sag, spectrum, bowl, cylinder convergence) are printed by
``benchmarks/trunk_validation.py``; these tests hold their physics.
"""
from __future__ import annotations

import numpy as np
import pytest

from assm_gym.robots import SimulationDiverged, make_robot
from assm_gym.robots.trunk import Trunk
from assm_gym.robots.trunk.beam_check import cylinder_beam_ratio
from assm_gym.robots.trunk.cables import cable_points_reference
from assm_gym.robots.trunk.mesh import (build_mesh, neck_radii, notch_centres,
                                        profile_radius, tet_quality)


@pytest.fixture(scope="module")
def trunk():
    return Trunk()


def test_registered_and_contract(trunk):
    r = make_robot("trunk")
    assert isinstance(r, Trunk)
    assert (r.name, r.n_u, r.n_w, r.units, r.input_units, r.dt) == ("trunk", 8, 3, "mm", "mN", 0.01)
    assert r.length_scale == 195.0
    assert np.all(r.u_low == 0) and np.all(r.u_high == 800)
    np.testing.assert_allclose(r.tip(), 0.0, atol=1e-12)


def test_mesh_quality_and_band():
    for kw in ({}, {"ds": 11, "ds_flank": 3.45, "grading": 1.0}, {"n_rings": 3}):
        m = build_mesh(**kw)
        q = tet_quality(m.nodes, m.tets)
        assert q.min() > 0.02, kw                      # none inverted or degenerate
        assert m.half_bandwidth() == 3 * m.nodes_per_layer + 2
        assert np.all(m.fixed[:m.n_fixed]) and not np.any(m.fixed[m.n_fixed:])
    m = build_mesh()
    assert 600 <= m.n_nodes <= 1100
    # prisms (the B-bar's support) add the template's triangle span to the band
    span = np.ptp(m.template[1], axis=1).max()
    assert m.half_bandwidth(prisms=True) == 3 * (m.nodes_per_layer + span) + 2
    # every neck is a layer, with the neck radius (outer polygon area-preserving)
    for c, rn in zip(notch_centres(), neck_radii()):
        layer = int(np.argmin(np.abs(m.layer_s - c)))
        assert abs(m.layer_s[layer] - c) < 1e-9
        ring = m.nodes[m.outer_ring(layer)]
        area = 0.5 * np.abs(np.sum(ring[:, 0] * np.roll(ring[:, 1], -1)
                                   - np.roll(ring[:, 0], -1) * ring[:, 1]))
        assert area == pytest.approx(np.pi * rn ** 2, rel=1e-9)
    # the mesh volume is the notched solid of revolution (piecewise-linear r)
    s = m.layer_s
    r = profile_radius(s)
    exact = np.sum(np.pi / 3 * np.diff(s) * (r[:-1] ** 2 + r[:-1] * r[1:] + r[1:] ** 2))
    from assm_gym.robots.trunk.mesh import signed_volumes
    assert signed_volumes(m.nodes, m.tets).sum() == pytest.approx(exact, rel=0.03)


def test_cables_embedded(trunk):
    pts = trunk.cables.points(trunk.mesh.nodes)
    ref = np.concatenate([cable_points_reference(i) for i in range(8)])
    np.testing.assert_allclose(pts, ref, atol=1e-9)
    assert trunk.cables.pt_w.min() > -1e-9              # inside their tets
    np.testing.assert_allclose(ref[20], [0.0, -3.544, -184.37], atol=5e-3)  # L0 end
    np.testing.assert_allclose(ref[21 * 4 + 9], [0.0, -7.131, -90.94], atol=5e-3)  # S0 end
    # the cable force is -T dL/dx: B = -dL/dx, checked by finite differences
    rng = np.random.default_rng(0)
    x = trunk.x.copy()
    d = np.zeros_like(x)
    d[trunk.n_fixed:] = rng.standard_normal((x.shape[0] - trunk.n_fixed, 3))
    B = trunk.input_matrix()
    eps = 1e-6
    dL = (trunk.cables.lengths(x + eps * d) - trunk.cables.lengths(x - eps * d)) / (2 * eps)
    np.testing.assert_allclose(-d[trunk.n_fixed:].ravel() @ B, dL, rtol=1e-6, atol=1e-8)


def test_consistent_tangent_matches_finite_differences(trunk):
    u = np.array([300.0, 0, 0, 0, 0, 200.0, 0, 0])
    s = trunk.equilibrium(u)
    K = trunk.tangent_stiffness(s, u)
    x = s[:3 * trunk.n_nodes].reshape(-1, 3)
    d = np.random.default_rng(1).standard_normal(trunk.n_free)
    eps = 1e-5

    def force(dx):
        xx = x.copy()
        xx[trunk.n_fixed:] += dx.reshape(-1, 3)
        return trunk.force(np.concatenate([xx.ravel(), 0 * xx.ravel()]), u)

    fd = -(force(eps * d) - force(-eps * d)) / (2 * eps)
    assert np.linalg.norm(fd - K @ d) < 1e-6 * np.linalg.norm(fd)
    assert abs(K - K.T).max() < 1e-9 * abs(K).max()
    # the warped stiffness misses the geometric term: it differs at this state
    Kw = trunk.warped_stiffness(s)
    assert np.linalg.norm((K - Kw) @ d) > 1e-3 * np.linalg.norm(K @ d)


def test_plain_tets_tangent_and_locking(trunk):
    """volumetric="tet": exact tangent too, a one-layer band, and stiffer (locking)."""
    tet = Trunk(volumetric="tet")
    assert tet.kd == 3 * tet.mesh.nodes_per_layer + 2 < trunk.kd
    s = tet.state
    K = tet.tangent_stiffness(s)
    x = s[:3 * tet.n_nodes].reshape(-1, 3)
    d = np.random.default_rng(2).standard_normal(tet.n_free)

    def force(dx):
        xx = x.copy()
        xx[tet.n_fixed:] += dx.reshape(-1, 3)
        return tet.force(np.concatenate([xx.ravel(), 0 * xx.ravel()]))

    fd = -(force(1e-5 * d) - force(-1e-5 * d)) / 2e-5
    assert np.linalg.norm(fd - K @ d) < 1e-6 * np.linalg.norm(fd)
    # the B-bar trunk is softer: it sags more
    n = 3 * trunk.tip_node + 2
    assert trunk.state[n] < tet.state[n]


def test_uniform_mass_lumping(trunk):
    # the reference scene's UniformMass: 42 g shared equally by every node
    assert np.allclose(trunk.m_node, 0.042 / trunk.n_nodes)
    vol = Trunk(lumping="volume").m_node
    assert vol.sum() == pytest.approx(0.042) and vol.std() > 0
    with pytest.raises(ValueError, match="lumping"):
        Trunk(lumping="lumpy")


def test_gravity_rest_state(trunk):
    m = trunk.mesh
    tip0 = m.nodes[m.tip_node]
    rest = trunk.state
    sag = rest[3 * m.tip_node + 2] - tip0[2]
    assert -3.0 < sag < -0.1                              # it hangs lower
    assert np.max(np.abs(trunk.force(rest))) < 1e-5        # static
    # the dynamics keeps it: the rest state is a fixed point of the step
    for _ in range(20):
        trunk.step(np.zeros(8))
    assert np.max(np.abs(trunk.tip())) < 1e-6
    trunk.reset()


def test_spectrum_bending_pair_and_gravity_stiffening(trunk):
    ev = trunk.linear_spectrum(k=2, sigma=11j)
    nog = Trunk(gravity=0.0)
    ev0 = nog.linear_spectrum(k=2, sigma=6j)
    w, w0 = np.abs(ev.imag), np.abs(ev0.imag)
    assert np.all(ev.real < 0) and np.all(ev0.real < 0)     # damped
    assert abs(w[0] - w[1]) < 0.05 * w.mean()                # nearly resonant pair
    # issue 3's targets: within 15% of 10.5-10.9 rad/s, real part within 30% of -1.5
    assert 0.85 * 10.5 < w.mean() < 1.15 * 10.9
    assert -1.3 * 1.5 < ev.real.mean() < -0.7 * 1.5
    assert 3.5 < w0.mean() < 7.0                              # near 5 rad/s without gravity
    assert w.mean() > 1.5 * w0.mean()                         # gravity stiffening
    # the real part is the Rayleigh term on K_w: -(a + b |lambda_0|^2) / 2
    lam0 = np.abs(ev0).mean()
    assert ev.real.mean() == pytest.approx(-(0.1 + 0.1 * lam0 ** 2) / 2, rel=0.2)


def test_discrete_step_matches_linear_spectrum(trunk):
    """The linearised pair is what the implicit step shows (with its damping)."""
    trunk.reset()
    s = trunk.equilibrium(np.array([150.0, 0, 0, 0, 0, 0, 0, 0]))
    trunk.state = s
    ys = []
    for _ in range(150):
        trunk.step(np.zeros(8))
        ys.append(trunk.tip()[1])
    ys = np.array(ys)
    crossings = np.flatnonzero(np.diff(np.sign(ys)) != 0)
    assert len(crossings) >= 4                               # it oscillates
    period = 2 * np.mean(np.diff(crossings)) * trunk.dt
    w = trunk.linear_spectrum(k=2, sigma=11j).imag.__abs__().mean()
    assert 2 * np.pi / period == pytest.approx(w, rel=0.1)
    assert np.abs(ys[-30:]).max() < 0.3 * np.abs(ys[:30]).max()   # it decays
    trunk.reset()


def test_static_inputs_bend_toward_cable_and_lift(trunk):
    tips = {}
    for i in (0, 1, 4):
        u = np.zeros(8)
        u[i] = 350.0
        tips[i] = trunk.static_tip(u)
    # L0 runs along -y, L1 along -x (see cables.py)
    assert tips[0][1] < -10 and abs(tips[0][0]) < 0.2 * abs(tips[0][1])
    assert tips[1][0] < -10 and abs(tips[1][1]) < 0.2 * abs(tips[1][0])
    assert tips[0][2] > 0.5                                   # the bowl: the tip rises
    r0, r1 = np.hypot(*tips[0][:2]), np.hypot(*tips[1][:2])
    assert r0 == pytest.approx(r1, rel=0.1)                   # symmetry of the section
    assert 0 < -tips[4][1] < -tips[0][1]                       # the short cable bends less
    # the equilibrium is a fixed point of the dynamics
    u = np.zeros(8)
    u[0] = 350.0
    trunk.state = trunk.equilibrium(u)
    t0 = trunk.tip()
    for _ in range(10):
        trunk.step(u)
    assert np.max(np.abs(trunk.tip() - t0)) < 1e-3
    trunk.reset()


def test_static_jacobian_matches_finite_differences(trunk):
    # interior tensions, so central differences stay inside the box
    u = np.array([300.0, 100, 60, 40, 150, 80, 70, 50])
    J = trunk.static_jacobian(u)
    for i in (0, 4):
        e = np.eye(8)[i]
        fd = (trunk.static_tip(u + e) - trunk.static_tip(u - e)) / 2
        np.testing.assert_allclose(J[:, i], fd, rtol=1e-4, atol=1e-7)


def test_equilibrium_unique_from_another_start(trunk):
    u = np.array([150.0, 350, 0, 0, 150, 0, 0, 0])
    a = trunk.equilibrium(u)
    other = trunk.equilibrium(np.array([0, 0, 350.0, 0, 0, 0, 350, 0]))
    b = trunk.equilibrium(u, start=other)
    n = 3 * trunk.tip_node
    np.testing.assert_allclose(a[n:n + 3], b[n:n + 3], atol=1e-5)


def test_determinism_and_state_roundtrip(trunk):
    rng = np.random.default_rng(3)
    us = rng.uniform(0, 500, size=(30, 8))

    def run(r):
        r.reset()
        out = []
        for u in us:
            r.step(u)
            out.append(r.state)
        return np.array(out)

    a, b = run(trunk), run(trunk)
    assert np.array_equal(a, b)
    # restore mid-run: the continuation is reproduced bit for bit
    trunk.state = a[9]
    trunk.step(us[10])
    assert np.array_equal(trunk.state, a[10])
    # a state without the rotation cache (the FE phase space) is accepted too
    trunk.state = trunk.fe_state
    assert trunk.state.size == a.shape[1]
    trunk.reset()


def test_bad_input(trunk):
    trunk.reset()
    u = np.array([-5.0, 900, 0, 0, 0, 0, 0, 0])
    assert trunk.step(u) == 2
    s_clip = trunk.state
    trunk.reset()
    trunk.step(np.clip(u, 0, 800))
    assert np.array_equal(trunk.state, s_clip)
    for bad in (np.full(8, np.nan), np.array([0, 0, np.inf, 0, 0, 0, 0, 0]), np.zeros(7)):
        with pytest.raises(ValueError):
            trunk.step(bad)
    # a non-finite state is refused
    with pytest.raises(ValueError):
        trunk.state = np.full(trunk.state.size, np.nan)
    trunk.reset()


def test_large_load_stays_stable(trunk):
    trunk.reset()
    u = np.array([800.0, 0, 0, 0, 800, 0, 0, 0])      # a long and a short cable at 800 mN
    e = []
    for _ in range(100):
        trunk.step(u)
        e.append(trunk.energy())
    assert trunk.min_volume_ratio() > 0.2
    assert np.all(np.isfinite(e)) and max(e) < 1e7          # bounded [uJ]
    assert np.hypot(*trunk.tip()[:2]) > 40                    # it did bend a lot
    trunk.reset()


def test_matrices_for_tpwl(trunk):
    s = trunk.state
    M = trunk.mass_matrix()
    free_mass = trunk.m_node[trunk.n_fixed:].sum()
    assert M.diagonal().sum() == pytest.approx(3 * free_mass)
    assert trunk.m_node.sum() == pytest.approx(0.042)
    K, C = trunk.tangent_stiffness(s), trunk.damping_matrix(s)
    Kw = trunk.warped_stiffness(s)
    assert abs(C - (0.1 * M + 0.1 * Kw)).max() < 1e-12 * abs(C).max()
    B = trunk.input_matrix(s)
    assert B.shape == (trunk.n_free, 8)
    u = np.array([10.0, 0, 20, 0, 0, 5, 0, 0])
    np.testing.assert_allclose(trunk.force(s, u) - trunk.force(s), B @ u, atol=1e-9)
    assert K.shape == (trunk.n_free, trunk.n_free)
    np.testing.assert_array_equal(trunk.free_dofs, np.arange(3 * trunk.n_fixed, 3 * trunk.n_nodes))


def test_skeleton(trunk):
    import time
    trunk.reset()
    t0 = time.perf_counter()
    lines = trunk.skeleton()
    assert time.perf_counter() - t0 < 0.02
    assert all(l.ndim == 2 and l.shape[1] == 3 for l in lines)
    centre = lines[0]
    np.testing.assert_allclose(centre[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(centre[-1], trunk.tip_position())
    assert len(lines) >= 1 + 3 + 8
    assert centre[-1][2] < -190                               # hangs along -z


def _cylinder_ratio(n_rings, ds, nu=0.45, E=450.0, radius=10.0, volumetric="prism"):
    return cylinder_beam_ratio(n_rings, ds, E=E, nu=nu, radius=radius, volumetric=volumetric)[0]


def test_cylinder_converges_toward_euler_bernoulli():
    coarse, fine = _cylinder_ratio(1, 7.0), _cylinder_ratio(2, 5.0)
    assert coarse > fine > 1.0              # linear tets lock: stiffer, less so when refined
    assert _cylinder_ratio(2, 5.0, nu=0.0) < 1.5            # without locking it is close
    # the prism B-bar relieves the volumetric locking of plain tets
    assert _cylinder_ratio(2, 5.0, volumetric="tet") > 1.3 * fine


def test_cylinder_finest_within_15_percent():
    assert _cylinder_ratio(4, 2.5) < 1.15          # 4819 nodes, a linear solve


def test_shipped_cross_section_beam_check_and_stiffness_against_p2_reference():
    """The shipped mesh's own figures (docs/robots.md, "How stiff the shipped mesh is"):
    its cross-section is the stiffest of the beam check, and an independent FE library
    (scikit-fem, quadratic tets) on the same mesh is softer than this FE's linear tets."""
    from assm_gym.robots.trunk.beam_check import reference_tip_compliance, tip_compliance
    shipped = _cylinder_ratio((8,), 11.0)
    assert 1.6 < shipped < 2.0 and shipped > _cylinder_ratio(2, 5.0)
    ours, n = tip_compliance()
    assert n == 657
    p2, _ = reference_tip_compliance(ds=11.0, ds_flank=1.15, n_rings=(8,))
    assert 1.5 * ours < p2 < 3.0 * ours


# -- the volume barrier: inversion robustness (docs/robots.md, "Resistance to inversion") --
def _one_tet_energy_force(x, kappa=1500.0, J0=0.5):
    from assm_gym.robots.trunk import fem
    X = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    tets = np.array([[0, 1, 2, 3]])
    g, vol = fem.reference_gradients(X, tets)
    f = np.zeros((4, 3))
    en, n_active, jmin = fem.barrier_pass(x, x, tets, g, vol, kappa, J0, 0.0, np.zeros(0),
                                          1, 0, f, np.zeros((4, 3)), False)
    K = fem.barrier_blocks(x, tets, g, vol, kappa, J0, True, np.zeros((1, 12, 12)))[0]
    return en, f, K, n_active, jmin


@pytest.mark.parametrize("J_target", [0.45, 0.3, 0.03, -0.2])
def test_barrier_force_and_tangent_match_the_energy(J_target):
    """Inside the barrier (log part and its Taylor continuation below J0 / 10, inverted
    too), the force is -dE/dx and the tangent -df/dx, by central differences."""
    rng = np.random.default_rng(3)
    X = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    x = X + 0.05 * rng.standard_normal((4, 3))
    x[3] = x[0] + (x[3] - x[0]) * 0.0 + np.array([0.1, 0.05, 1.0])
    # move the apex along z until det F is J_target (det F is affine in its height)
    J = lambda y: np.linalg.det(np.stack([y[1] - y[0], y[2] - y[0], y[3] - y[0]], axis=-1))
    x1 = x.copy(); x1[3, 2] += 1.0
    x[3, 2] += (J_target - J(x)) / (J(x1) - J(x))
    en, f, K, n_active, jmin = _one_tet_energy_force(x)
    assert n_active == 1 and jmin == pytest.approx(J_target)
    d = rng.standard_normal((4, 3))
    eps = 1e-6
    e_p = _one_tet_energy_force(x + eps * d)
    e_m = _one_tet_energy_force(x - eps * d)
    assert -(e_p[0] - e_m[0]) / (2 * eps) == pytest.approx(np.sum(f * d), rel=1e-6)
    fd_K = -(e_p[1] - e_m[1]).ravel() / (2 * eps)
    np.testing.assert_allclose(K @ d.ravel(), fd_K, rtol=1e-5, atol=1e-6 * abs(fd_K).max())
    assert np.allclose(K, K.T)
    # the force raises det F: its work along dJ/dx is positive
    dJ = np.array([(J(x + 1e-7 * np.eye(12)[i].reshape(4, 3)) - J(x)) / 1e-7 for i in range(12)])
    assert np.dot(f.ravel(), dJ) > 0


def test_barrier_is_zero_at_small_strain(trunk):
    """The barrier acts only below det F = J0: the rest state and the small-strain
    spectrum are the plain corotational trunk's (bit for bit at rest)."""
    plain = Trunk(barrier=None)
    assert trunk.min_volume_ratio() > trunk.J0
    np.testing.assert_array_equal(trunk._rest, plain._rest)
    u = np.array([150.0, 0, 0, 0, 100, 0, 0, 0])
    trunk.reset(); plain.reset()
    for _ in range(30):
        trunk.step(u); plain.step(u)
    np.testing.assert_array_equal(trunk.state, plain.state)
    assert trunk.n_halvings == 0
    trunk.reset()


def test_full_trunk_tangent_inside_the_barrier(trunk):
    """The trunk's force and consistent tangent at a state with tets inside the barrier
    (the tip pushed into its layer), by central differences."""
    x = trunk._rest[:3 * trunk.n_nodes].reshape(-1, 3).copy()
    n, npl = trunk.tip_node, trunk.mesh.nodes_per_layer
    x[n] = x[n] + 0.75 * (x[n - npl] - x[n])
    s = np.concatenate([x.ravel(), 0 * x.ravel()])
    trunk.state = s
    assert 0 < trunk.min_volume_ratio() < trunk.J0
    K = trunk.tangent_stiffness(s)
    d = np.random.default_rng(4).standard_normal(trunk.n_free)
    eps = 1e-6

    def force(dx):
        xx = x.copy()
        xx[trunk.n_fixed:] += dx.reshape(-1, 3)
        return trunk.force(np.concatenate([xx.ravel(), 0 * xx.ravel()]))

    fd = -(force(eps * d) - force(-eps * d)) / (2 * eps)
    assert np.linalg.norm(fd - K @ d) < 1e-6 * np.linalg.norm(fd)
    trunk.reset()


def test_inverted_tet_is_pushed_back(trunk):
    """A tet inverted by hand gets a restoring force: the dynamics bring det F back
    above zero, with a finite state, instead of failing."""
    trunk.reset()
    x = trunk.x.copy()
    n = trunk.tip_node
    x[n] = x[n - trunk.mesh.nodes_per_layer] + np.array([0, 0, 2.0])   # through its layer
    trunk.state = np.concatenate([x.ravel(), np.zeros(x.size)])
    assert trunk.min_volume_ratio() < 0
    for _ in range(50):
        trunk.step(np.zeros(8))
    assert trunk.min_volume_ratio() > 0.2
    assert np.all(np.isfinite(trunk.state))
    trunk.reset()


# the worst corners of benchmarks/trunk_input_box.py's step responses (lowest det F)
WORST_CORNERS = [[800.0, 800, 0, 0, 800, 800, 0, 800], [0.0, 800, 800, 0, 800, 800, 0, 0]]


@pytest.mark.parametrize("u", WORST_CORNERS)
def test_worst_corners_of_the_input_box_hold(trunk, u):
    """A 2 s step from rest to a corner of the box that inverted the corotational tets
    alone: with the barrier every det F stays positive and the tip finite."""
    from assm_gym.robots.trunk import fem
    trunk.reset()
    jmin = np.inf
    for _ in range(200):
        trunk.step(u)
        jmin = min(jmin, fem.min_det(trunk.x, trunk.tets, trunk.g))
    assert jmin > 0.2 and np.all(np.isfinite(trunk.tip()))
    assert np.linalg.norm(trunk.tip()) > 30          # it did move far [mm]
    plain = Trunk(barrier=None)
    with pytest.raises(SimulationDiverged, match="inverted"):
        for _ in range(200):
            plain.step(u)
    trunk.reset()


def test_equilibrium_after_relaxation_is_the_same(trunk):
    """equilibrium(relax_steps=...) (dynamic relaxation, then Newton) lands on the
    equilibrium the load-stepped Newton finds, and leaves the robot's state alone."""
    u = np.array([0.0, 0, 500, 0, 0, 300, 0, 0])
    trunk.reset()
    before = trunk.state
    a = trunk.equilibrium(u)
    b = trunk.equilibrium(u, relax_steps=60)
    n = 3 * trunk.n_nodes
    np.testing.assert_allclose(a[:n], b[:n], atol=1e-6)
    assert np.all(b[n:2 * n] == 0)
    np.testing.assert_array_equal(trunk.state, before)


def test_static_solve_converges_where_the_tangent_is_indefinite(trunk):
    """An input of benchmarks/trunk_input_box.py's uniform draws at which the consistent
    tangent is indefinite on the way (near buckling): Newton with K_w alone stalled at
    |r| = 0.2-6 mN; the blended fallback converges, to det F > 0."""
    u = np.array([146.0, 770, 641, 385, 651, 482, 524, 731])
    trunk.state = trunk.equilibrium(u, relax_steps=60)
    assert trunk.min_volume_ratio() > 0.3
    assert np.max(np.abs(trunk.force(trunk.state, u))) < 1e-4        # [mN]
    trunk.reset()
