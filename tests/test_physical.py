"""Physical parameters as data (assm_gym/robots/params.py), drawn per episode, and the
physics when they are perturbed: each robot's validated figures move as theory says."""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from helpers import step_jacobian

import assm_gym  # noqa: F401
from assm_gym.robots import ROBOTS, make_robot
from assm_gym.robots.arm import LongArm, ShortArm, free_vibration
from assm_gym.robots.params import Parameter, Randomizer

# ------------------------------------------------------------------------- the tables
EXPECTED = {"double_pendulum": ["m1", "m2", "l1", "l2", "damping"],
            "short_arm": ["E", "rho", "radius", "damping"],
            "long_arm": ["E", "rho", "radius", "damping"],
            "trunk": ["E", "nu", "rho", "damping", "cable_offset"]}


@pytest.fixture(scope="module")
def robots():
    return {name: make_robot(name) for name in ROBOTS}


def test_every_robot_declares_its_parameters_nominal_inside_valid(robots):
    assert set(EXPECTED) == set(ROBOTS)
    for name, r in robots.items():
        table = r.physical_parameters()
        assert list(table) == EXPECTED[name]
        for p in table.values():
            assert isinstance(p, Parameter) and p.unit and p.description
            assert p.low <= p.nominal <= p.high and p.low < p.high
        assert r.physical == {k: p.nominal for k, p in table.items()}
    assert robots["short_arm"].physical["E"] == 10e6 and robots["long_arm"].physical["E"] == 20e6
    assert robots["trunk"].physical["E"] == 450.0
    # the trunk's density is its 42 g on the mesh's volume
    t = robots["trunk"]
    assert t.physical["rho"] * t._volume * 1e-9 == pytest.approx(0.042)


@pytest.mark.parametrize("bad, match", [({"EE": 1.0}, "unknown physical parameter.*valid: E \\[Pa\\]"),
                                        ({"E": math.nan}, "outside its valid range"),
                                        ({"E": 1e9}, "'E' = 1e\\+09 Pa is outside its valid range \\[2.5e\\+06, 4e\\+07\\] Pa"),
                                        ({"rho": "heavy"}, "must be a number")])
def test_bad_values_are_refused_listing_the_valid_ones(bad, match):
    with pytest.raises(ValueError, match=match):
        make_robot("short_arm", physical=bad)


def test_robot_kwargs_set_them(robots):
    env = gym.make("assm_gym/DoublePendulum-Track-v0", robot_kwargs={"physical": {"l1": 1.5}})
    _, info = env.reset(seed=0)
    assert info["physical"]["l1"] == 1.5 and env.unwrapped.robot.physical["l1"] == 1.5
    assert make_robot("trunk", physical={"E": 500.0}).physical["E"] == 500.0


# ------------------------------------------------------------------- drawn per episode
def test_randomised_short_arm_is_recorded_and_the_same_per_seed():
    """The issue's 'done when': a different, recorded robot per seed, the same for the
    same seed, the same track and observations as the nominal env at that seed."""
    env = gym.make("assm_gym/ShortArm-Random-v0", randomize={"E": 0.2})
    nominal = gym.make("assm_gym/ShortArm-Random-v0")
    drawn = {}
    for seed in (0, 1, 2, 0):
        obs, info = env.reset(seed=seed)
        E = info["physical"]["E"]
        assert 8e6 <= E <= 12e6 and info["physical"]["rho"] == 1000.0
        assert env.unwrapped.robot.physical["E"] == E == env.unwrapped.physical["E"]
        assert drawn.setdefault(seed, E) == E
        obs0, _ = nominal.reset(seed=seed)
        np.testing.assert_array_equal(obs, obs0)            # the same track, at rest
        assert env.unwrapped.task == nominal.unwrapped.task
    assert len(set(drawn.values())) == 3
    # the step's info carries it too; the robot is the drawn one (it moves differently)
    u = np.full(6, 20.0)
    env.reset(seed=1)
    nominal.reset(seed=1)
    for _ in range(5):
        *_, info = env.step(u)
        *_, info0 = nominal.step(u)
    assert info["physical"]["E"] == drawn[1]
    assert np.linalg.norm(info["tip"] - info0["tip"]) > 1e-4
    # a reset without a seed draws the next robot of the same stream, reproducibly
    a = [env.reset()[1]["physical"]["E"] for _ in range(2)]
    env.reset(seed=1)
    assert [env.reset()[1]["physical"]["E"] for _ in range(2)] == a and a[0] != a[1]
    # options["robot_seed"] draws another robot on the same track
    _, i1 = env.reset(seed=0, options={"robot_seed": (0, 1)})
    _, i2 = env.reset(seed=0, options={"robot_seed": (0, 2)})
    assert i1["physical"]["E"] != i2["physical"]["E"] != drawn[0]


