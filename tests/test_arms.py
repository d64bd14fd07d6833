"""The soft elastic arms (PyElastica Cosserat rods) against mechanics and the contract."""
import math
import time

import numpy as np
import pytest

from assm_gym.robots import ROBOTS, SimulationDiverged, make_robot
from assm_gym.robots.arm import LongArm, ShortArm, free_vibration

ARMS = ["short_arm", "long_arm"]


def _random_couples(arm, rng, scale=1.0):
    """Couples uniform in the input box scaled by ``scale`` [N m]."""
    return arm.torque_limit * scale * rng.uniform(-1.0, 1.0, arm.n_u)


def _tip_frequency(tips, dt):
    """First-mode frequency [Hz] from the zero crossings of the tip's x coordinate."""
    x = tips[:, 0]
    t = np.arange(len(x)) * dt
    i = np.nonzero(np.sign(x[:-1]) * np.sign(x[1:]) < 0)[0]
    tc = t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])
    assert len(tc) >= 4, "too few oscillations recorded"
    return 1.0 / (2.0 * np.mean(np.diff(tc)))


# ----------------------------------------------------------------------- the contract
@pytest.mark.parametrize("name", ARMS)
def test_registered_with_the_papers_parameters(name):
    assert name in ROBOTS
    arm = make_robot(name)
    spec = {"short_arm": (1.0, 10e6, 7.0, 3, 45.0, 15.0),
            "long_arm": (3.0, 20e6, 5.0, 4, 20.0, 3.0)}[name]
    L, E, nu, n_points, bound, seed_bound = spec
    assert arm.torque_limit == bound and arm.spec.seed_torque_limit == seed_bound
    np.testing.assert_array_equal(make_robot(name, torque_limit=seed_bound).u_high, seed_bound)
    assert (arm.name, arm.n_w, arm.units, arm.input_units) == (name, 3, "m", "N m")
    assert arm.n_u == 2 * n_points and arm.n_points == n_points
    assert arm.length_scale == L and arm.spec.youngs_modulus == E and arm.spec.dissipation == nu
    np.testing.assert_array_equal(arm.u_high, np.full(arm.n_u, bound))
    np.testing.assert_array_equal(arm.u_low, -arm.u_high)
    assert arm.dt == pytest.approx(0.02) and arm.n_elem == 20
    assert arm.n_substeps * arm.substep_dt == pytest.approx(arm.dt)
    assert arm.substep_dt <= 0.9 * arm.spec.stability_limit(20) + 1e-15
    # couple points equidistant, the last one at the tip
    np.testing.assert_allclose(arm.couple_arclengths, L * np.arange(1, n_points + 1) / n_points)
    assert arm.couple_elements[-1] == arm.n_elem - 1
    np.testing.assert_allclose(arm.tip(), [0.0, 0.0, L], atol=1e-12)


@pytest.mark.parametrize("name", ARMS)
def test_rest_state_stays_at_rest(name):
    arm = make_robot(name)
    for _ in range(10):
        assert arm.step(np.zeros(arm.n_u)) == 0
    np.testing.assert_allclose(arm.tip(), [0.0, 0.0, arm.length_scale], atol=1e-12)
    assert arm.time == pytest.approx(0.2)


