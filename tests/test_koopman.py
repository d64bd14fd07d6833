"""Koopman static pregain: the fit, the LQR gain, the model file, closed loops (fast)."""
import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import cont2discrete

import assm_gym  # noqa: F401
from baselines import koopman as kp
from controllers import EpisodeSpec, ZeroInput, run_episode
from controllers.ssm import SSMFileError, finite_difference, probe


def _linear_system(rng, n=4, m=2):
    A = rng.normal(size=(n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)     # stable
    return A, rng.normal(size=(n, m))


def test_least_squares_recovers_a_linear_system():
    rng = np.random.default_rng(0)
    A, B = _linear_system(rng)
    w = rng.uniform(0.5, 3.0, size=(2, 3))
    ph = rng.uniform(0, 2 * np.pi, size=(2, 3))

    def u(t):
        return np.sin(np.multiply.outer(np.atleast_1d(t), w) + ph).sum(-1)   # smooth input

    dt = 0.01
    t = np.arange(0, 20.0 + 1e-9, dt)
    sol = solve_ivp(lambda s, y: A @ y + B @ u(s)[0], (0, t[-1]), rng.normal(size=4),
                    t_eval=t, method="DOP853", rtol=1e-13, atol=1e-13)
    Y = sol.y.T
    m = 4
    A_hat, B_hat = kp.fit_lti(Y[m:-m], finite_difference(Y, dt, 8), u(t)[m:-m])
    assert np.max(np.abs(A_hat - A)) < 1e-8
    assert np.max(np.abs(B_hat - B)) < 1e-8


def test_static_map_is_recovered():
    rng = np.random.default_rng(1)
    G = rng.normal(size=(8, 3))
    Z = rng.normal(size=(25, 3))
    assert np.max(np.abs(kp.fit_static_gain(Z, Z @ G.T, ridge=0.0) - G)) < 1e-8
    # the default ridge is negligible; a large one shrinks G
    assert np.max(np.abs(kp.fit_static_gain(Z, Z @ G.T) - G)) < 1e-6
    assert np.linalg.norm(kp.fit_static_gain(Z, Z @ G.T, ridge=10.0)) < 0.5 * np.linalg.norm(G)


def test_lqr_gain_is_the_riccati_solution():
    rng = np.random.default_rng(2)
    A, B = _linear_system(rng, 6, 3)
    Q, R, h = np.diag(rng.uniform(0.5, 2, 6)), np.diag(rng.uniform(0.1, 1, 3)), 0.01
    K, P = kp.lqr_gain(A, B, Q, R, h)
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(6), np.zeros((6, 3))), h, method="zoh")
    assert np.allclose(kp.zoh(A, B, h)[0], Ad, atol=1e-12)
    # P solves the discrete algebraic Riccati equation ...
    res = Ad.T @ P @ Ad - P - Ad.T @ P @ Bd @ np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad) + Q
    assert np.max(np.abs(res)) < 1e-8 * np.max(np.abs(P))
    # ... and K is the limit of the Riccati difference equation
    Pk = Q.copy()
    for _ in range(20000):
        Kk = np.linalg.solve(R + Bd.T @ Pk @ Bd, Bd.T @ Pk @ Ad)
        Pk = Q + Ad.T @ Pk @ (Ad - Bd @ Kk)
    assert np.max(np.abs(K - Kk)) < 1e-8 * max(1.0, np.max(np.abs(K)))
    assert np.max(np.abs(np.linalg.eigvals(Ad - Bd @ K))) < 1


def test_lift_and_regression_samples_are_aligned():
    z = np.arange(20.0)[:, None] * np.array([1.0, 2.0])
    Y = kp.lift(z)
    assert np.array_equal(Y[3], [3, 6, 4, 8])          # (z_{k-1}, z_k)
    u = np.ones((19, 1))
    Ys, Yd, Us = kp.samples_of_run(z, u, 0.5, 8)
    assert Ys.shape == Yd.shape == (len(Y) - 8, 4) and Us.shape == (len(Ys), 1)
    assert np.allclose(Yd, [[2, 4, 2, 4]])              # dz/dt of a ramp of slope 1 per 0.5 s


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory):
    path = tmp_path_factory.mktemp("kp") / "dp.npz"
    probe("double_pendulum", seed=0, progress=False, grid=3, n_decays=1, n_test=0, t_decay=0.5,
          t_ctrl=4.0, t_large=8.0).save(path)
    return path