def test_drawn_values_in_the_episode_record():
    from controllers import ZeroInput, run_episode
    res = run_episode(ZeroInput(), "assm_gym/DoublePendulum-Random-v0", seed=3,
                      env_kwargs={"randomize": {"m2": 0.1, "damping": 0.3},
                                  "max_episode_steps": 5})
    env = gym.make("assm_gym/DoublePendulum-Random-v0", randomize={"m2": 0.1, "damping": 0.3})
    assert res.physical == env.reset(seed=3)[1]["physical"]
    assert 0.9 <= res.physical["m2"] <= 1.1 and res.physical["m2"] != 1.0
    assert 0.7 <= res.physical["damping"] <= 1.3 and res.physical["m1"] == 1.0
    assert run_episode(ZeroInput(), "assm_gym/DoublePendulum-Random-v0", seed=3,
                       env_kwargs={"max_episode_steps": 5}).physical["m2"] == 1.0


def test_distribution_objects_pairs_and_callables():
    from scipy import stats
    env = gym.make("assm_gym/DoublePendulum-Track-v0",
                   randomize={"m1": stats.uniform(1.0, 0.5), "l1": (0.9, 1.1),
                              "damping": lambda rng: 0.5 + rng.random()})
    p = env.reset(seed=4)[1]["physical"]
    assert 1.0 <= p["m1"] <= 1.5 and 0.9 <= p["l1"] <= 1.1 and 0.5 <= p["damping"] <= 1.5
    assert env.reset(seed=4)[1]["physical"] == p
    bad = gym.make("assm_gym/DoublePendulum-Track-v0", randomize={"l2": lambda rng: -1.0})
    with pytest.raises(ValueError, match="randomize\\['l2'\\] drew an invalid value.*0.2, 5"):
        bad.reset(seed=0)


@pytest.mark.parametrize("spec, match", [({"stiffness": 0.2}, "unknown physical parameter.*valid: m1"),
                                         ({"m1": 0.95}, "leaves the valid range \\[0.1, 10\\] kg"),
                                         ({"l1": math.inf}, "finite relative half-width"),
                                         ({"l1": (2.0, 1.0)}, "not a finite range"),
                                         ({"l1": "wide"}, "must be a relative half-width")])
def test_bad_randomize_is_refused_at_make(spec, match):
    with pytest.raises(ValueError, match=match):
        gym.make("assm_gym/DoublePendulum-Track-v0", randomize=spec)


def test_no_randomize_leaves_the_robot_untouched_and_zero_width_is_nominal():
    env = gym.make("assm_gym/ShortArm-Trifolium-v0")
    robot = env.unwrapped.robot
    rod = robot._rod
    env.reset(seed=0)
    assert robot._rod is rod                       # never rebuilt
    a = gym.make("assm_gym/ShortArm-Trifolium-v0", randomize={"E": 0.0, "damping": 0.0})
    oa, _ = a.reset(seed=0)
    o, _ = env.reset(seed=0)
    for _ in range(3):
        oa, *_ = a.step(np.full(6, 10.0))
        o, *_ = env.step(np.full(6, 10.0))
    np.testing.assert_array_equal(oa, o)


def test_draws_do_not_recompile_kernels():
    """The parameters reach the numba kernels as arguments: new draws add no signature."""
    from assm_gym.robots.arm.kernels import fast_substeps
    from assm_gym.robots.trunk import fem
    env = gym.make("assm_gym/ShortArm-Random-v0", randomize={"E": 0.2, "rho": 0.1, "radius": 0.1,
                                                             "damping": 0.3})
    env.reset(seed=0)
    env.step(np.zeros(6))
    n = len(fast_substeps.signatures)
    for seed in (1, 2, 3):
        env.reset(seed=seed)
        env.step(np.zeros(6))
    assert len(fast_substeps.signatures) == n
    trunk = make_robot("trunk")
    trunk.step(np.zeros(8))
    n = len(fem.element_pass.signatures)
    r = Randomizer(trunk, {"E": 0.2, "nu": 0.05, "rho": 0.1, "damping": 0.3, "cable_offset": 0.04})
    trunk.set_physical(r.draw(0))
    trunk.step(np.full(8, 100.0))
    assert len(fem.element_pass.signatures) == n