@pytest.mark.parametrize("name", ARMS)
def test_input_box_is_the_action_space_clipped_and_counted_per_component(name):
    """The env's action space is exactly the set the robot applies unchanged: its corners
    and edges are not clipped, one float beyond is, per component; huge inputs are
    clipped to the bound (not overflowed)."""
    import gymnasium as gym

    import assm_gym  # noqa: F401 (registers the envs)
    env = gym.make({"short_arm": "assm_gym/ShortArm-Random-v0", "long_arm": "assm_gym/LongArm-Random-v0"}[name])
    arm = env.unwrapped.robot
    space = env.action_space
    np.testing.assert_array_equal(space.high.astype(float), arm.u_high)
    np.testing.assert_array_equal(space.low.astype(float), arm.u_low)
    B = arm.torque_limit
    corner = np.where(np.arange(arm.n_u) % 2, B, -B).astype(float)
    applied, n = arm.check_input(corner)
    np.testing.assert_array_equal(applied, corner)
    assert n == 0
    assert space.contains(corner.astype(np.float32))
    over = corner.copy()
    over[0] = np.nextafter(-B, -np.inf)
    over[3] = np.nextafter(B, np.inf) if corner[3] > 0 else np.nextafter(-B, -np.inf)
    clipped, n = arm.check_input(over)
    np.testing.assert_array_equal(clipped, corner)
    assert n == 2
    huge = np.zeros(arm.n_u)
    huge[1], huge[2] = 1.7e308, -1.7e308
    clipped, n = arm.check_input(huge)
    assert n == 2 and clipped[1] == B and clipped[2] == -B
    assert np.count_nonzero(clipped) == 2
    # clipping means the same motion as the clipped input, and step returns the count
    a, b = make_robot(name), make_robot(name)
    assert a.step(huge) == 2 and b.step(clipped) == 0
    np.testing.assert_array_equal(a.state, b.state)
    # the env counts the same clips; a study bound overrides the calibrated one
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.full(arm.n_u, 2 * B, dtype=np.float32))
    assert info["n_clipped"] == arm.n_u
    assert make_robot(name, torque_limit=2 * B).check_input(huge)[0][1] == 2 * B


@pytest.mark.parametrize("bad", [np.full(6, np.nan), np.array([0, 0, np.inf, 0, 0, 0]), np.zeros(5)])
def test_bad_inputs_raise(bad):
    arm = ShortArm()
    before = arm.state
    with pytest.raises(ValueError):
        arm.step(bad)
    np.testing.assert_array_equal(arm.state, before)


def test_state_restores_the_rod_exactly():
    arm = LongArm()
    rng = np.random.default_rng(3)
    for _ in range(5):
        arm.step(_random_couples(arm, rng))
    saved = arm.state
    us = [_random_couples(arm, rng, 1.3) for _ in range(8)]
    first = []
    for u in us:
        arm.step(u)
        first.append(arm.state)
    arm.state = saved
    for u, s in zip(us, first):
        arm.step(u)
        np.testing.assert_array_equal(arm.state, s)
    # the copy is a copy
    s = arm.state
    s[:] = 0.0
    assert np.any(arm.state != 0.0)
    with pytest.raises(ValueError):
        arm.state = saved[:-1]
    with pytest.raises(ValueError):
        arm.state = np.full_like(saved, np.nan)


@pytest.mark.parametrize("cls", [ShortArm, LongArm])
def test_same_inputs_give_bit_identical_trajectories(cls):
    """Two fresh arms (and one arm after reset) under the same clipped random couples:
    the same states bit for bit (the fused loop's grouped arguments are views of the
    rod, so a state assignment in between changes nothing either)."""
    rng = np.random.default_rng(21)
    a, b = cls(), cls()
    us = [_random_couples(a, rng, 1.2) for _ in range(40)]
    first = []
    for u in us:
        assert a.step(u) == b.step(u)
        np.testing.assert_array_equal(a.state, b.state)
        first.append(a.state)
    a.reset()
    a.state = a.state            # an in-place assignment keeps the fused loop's views
    for u, s in zip(us, first):
        a.step(u)
        np.testing.assert_array_equal(a.state, s)
    assert np.linalg.norm(a.tip() - np.array([0, 0, a.length_scale])) > 0.05 * a.length_scale