def test_command_learns_a_model_file_that_round_trips(tiny_data, tmp_path, capsys):
    out = tmp_path / "m.npz"
    assert kp.main([str(tiny_data), "-o", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    m = kp.KoopmanModel.load(out)
    again = kp.fit(tiny_data)
    assert np.array_equal(m.A, again.A) and np.array_equal(m.G, again.G)   # same data, same fit
    assert m.hash == again.save(tmp_path / "m2.npz")
    assert m.robot == "double_pendulum" and m.dim == 4 and m.n_u == 2
    # the pendulum's torques are odd in the angles: G is near its linearisation
    mgl = 9.8
    assert np.allclose(m.G, [[1.5 * mgl, 0.5 * mgl], [0.0, 0.5 * mgl]], atol=0.3)
    raw = bytearray(out.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    bad = tmp_path / "bad.npz"
    bad.write_bytes(bytes(raw))
    with pytest.raises(SSMFileError):
        kp.KoopmanModel.load(bad)
    with pytest.raises(SSMFileError, match="koopman_model"):
        kp.KoopmanModel.load(tiny_data)                 # a data set, not a model
    assert kp.main([str(tmp_path / "none.npz")]) == 2


def test_shipped_models_exist_for_every_robot():
    for robot in ("double_pendulum", "trunk", "short_arm", "long_arm"):
        m = kp.load_koopman(robot)
        assert m.robot == robot and m.dim == 2 * m.n_w
        assert m.G.shape == (m.n_u, m.n_w)
        # the arms' fits are slightly unstable (max Re eig > 0); the LQR loop is stable
        c = kp.KoopmanLQR(m)
        Ad, Bd = kp.zoh(m.A, m.B, m.dt)
        assert np.max(np.abs(np.linalg.eigvals(Ad - Bd @ c.K))) < 1


def test_lqr_tracks_the_pendulum_track():
    env = "assm_gym/DoublePendulum-Track-v0"
    r = run_episode(kp.koopman_lqr(env), env, seed=0)
    zero = run_episode(ZeroInput(), env, seed=0)
    assert not r.diverged and r.controller == "koopman-lqr"
    # measured 2.3e-4 rad^2 s against zero input's 1.22 (the pendulum is near-linear here)
    assert r.metrics["ise"] < 1e-2 * zero.metrics["ise"]
    assert r.metrics["tube_fraction"] == 1.0


def test_model_refuses_another_robot():
    ctrl = kp.KoopmanLQR(kp.load_koopman("double_pendulum"))
    with pytest.raises(ValueError, match="robot"):
        run_episode(ctrl, "assm_gym/Trunk-Figure8-v0", seed=0)
    with pytest.raises(ValueError, match="Qz"):
        kp.KoopmanLQR(kp.load_koopman("double_pendulum"), Qz=[1.0, 2.0, 3.0])


def _short_run(ctrl, env_id, steps):
    """The first ``steps`` control steps of an episode: (tip errors, zero-input errors)."""
    errs = {}
    for c in (ctrl, ZeroInput()):
        env = gym.make(env_id)
        obs, info = env.reset(seed=0)
        c.reset(EpisodeSpec.from_env(env, c.privileged))
        e = []
        for _ in range(steps):
            u = c.act(obs, info)
            assert np.all(u >= env.unwrapped.robot.u_low) and np.all(u <= env.unwrapped.robot.u_high)
            obs, _, term, _, info = env.step(u)
            assert not term
            e.append(np.linalg.norm(info["tip"] - info["target"]))
        errs[c.name] = np.array(e)
        env.close()
    return errs


@pytest.mark.parametrize("env_id,steps", [("assm_gym/Trunk-Figure8-v0", 150),
                                          ("assm_gym/ShortArm-Trifolium-v0", 60),
                                          ("assm_gym/LongArm-Spiral-v0", 60)])
def test_lqr_runs_the_start_of_each_robots_track(env_id, steps):
    errs = _short_run(kp.koopman_lqr(env_id), env_id, steps)
    e, zero = errs["koopman-lqr"], errs["zero-input"]
    assert np.all(np.isfinite(e))
    assert e[steps // 2:].mean() < zero[steps // 2:].mean()


def test_mpc_on_the_core_tracks_the_pendulum_and_the_trunk_start():
    from controllers.mpc import MPC
    env = "assm_gym/DoublePendulum-Track-v0"
    ctrl = kp.koopman_mpc(env)
    assert isinstance(ctrl, MPC) and ctrl.name == "koopman-mpc" and not ctrl.privileged
    assert ctrl.settings.cost.input_cost == "target"     # G Gamma is the input-cost centre
    errs = _short_run(ctrl, env, 300)
    e, zero = errs["koopman-mpc"], errs["zero-input"]
    assert e[150:].mean() < 0.1 * zero[150:].mean()
    assert ctrl.diagnostics()["solver_failures"] == 0
    errs = _short_run(kp.koopman_mpc("assm_gym/Trunk-Figure8-v0"), "assm_gym/Trunk-Figure8-v0", 100)
    assert errs["koopman-mpc"][50:].mean() < errs["zero-input"][50:].mean()


def test_koopman_mpc_takes_its_own_row(monkeypatch):
    """koopman_mpc reads the Koopman row of the closed-loop table, not the aSSM's: a marked
    Koopman row here, and each preset's row of the shipped table."""
    from controllers.mpc import TABLE, ClosedLoop, closed_loop
    env = "assm_gym/LongArm-Spiral-v0"
    for preset in ("tuned", "paper"):
        got = kp.koopman_mpc(env, preset=preset).settings
        assert got == closed_loop("long_arm", "free", preset, model="koopman").settings
    assert kp.koopman_mpc(env).settings.cost.Ru == 0.01       # the paper's Koopman Ru
    key = ("long_arm", "free", "tuned")
    row = dict(TABLE[key])
    row["koopman"] = ClosedLoop(row["koopman"].recipe, row["koopman"].interpolation,
                                row["koopman"].settings.replace(horizon=3, Ru=0.123))
    monkeypatch.setitem(TABLE, key, row)
    cost = kp.koopman_mpc(env, preset="tuned").settings.cost
    assert (cost.horizon, cost.Ru) == (3, 0.123)
    assert closed_loop("long_arm").settings.cost.Ru != 0.123   # the aSSM's row is its own


def test_linear_local_model_is_consistent():
    m = kp.load_koopman("trunk")
    loc, y0 = m.localise(np.zeros((2, 3)) + [1.0, 2.0, 3.0], None)
    assert np.allclose(y0, [1, 2, 3, 1, 2, 3])            # one sample at rest: both copies
    r, u = np.random.default_rng(0).normal(size=(4, 6)), np.full((4, 8), 100.0)
    lin = loc.linearise(r, u)
    assert np.allclose(np.einsum("nij,nj->ni", lin.A, r) + np.einsum("nij,nj->ni", lin.B, u)
                       + lin.c, loc.rhs(r, u))
    assert np.allclose(np.einsum("nij,nj->ni", lin.H, r) + lin.g, r[:, 3:])
    # the exact step against many small Euler steps
    y = r.copy()
    for _ in range(1000):
        y = y + 1e-5 * loc.rhs(y, u)
    assert np.allclose(loc.step(r, u, 0.01), y, rtol=1e-3, atol=1e-6)
    assert np.allclose(m.static_inputs(np.ones((2, 3))), np.ones((2, 3)) @ m.G.T)


def test_command_writes_outside_the_package_by_default(tiny_data, tmp_path, monkeypatch):
    shipped = kp.MODELS / "double_pendulum_koopman.npz"
    before = shipped.read_bytes()
    monkeypatch.chdir(tmp_path)
    assert kp.main([str(tiny_data)]) == 0
    assert kp.KoopmanModel.load(tmp_path / "models" / "double_pendulum_koopman.npz").robot == \
        "double_pendulum"
    assert shipped.read_bytes() == before                # the shipped model is untouched