# ---------------------------------------------- the physics when perturbed: the pendulum
@pytest.mark.parametrize("physical", [{"l1": 1.44, "l2": 1.44}, {"m1": 1.3, "m2": 1.3},
                                      {"m1": 0.7, "m2": 1.6, "l1": 1.3, "l2": 0.6, "damping": 2.0}])
def test_pendulum_small_oscillations_follow_the_lagrangian(physical):
    """The simulated step's eigenvalues are exp(lambda dt) of the linearisation written
    here from the Lagrangian of two uniform rods, for any m1, m2, l1, l2, c1: so equal
    lengths scaled by 1.44 slow both modes by 1.2 and equal masses leave them."""
    r = make_robot("double_pendulum", physical=physical)
    p, g = r.physical, 9.8
    m1, m2, l1, l2, c1 = p["m1"], p["m2"], p["l1"], p["l2"], p["damping"]
    M = np.array([[(m1 / 3 + m2) * l1 ** 2, m2 * l1 * l2 / 2], [m2 * l1 * l2 / 2, m2 * l2 ** 2 / 3]])
    K = g * np.diag([(m1 / 2 + m2) * l1, m2 * l2 / 2])
    c2 = c1 / 2
    C = np.array([[c1 + c2, -c2], [-c2, c2]])
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Mi @ K, -Mi @ C]])
    expected = np.sort_complex(np.exp(np.linalg.eigvals(A) * r.dt))
    got = np.sort_complex(np.linalg.eigvals(step_jacobian(r)))
    np.testing.assert_allclose(got, expected, rtol=1e-6)
    # and the undamped frequencies against the paper's closed form, scaled
    r0 = make_robot("double_pendulum", damping=0.0, physical={k: v for k, v in physical.items()
                                                              if k != "damping"})
    w = np.sort(np.abs(np.angle(np.linalg.eigvals(step_jacobian(r0)))) / r0.dt)[::2]
    if physical.get("l1") == physical.get("l2") and "m1" not in physical:
        expected_w = np.sqrt(g / physical["l1"] * (3 + np.array([-1, 1]) * 6 / math.sqrt(7)))
        np.testing.assert_allclose(w, expected_w, rtol=1e-4)
    if "l1" not in physical:         # equal masses: the frequencies do not move
        np.testing.assert_allclose(w, np.sqrt(g * (3 + np.array([-1, 1]) * 6 / math.sqrt(7))),
                                   rtol=1e-4)
    # statics: the closed-form inverse holds the drawn pendulum at rest
    u = r.static_input([0.2, -0.1])
    r.state = r.equilibrium(u)
    np.testing.assert_allclose(r.state[:2], [0.2, -0.1], atol=1e-12)
    r.step(u)
    assert np.max(np.abs(r.state[2:])) < 1e-12


# --------------------------------------------------- the physics when perturbed: the arms
def _tip_frequency(tips, dt):
    x = tips[:, 0]
    t = np.arange(len(x)) * dt
    i = np.nonzero(np.sign(x[:-1]) * np.sign(x[1:]) < 0)[0]
    tc = t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])
    assert len(tc) >= 4
    return 1.0 / (2.0 * np.mean(np.diff(tc)))


@pytest.mark.parametrize("physical, factor", [({"E": 14.4e6}, 1.2), ({"rho": 1440.0}, 1 / 1.2),
                                              ({"radius": 0.06}, 1.2)])
def test_short_arm_first_bending_frequency_scales_with_r_sqrt_E_over_rho(physical, factor):
    """f_1 = (beta L)^2 / (2 pi L^2) sqrt(E I / (rho A)), proportional to r sqrt(E / rho):
    the measured frequency of the perturbed undamped rod over the nominal one's (the
    discrete rod's +4.5% stiffness cancels) within 1.5%; the substep follows E / rho."""
    t, tips = free_vibration(ShortArm, 20, 3.2)
    f0 = _tip_frequency(tips, t[1] - t[0])
    t, tips = free_vibration(ShortArm, 20, 3.2, physical=physical)
    f = _tip_frequency(tips, t[1] - t[0])
    assert f / f0 == pytest.approx(factor, rel=0.015)
    arm = ShortArm(physical=physical)
    assert arm.spec.euler_bernoulli_frequency() == pytest.approx(
        factor * ShortArm.spec.euler_bernoulli_frequency(), rel=1e-12)
    # the stiffer or lighter rod gets proportionally more substeps (stability)
    assert arm.substep_dt == pytest.approx(ShortArm().substep_dt * (
        1.0 if "radius" in physical else 1.0 / factor), rel=0.03)