@pytest.mark.parametrize("cls", [ShortArm, LongArm])
def test_fast_path_matches_the_public_stepper(cls):
    """The jitted substep loop against PyElastica's PositionVerlet.step, 2 s of random,
    partly clipped couples: equal to 1e-10 (they differ only in the last bits of
    numpy's SIMD pow inside AnalyticalLinearDamper)."""
    fast, public = cls(fast=True), cls(fast=False)
    rng = np.random.default_rng(7)
    worst_tip, moved = 0.0, 0.0
    rest = np.array([0.0, 0.0, fast.length_scale])
    for k in range(100):
        u = _random_couples(fast, rng, 1.3) if k % 10 else np.tile([0.0, fast.torque_limit], fast.n_points)
        assert fast.step(u) == public.step(u)
        worst_tip = max(worst_tip, float(np.max(np.abs(fast.tip() - public.tip()))))
        moved = max(moved, float(np.linalg.norm(public.tip() - rest)))
    assert worst_tip < 1e-10
    a, b = fast.state, public.state
    assert np.max(np.abs(a - b)) < 1e-10 * max(1.0, np.max(np.abs(b)))
    assert moved > 0.02


def test_blow_up_raises_instead_of_returning_nan():
    arm = ShortArm(substep_dt=4 * ShortArm.spec.stability_limit(20))
    u = np.tile([0.0, 15.0], 3)
    with pytest.raises(SimulationDiverged):
        for _ in range(200):
            arm.step(u)
            assert np.all(np.isfinite(arm.tip()))
    # the same input at the default step is fine, and reset recovers the blown-up arm
    ok = ShortArm()
    for _ in range(50):
        ok.step(u)
    assert np.all(np.isfinite(ok.tip()))
    arm.reset()
    np.testing.assert_allclose(arm.tip(), [0.0, 0.0, 1.0], atol=1e-12)


@pytest.mark.parametrize("name", ARMS)
def test_skeleton_is_the_centerline_with_radius_rings(name):
    arm = make_robot(name)
    arm.step(_random_couples(arm, np.random.default_rng(0)))
    lines = arm.skeleton()
    assert len(lines) == 1 + arm.n_points
    assert lines[0].shape == (arm.n_elem + 1, 3)
    np.testing.assert_array_equal(lines[0][-1], arm.tip())
    for ring, e in zip(lines[1:], arm.couple_elements):
        centre = lines[0][e + 1]
        np.testing.assert_allclose(np.linalg.norm(ring - centre, axis=1), arm.radius, rtol=1e-12)
    t0 = time.perf_counter()
    for _ in range(100):
        arm.skeleton()
    assert (time.perf_counter() - t0) / 100 < 0.01  # far below a 10 fps frame budget


# ---------------------------------------------------------------------------- statics
@pytest.mark.parametrize("name", ARMS)
def test_static_solve_balances_pyelastica_loads_and_leaves_state_alone(name):
    arm = make_robot(name)
    rng = np.random.default_rng(11)
    arm.step(_random_couples(arm, rng))
    before, t = arm.state, arm.time
    for _ in range(5):
        u = _random_couples(arm, rng)
        x = arm.equilibrium(u)
        assert arm.static_residual(u, x) < 1e-7
        # the rest state is not an equilibrium of these couples
        assert arm.static_residual(u, arm._rest) > 1e-3
    np.testing.assert_array_equal(arm.state, before)
    assert arm.time == t


@pytest.mark.parametrize("cls", [ShortArm, LongArm])
def test_small_tip_couple_matches_beam_theory(cls):
    """End moment M on a cantilever: Euler-Bernoulli tip deflection M L^2 / (2 E I).

    The discrete rod bends at its n - 1 Voronoi nodes only (PyElastica's clamp holds the
    whole first element), which gives exactly (1 - 1/n) of that for small M: checked
    to 0.1%, and the error shrinks with n_elem.
    """
    L, EI = cls.spec.length, cls.spec.youngs_modulus * cls.spec.second_moment
    errors = []
    for n_elem in (20, 50):
        arm = cls(n_elem=n_elem)
        M = 0.02 * arm.torque_limit
        u = np.zeros(arm.n_u)
        u[-1] = M                               # binormal (d2 = +y) couple at the tip
        tip = arm.static_tip(u)
        eb = M * L ** 2 / (2 * EI)
        assert tip[0] == pytest.approx(eb * (1 - 1 / n_elem), rel=1e-3)
        assert abs(tip[1]) < 1e-9
        errors.append(abs(tip[0] / eb - 1))
    assert errors[1] < errors[0] < 0.06


@pytest.mark.parametrize("name", ARMS)
def test_statics_are_axisymmetric(name):
    """Rotating every couple by alpha in its (normal, binormal) plane rotates the static
    tip by alpha about the arm's axis."""
    arm = make_robot(name)
    rng = np.random.default_rng(5)
    u = _random_couples(arm, rng)
    tip = arm.static_tip(u)
    for alpha in (0.7, 2.5):
        c, s = math.cos(alpha), math.sin(alpha)
        pairs = u.reshape(-1, 2) @ np.array([[c, s], [-s, c]])
        rot = arm.static_tip(pairs.ravel())
        assert rot[2] == pytest.approx(tip[2], abs=1e-9)
        assert np.hypot(rot[0], rot[1]) == pytest.approx(np.hypot(tip[0], tip[1]), abs=1e-9)
        dphi = math.atan2(rot[1], rot[0]) - math.atan2(tip[1], tip[0])
        assert math.cos(dphi) == pytest.approx(c, abs=1e-7)
        assert abs(math.sin(dphi)) == pytest.approx(abs(s), abs=1e-7)


def test_static_state_unique_and_stable_short_arm():
    """Settling from rest and from another arm's equilibrium reaches the static solve;
    a kicked equilibrium returns to it."""
    arm = ShortArm()
    rng = np.random.default_rng(2)
    u = _random_couples(arm, rng)
    target = arm.static_tip(u)
    arm.settle(u, tol=1e-7)
    from_rest = arm.tip()
    arm.state = arm.equilibrium(-u[::-1])
    arm.settle(u, tol=1e-7)
    from_other = arm.tip()
    np.testing.assert_allclose(from_rest, target, atol=1e-6)
    np.testing.assert_allclose(from_other, target, atol=1e-6)
    assert np.linalg.norm(target - np.array([0, 0, 1.0])) > 0.05
    # kick: random node velocities of 0.5 m/s
    arm.state = arm.equilibrium(u)
    s = arm.state
    n = arm.n_elem
    off = 3 * (n + 1) + 9 * n
    s[off:off + 3 * (n + 1)] = rng.normal(scale=0.5, size=3 * (n + 1))
    s[off:off + 3] = 0.0                          # the clamped node stays put
    arm.state = s
    arm.step(u)
    assert np.linalg.norm(arm.tip() - target) > 1e-4
    arm.settle(u, tol=1e-7)
    np.testing.assert_allclose(arm.tip(), target, atol=1e-6)


# --------------------------------------------------------------------------- dynamics
def _free_vibration(cls, n_elem, periods=4.2):
    t, tips = free_vibration(cls, n_elem, periods)
    return tips, t[1] - t[0]


@pytest.mark.parametrize("cls, n_elem", [(ShortArm, 20), (LongArm, 30)])
def test_undamped_first_bending_frequency_within_5_percent_of_euler_bernoulli(cls, n_elem):
    """The long arm at n_elem 30: at the default 20 the clamped first element makes the
    discrete rod stiff by +4.9% (zero crossings over 6 periods; +5.1% by a sine fit),
    too close to 5% to test; the short arm is +4.5% at 20. benchmarks/arm_validation.py
    prints both resolutions."""
    tips, dt = _free_vibration(cls, n_elem)
    f_eb = cls.spec.euler_bernoulli_frequency()
    f = _tip_frequency(tips, dt)
    assert abs(f / f_eb - 1.0) < 0.05
    # undamped: the amplitude does not decay
    assert np.max(np.abs(tips[-int(1 / f_eb / dt):, 0])) > 0.95 * abs(tips[0, 0])