@pytest.mark.parametrize("cls", [ShortArm, LongArm])
def test_arm_static_deflection_scales_with_1_over_E_r4(cls):
    """A small tip couple M deflects the tip by (1 - 1/n) M L^2 / (2 E I): E x 1.25 gives
    1 / 1.25 of it, r x 1.1 gives 1 / 1.1^4 (to 1e-3, as the nominal check)."""
    u = np.zeros(cls().n_u)
    u[-1] = 0.02 * cls().torque_limit
    d0 = cls().static_tip(u)[0]
    E0, r0 = cls.spec.youngs_modulus, cls.spec.radius
    assert cls(physical={"E": 1.25 * E0}).static_tip(u)[0] == pytest.approx(d0 / 1.25, rel=1e-3)
    assert cls(physical={"radius": 1.1 * r0}).static_tip(u)[0] == pytest.approx(
        d0 / 1.1 ** 4, rel=1e-3)
    assert cls(physical={"rho": 2000.0, "damping": 2 * cls.spec.dissipation}).static_tip(u)[0] == pytest.approx(d0, rel=1e-9)


def test_short_arm_damping_reaches_the_damper_and_the_decay():
    """The damper's per-substep factors are exp(-nu dl dt / m) on the nodes and
    exp(-nu dl dt / J) on the elements: their logarithms scale with nu exactly. The
    first mode's decay rate sigma (log decrement of the tip's peaks), 3.6 1/s nominal
    (docs/arms.md: 1% settling in 1.24 s), grows at least in proportion to nu: the
    nominal arm is heavily damped (zeta about 0.4), where the non-proportional couple
    damping makes it superlinear (measured: nu x 1.5 gives 1.9 times sigma)."""
    a0, a1 = ShortArm(), ShortArm(physical={"damping": 7.0 * 1.3})
    np.testing.assert_allclose(np.log(a1._coef_t), 1.3 * np.log(a0._coef_t), rtol=1e-12)
    np.testing.assert_allclose(np.log(a1._coef_r), 1.3 * np.log(a0._coef_r), rtol=1e-12)

    def decay(nu):
        t, tips = free_vibration(ShortArm, 20, 2.5, physical={"damping": nu}, damping=True)
        x = tips[:, 0]
        peaks = [k for k in range(1, len(x) - 1)
                 if abs(x[k]) >= abs(x[k - 1]) and abs(x[k]) > abs(x[k + 1])]
        assert len(peaks) >= 3
        return -np.polyfit(t[peaks], np.log(np.abs(x[peaks])), 1)[0]
    s0, s1 = decay(7.0), decay(10.5)
    assert math.log(100) / 1.24 == pytest.approx(s0, rel=0.1)
    assert 1.5 < s1 / s0 < 1.5 ** 2


# -------------------------------------------------- the physics when perturbed: the trunk
@pytest.fixture(scope="module")
def trunk():
    from assm_gym.robots.trunk import Trunk
    return Trunk()


def _sag(t):
    n = t.tip_node
    return t._rest[3 * n + 2] - t.mesh.nodes[n, 2]