def _settling_time(arm, u, t_end):
    """1% settling time [s] of the tip after releasing the equilibrium of ``u``."""
    arm.state = arm.equilibrium(u)
    rest = np.array([0.0, 0.0, arm.length_scale])
    d0 = np.linalg.norm(arm.tip() - rest)
    last_out = 0.0
    while arm.time < t_end:
        arm.step(np.zeros(arm.n_u))
        if np.linalg.norm(arm.tip() - rest) > 0.01 * d0:
            last_out = arm.time
    return last_out


def test_short_arm_settles_within_1_percent_in_about_1_5_s():
    arm = ShortArm()
    u = np.tile([0.0, 15.0], 3)
    t = _settling_time(arm, u, 4.0)
    assert 0.75 < t < 2.5


def test_long_arm_settles_within_1_percent_in_about_8_s():
    arm = LongArm()
    t = _settling_time(arm, np.tile([0.0, 3.0], 4), 20.0)
    assert 4.0 < t < 12.0


@pytest.mark.slow
@pytest.mark.parametrize("cls", [ShortArm, LongArm])
def test_first_bending_frequency_converges_with_n_elem(cls):
    """n_elem 50 is closer to Euler-Bernoulli than n_elem 20."""
    errs = []
    for n_elem in (20, 50):
        tips, dt = _free_vibration(cls, n_elem)
        errs.append(abs(_tip_frequency(tips, dt) / cls.spec.euler_bernoulli_frequency() - 1.0))
    assert errs[1] < errs[0] and errs[1] < 0.025


def test_static_state_unique_long_arm():
    arm = LongArm()
    rng = np.random.default_rng(4)
    u = _random_couples(arm, rng)
    target = arm.static_tip(u)
    arm.state = arm.equilibrium(-u)
    arm.settle(u, tol=1e-7)
    np.testing.assert_allclose(arm.tip(), target, atol=1e-5)


def test_copies_are_independent_and_exact():
    import copy
    import pickle

    arm = LongArm()
    arm.step(np.tile([1.0, 2.0], 4))
    for other in (copy.deepcopy(arm), pickle.loads(pickle.dumps(arm))):
        np.testing.assert_array_equal(other.state, arm.state)
        assert other.time == arm.time
        u = np.tile([-2.0, 1.0], 4)
        before = arm.state
        other.step(u)
        np.testing.assert_array_equal(arm.state, before)   # the original is untouched
        arm_copy = copy.deepcopy(arm)
        arm_copy.step(u)
        np.testing.assert_array_equal(other.state, arm_copy.state)


@pytest.mark.parametrize("cls", [ShortArm, LongArm])
def test_default_substep_survives_bang_bang_couples_at_the_bound(cls):
    """3 s of couples on random corners of the input box, a new one every control step
    (the case that set the measured stability limit, now at the calibrated bound), then
    1 s of all couples aligned: the rod stays finite and stretches by less than 2%."""
    arm = cls()
    rng = np.random.default_rng(8)
    L = arm.length_scale
    for k in range(200):
        if k < 150:
            u = arm.torque_limit * np.sign(rng.uniform(-1.0, 1.0, arm.n_u))
        else:
            u = np.tile([0.0, arm.torque_limit], arm.n_points)
        arm.step(u)
        assert np.linalg.norm(arm.tip()) < 1.02 * L
    assert np.linalg.norm(arm.tip() - arm.static_tip(u)) < 0.4 * L   # on its way (long: 8 s settling)


# the static workspace's radial reach at the calibrated bound (docs/arms.md,
# benchmarks/arm_workspace.py): 0.785 m short (the paper's cap spans 0.8 m), 2.351 m long
DOCUMENTED_REACH = {"short_arm": 0.785, "long_arm": 2.351}


@pytest.mark.parametrize("name", ARMS)
def test_static_workspace_reaches_the_documented_radius(name):
    """A local search from the widest of 300 random box corners reaches the documented
    radius (to 5 mm), and no random input of the box goes beyond it."""
    from scipy.optimize import minimize

    arm = make_robot(name)
    B, rng = arm.torque_limit, np.random.default_rng(1)
    U = np.concatenate([B * np.sign(rng.uniform(-1, 1, (300, arm.n_u))),
                        B * rng.uniform(-1, 1, (300, arm.n_u))])
    rho = np.array([np.hypot(*arm.static_tip(u)[:2]) for u in U])
    assert rho.max() < DOCUMENTED_REACH[name] + 0.005
    best = 0.0
    for j in np.argsort(rho)[-3:]:
        sol = minimize(lambda x: -np.hypot(*arm.static_tip(x * B)[:2]), U[j] / B,
                       method="L-BFGS-B", bounds=[(-1.0, 1.0)] * arm.n_u)
        best = max(best, -sol.fun)
    assert best == pytest.approx(DOCUMENTED_REACH[name], abs=0.005)
    if name == "short_arm":
        assert 0.75 <= best <= 0.85
    # at the paper's bound the reach is far smaller (why the bound was calibrated)
    seed = make_robot(name, torque_limit=arm.spec.seed_torque_limit)
    assert max(np.hypot(*seed.static_tip(u * seed.torque_limit / B)[:2]) for u in U) < 0.6


def test_spiral_precomputed_arc_lengths_give_the_constant_speed_track():
    """The Spiral keeps its polyline's arc lengths: evaluating it equals interpolating the
    polyline at constant speed from scratch, and equal time steps are equal arc steps."""
    from assm_gym.tasks.tracks import Spiral

    task = Spiral()
    pts = task._table[1]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=-1))])
    t = np.linspace(0.0, task.duration, 997)
    q = t / task.duration * s[-1]
    ref = np.stack([np.interp(q, s, pts[:, k]) for k in range(3)], axis=-1)
    np.testing.assert_array_equal(task(t), ref)
    steps = np.linalg.norm(np.diff(task(t), axis=0), axis=-1)
    assert np.ptp(steps) < 1e-3 * steps.mean()
    assert task(0.3 * task.duration).shape == (3,)


def test_workspace_static_points_reach_the_rim_that_a_latin_hypercube_misses():
    """The long arm's probing preset (``static="workspace"``): the chosen static tips reach
    polar angles that as many Latin-hypercube inputs do not, each input lies in the box
    and is the smallest that holds its tip (the static map is one branch), and the tips
    are spread (farthest-point sampling: no two closer than a tenth of the spread)."""
    from controllers.ssm.probing import static_inputs, workspace_inputs
    from controllers.ssm.signals import latin_hypercube
    robot = make_robot("long_arm")
    rng = np.random.default_rng(3)
    U = workspace_inputs(robot, 8, 160, rng)
    assert U.shape == (8, robot.n_u) and np.all(np.abs(U) <= robot.torque_limit + 1e-9)
    tips = np.stack([robot.static_tip(u) for u in U])
    polar = lambda z: np.degrees(np.arctan2(np.hypot(z[..., 0], z[..., 1]), z[..., 2]))
    lhs = robot.u_low + (robot.u_high - robot.u_low) * (latin_hypercube(160, robot.n_u, rng) + 1) / 2
    lhs_polar = polar(np.stack([robot.static_tip(u) for u in lhs]))
    assert polar(tips).max() > lhs_polar.max() + 5.0 > 45.0
    d = np.linalg.norm(tips[:, None] - tips[None], axis=-1)[np.triu_indices(8, 1)]
    assert d.min() > 0.1 * d.max()
    for u, z in zip(U[:2], tips[:2]):          # no smaller input holds the same tip
        assert np.linalg.norm(robot.static_input(z, u0=0.5 * u)) >= np.linalg.norm(u) - 1e-2 * robot.torque_limit
    # the preset: the origin first, then the workspace points
    from controllers.ssm.probing import preset
    W = static_inputs(robot, preset("long_arm", n_static=4, candidates=40), np.random.default_rng(0))
    assert W.shape == (4, robot.n_u) and not W[0].any() and np.all(np.abs(W[1:]).max(1) > 1.0)