def test_trunk_sag_scales_with_rho_over_E_and_the_tip_keeps_its_origin(trunk):
    """The gravity sag (0.61 mm, linear at this size) goes with rho / E: E x 1.25 gives
    1 / 1.25 of it, rho x 1.2 gives 1.2 times, both to 0.2%; the tip is measured from
    the nominal rest tip, so the perturbed trunk rests off 0 by the sag's change."""
    s0 = _sag(trunk)
    rho0 = trunk.physical["rho"]
    try:
        trunk.set_physical(E=450.0 * 1.25)
        assert _sag(trunk) == pytest.approx(s0 / 1.25, rel=2e-3)
        np.testing.assert_allclose(trunk.tip()[2], _sag(trunk) - s0, atol=1e-9)
        assert np.max(np.abs(trunk.force(trunk._rest))) < 1e-5       # its own equilibrium
        trunk.set_physical(E=450.0, rho=1.2 * rho0)
        assert _sag(trunk) == pytest.approx(1.2 * s0, rel=2e-3)
        assert trunk.m_node.sum() == pytest.approx(1.2 * 0.042)
        trunk.set_physical(nu=0.4)
        from assm_gym.robots.trunk import fem
        assert (trunk.mu, trunk.lam) == fem.lame(450.0, 0.4)
        assert trunk.kappa == pytest.approx(450.0 / (3 * (1 - 0.8)))
        trunk.set_physical(nu=0.45)
    finally:
        trunk.set_physical(E=450.0, rho=rho0)
    assert _sag(trunk) == s0 and np.array_equal(trunk.tip(), np.zeros(3))


def test_trunk_cable_offset_scales_the_lever_arm(trunk):
    """A small tension (20 mN on L0) bends the trunk by its moment T d: the lateral static
    tip moves with the cables' offset d (8 / 10 mm and 10.5 / 10 mm, within 0.5%)."""
    u = np.zeros(8)
    u[0] = 20.0
    y0 = trunk.static_tip(u)[1]
    try:
        for off in (8.0, 10.5):
            trunk.set_physical(cable_offset=off)
            assert trunk.static_tip(u)[1] == pytest.approx(y0 * off / 10.0, rel=5e-3)
    finally:
        trunk.set_physical(cable_offset=10.0)
    assert trunk.static_tip(u)[1] == y0


def test_trunk_bending_pair_scales_with_sqrt_E_and_damping():
    """Without gravity (no tension stiffening) the bending pair's natural frequency
    |lambda| goes with sqrt(E): E x 1.44 gives 1.2 times it (within 1%; the damped
    frequency Im lambda moves less, as b K_w grows with E too); the damping scale
    multiplies C, so the real part grows by the scale (1.3, within 2%)."""
    from assm_gym.robots.trunk import Trunk
    t = Trunk(gravity=0.0)
    ev0 = t.linear_spectrum(k=2, sigma=6j)
    t.set_physical(E=450.0 * 1.44)
    ev1 = t.linear_spectrum(k=2, sigma=6j * 1.2)
    assert np.abs(ev1).mean() / np.abs(ev0).mean() == pytest.approx(1.2, rel=0.01)
    t.set_physical(E=450.0, damping=1.3)
    ev2 = t.linear_spectrum(k=2, sigma=6j)
    assert ev2.real.mean() / ev0.real.mean() == pytest.approx(1.3, rel=0.02)


# ------------------------------------------- the default is today's physics, bit for bit
@pytest.mark.parametrize("name, env_id, seed, noise, rel", [
    ("koopman-lqr", "assm_gym/DoublePendulum-Track-v0", 0, "none", 0.0),
    # the trunk's kernels sum in their own order (fem.py's envelope Cholesky): rounding only
    ("koopman-lqr", "assm_gym/Trunk-Figure8-v0", 0, "none", 1e-9),
    # the arms' last bits depend on numpy's SIMD pow in the damper (tests/test_arms.py)
    ("koopman-lqr", "assm_gym/ShortArm-Trifolium-v0", 2, "paper", 1e-12)])
def test_default_envs_reproduce_the_committed_reference(name, env_id, seed, noise, rel):
    """No ``randomize``: the episodes of leaderboard/reference/full/episodes.csv again."""
    import csv
    from pathlib import Path
    from controllers import run_episode
    from leaderboard.entries import ENTRIES, NOISE
    path = Path(__file__).resolve().parent.parent / "leaderboard/reference/full/episodes.csv"
    ref = next(float(r["ise"]) for r in csv.DictReader(path.open())
               if (r["controller"], r["env_id"], r["seed"], r["noise"]) == (name, env_id, str(seed), noise))
    bound = NOISE[env_id] if noise == "paper" else 0.0
    res = run_episode(ENTRIES[name].factory(env_id), env_id, seed=seed,
                      env_kwargs={"feedback_noise": bound})
    assert res.metrics["ise"] == pytest.approx(ref, rel=rel, abs=0.0)
    from assm_gym.envs.registry import ENVS
    robot = ENVS[env_id.split("/")[1]][0]
    assert res.physical == make_robot(robot).physical      # recorded: the nominal robot
