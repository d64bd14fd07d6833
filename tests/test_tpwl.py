"""TPWL: exactness on a linear FE system, point selection on a nonlinear one, the model
file, and the shipped trunk set (fast; the trunk set is rebuilt by ``python -m
baselines.tpwl``)."""
from dataclasses import replace

import numpy as np
import pytest

from baselines import tpwl
from controllers.ssm import SSMFileError


class Chain:
    """A small FE system: n masses in a line, springs between them and to the wall,
    optional cubic springs to ground (k3), Rayleigh damping, constant load f0 and inputs
    through B. Its step is the trunk's linearised implicit Euler with the linear
    stiffness as K_step."""

    name, n_w = "chain", 1

    def __init__(self, n=4, k3=0.0, dt=0.01, seed=0):
        rng = np.random.default_rng(seed)
        self.n_q, self.dt, self.k3 = n, dt, k3
        self.M = np.diag(rng.uniform(0.5, 1.5, n))
        k = rng.uniform(50, 150, n)
        self.K = np.diag(k + np.append(k[1:], 0)) - np.diag(k[1:], 1) - np.diag(k[1:], -1)
        self.C = 0.2 * self.M + 0.01 * self.K
        self.Bm = rng.normal(size=(n, 2))
        self.n_u = 2
        self.u_low, self.u_high = np.zeros(2), np.full(2, 40.0)
        self.f0 = -rng.uniform(1, 2, n)
        self.tip_rows = np.array([n - 1])
        self.x_rest = np.linalg.solve(self.K, self.f0) if k3 == 0 else self._static()
        self.z_offset = self.x_rest[self.tip_rows]
        self.reset()

    def _static(self):
        x = np.linalg.solve(self.K, self.f0)
        for _ in range(50):
            x -= np.linalg.solve(self.K + np.diag(3 * self.k3 * x ** 2), -self.force(x, 0 * self.f0[:2]))
        return x

    def force(self, x, u):
        return self.f0 - self.K @ x - self.k3 * x ** 3 + self.Bm @ u

    def reset(self):
        self.x, self.v = self.x_rest.copy(), np.zeros(self.n_q)

    def step(self, u):
        h = self.dt
        S = self.M + h * self.C + h * h * self.K
        dv = np.linalg.solve(S, h * (self.force(self.x, u) - (self.C + h * self.K) @ self.v))
        self.v = self.v + dv
        self.x = self.x + h * self.v

    def positions(self):
        return self.x.copy()

    def velocities(self):
        return self.v.copy()

    def matrices(self, u):
        Kt = self.K + np.diag(3 * self.k3 * self.x ** 2)
        return self.M, self.C, Kt, self.K, self.Bm, self.force(self.x, u)


def test_linear_fe_system_is_reproduced_exactly():
    fe = Chain(n=4)
    m = tpwl.build(fe, n_runs=2, t_run=1.0, u_max=40.0, knot_dt=0.1, n_modes=4, progress=False)
    assert m.n_points == 1 and m.dim == 8          # one linear model is exact everywhere
    rng = np.random.default_rng(5)
    u = tpwl.lhs_inputs(150, fe.dt, 40.0, 0.2, 2, rng)
    fe.reset()
    z_true = [fe.x[-1] - fe.z_offset[0]]
    for uk in u:
        fe.step(uk)
        z_true.append(fe.x[-1] - fe.z_offset[0])
    fe.reset()
    r = m.simulate(m.reduce(fe.positions(), fe.velocities()), u)
    z = m.tip(r)[:, 0]
    assert np.max(np.abs(z - z_true)) < 1e-9 * np.max(np.abs(z_true))
    assert np.max(np.abs(z_true)) > 0.05             # the response is not trivial


def test_nonlinear_fe_system_gets_points_and_small_one_step_errors():
    fe = Chain(n=4, k3=4e4)
    kw = dict(n_runs=3, t_run=1.5, u_max=40.0, knot_dt=0.15, n_modes=4, progress=False)
    m = tpwl.build(fe, **kw)
    assert m.n_points > 3                            # the cubic springs need several
    errs = m.one_step_errors()
    assert errs.max() < m.settings["threshold"]
    assert m.info["one_step_error_max"] == pytest.approx(errs.max())
    # a single linear model (the first point) fails the threshold on the same data
    first = replace(m, r_pts=m.r_pts[:1], u_pts=m.u_pts[:1], A=m.A[:1], B=m.B[:1], c=m.c[:1])
    roll = first.simulate(m.train_r[0, 0].astype(float), m.train_u[0].astype(float))
    floors = np.asarray(m.info["floors"])
    assert tpwl._relative_error(roll, m.train_r[0].astype(float), 4, floors).max() > 0.1
    again = tpwl.build(fe, **kw)                     # same seed, same set
    assert np.array_equal(again.A, m.A) and np.array_equal(again.r_pts, m.r_pts)


def test_refinement_drives_the_one_step_error_below_the_threshold():
    fe = Chain(n=6, k3=4e4)                          # 3 of 6 modes: a truncated basis
    kw = dict(n_runs=3, t_run=1.5, u_max=40.0, knot_dt=0.15, n_modes=3, progress=False)
    rough = tpwl.build(fe, max_refine=0, **kw)
    assert rough.one_step_errors().max() > rough.settings["threshold"]
    m = tpwl.build(fe, **kw)
    errs = m.one_step_errors()
    assert errs.max() < m.settings["threshold"]
    assert m.info["refine_added"] and m.info["refine_unfixable"] == 0
    assert m.n_points == rough.n_points + sum(m.info["refine_added"])
    # a local model's step from its own point is the (projected) FE step, basis truncated
    floors = np.asarray(m.info["floors"])
    R, U = m.train_r[0].astype(float), m.train_u[0].astype(float)
    on = [k for k in range(len(U)) if np.abs(m.r_pts - R[k]).max(axis=1).min() < 1e-5]
    assert len(on) > 3
    e_on = tpwl._relative_error(m.step(R[on], U[on]), R[np.array(on) + 1], 3, floors)
    assert e_on.max() < 1e-3


def test_model_set_round_trips_through_its_file(tmp_path):
    m = tpwl.build(Chain(n=3, k3=2e4), n_runs=2, t_run=0.5, u_max=40.0, knot_dt=0.1,
                   n_modes=2, progress=False)
    h = m.save(tmp_path / "set.npz")
    back = tpwl.TPWLModel.load(tmp_path / "set.npz")
    assert back.hash == h
    for k in ("U", "x_ref", "r_pts", "u_pts", "A", "B", "c", "H", "g", "train_r", "train_u"):
        assert np.array_equal(getattr(back, k), getattr(m, k))
    assert back.settings == m.settings and back.n_points == m.n_points
    raw = bytearray((tmp_path / "set.npz").read_bytes())
    raw[len(raw) // 3] ^= 0xFF
    (tmp_path / "bad.npz").write_bytes(bytes(raw))
    with pytest.raises(SSMFileError):
        tpwl.TPWLModel.load(tmp_path / "bad.npz")


def test_lhs_inputs_cover_the_range_from_rest():
    u = tpwl.lhs_inputs(600, 0.01, 250.0, 0.3, 8, np.random.default_rng(0))
    assert u.shape == (600, 8) and u.min() >= 0 and u.max() <= 250
    assert np.all(u[0] < 15) and np.all(u.max(axis=0) > 150)


def test_shipped_trunk_set():
    m = tpwl.load_tpwl()
    assert m.robot == "trunk" and m.dim == 28 and m.privileged
    s = m.settings
    assert s["n_runs"] == 5 and s["u_max"] == 250.0 and s["threshold"] == 0.1
    assert m.info["pod_energy"] > 0.999
    errs = m.one_step_errors()
    assert np.isfinite(errs).all()
    assert m.info["one_step_error_max"] == pytest.approx(errs.max(), rel=1e-5)
    # the acceptance check: every one-step error on the training runs, with the model's
    # own nearest-point blending, is below the threshold (the refinement passes)
    assert errs.max() < s["threshold"]
    assert np.median(errs) < 0.3 * s["threshold"]
    assert m.info["refine_unfixable"] == 0
    assert m.n_points == m.info["n_points"] > m.info["n_rollout_points"] > 52


def test_tpwl_mpc_runs_the_start_of_a_trunk_track():
    import gymnasium as gym

    import assm_gym  # noqa: F401
    from controllers import EpisodeSpec

    env_id = "assm_gym/Trunk-Figure8-v0"
    ctrl = tpwl.tpwl_mpc(env_id)
    assert ctrl.privileged and ctrl.name == "tpwl"
    env = gym.make(env_id)
    obs, info = env.reset(seed=0)
    with pytest.raises(ValueError, match="privileged"):
        ctrl.reset(EpisodeSpec.from_env(env, privileged=False))
    ctrl.reset(EpisodeSpec.from_env(env, privileged=True))
    errs_xy = []
    for _ in range(60):
        u = ctrl.act(obs, info)
        assert np.all(u >= 0) and np.all(u <= 800)
        obs, _, term, _, info = env.step(u)
        assert not term
        errs_xy.append(np.linalg.norm((info["tip"] - info["target"])[:2]))
    env.close()
    assert ctrl.diagnostics()["solver_failures"] == 0
    # zero input on the same steps: TPWL (the paper preset, not the tuned row: 0.68x
    # here) tracks, in the x-y plane the figure-8 scores
    zero = gym.make(env_id)
    zero.reset(seed=0)
    xy = list(zero.unwrapped.task.scored_axes)
    zero_errs = [np.linalg.norm((i["tip"] - i["target"])[xy]) for i in
                 (zero.step(np.zeros(8))[-1] for _ in range(60))]
    zero.close()
    errs_xy = np.array(errs_xy)
    assert np.mean(errs_xy[30:]) < 0.8 * np.mean(zero_errs[30:]), (np.mean(errs_xy[30:]),
                                                                  np.mean(zero_errs[30:]))
    # the local model's linearisation is its own vector field (nearest point per node)
    loc, r0 = ctrl.model.localise(None, ctrl.spec)
    lin = loc.linearise(np.tile(r0, (2, 1)), np.zeros((2, 8)))
    f = np.einsum("nij,nj->ni", lin.A, np.tile(r0, (2, 1))) + lin.c
    assert np.allclose(f, loc.rhs(np.tile(r0, (2, 1)), np.zeros((2, 8))))
    assert np.allclose(np.einsum("nij,nj->ni", lin.H, np.tile(r0, (2, 1))) + lin.g,
                       env.unwrapped.robot.tip(), atol=2.0)   # POD tip within 2 mm
    with pytest.raises(ValueError, match="trunk"):
        tpwl.tpwl_mpc("assm_gym/ShortArm-Trifolium-v0")


def test_tpwl_mpc_takes_its_own_row(monkeypatch):
    from controllers.mpc import TABLE, ClosedLoop
    key = ("trunk", "obstacles", "tuned")
    row = dict(TABLE[key])
    row["tpwl"] = ClosedLoop(row["tpwl"].recipe, row["tpwl"].interpolation,
                             row["tpwl"].settings.replace(obstacle_margin=0.321))
    monkeypatch.setitem(TABLE, key, row)
    s = tpwl.tpwl_mpc("assm_gym/Trunk-PacmanObstacles-v0", preset="tuned").settings
    assert s.obstacles.obstacle_margin == 0.321 and s.cost.input_cost == "total"


def test_tpwl_runs_on_a_drawn_trunk_and_refuses_another_mesh():
    """Under the mismatch condition the trunk's material is drawn (E, rho, damping): TPWL,
    built on the nominal trunk, plans with its nominal set (model mismatch), while a trunk
    of another FE formulation is still refused."""
    import gymnasium as gym

    import assm_gym  # noqa: F401
    from controllers import EpisodeSpec

    env_id = "assm_gym/Trunk-Figure8-v0"
    env = gym.make(env_id, randomize={"E": 0.2, "rho": 0.1, "damping": 0.3})
    obs, info = env.reset(seed=0)
    assert info["physical"]["E"] != 450.0
    ctrl = tpwl.tpwl_mpc(env_id)
    ctrl.reset(EpisodeSpec.from_env(env, privileged=True))
    for _ in range(3):
        obs, _, term, _, info = env.step(ctrl.act(obs, info))
        assert not term
    env.close()
    m = tpwl.load_tpwl()
    assert tpwl._structure(m.fingerprint.replace("|E450", "|E500")) == tpwl._structure(m.fingerprint)
    assert tpwl._structure(m.fingerprint.replace("|prism|", "|tet|")) != tpwl._structure(m.fingerprint)


def test_tpwl_closed_loop_does_not_hinge_on_rounding():
    """TPWL plans with the interior point (its rows' solver). With OSQP's 1e-3 solutions a
    1e-9 change of r0 moved an input by 1.2 mN at step 229 of this drawn trunk's figure-8
    and the episode's ISE from 1367 to 551 mm^2 s; now they agree to the interior point's
    accuracy (measured 3e-3 mN, not growing over the whole track)."""
    import sys
    from pathlib import Path

    from controllers import run_episode
    from controllers.mpc import closed_loop
    from leaderboard.mismatch import RANGES
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from mpc_rounding import StartScaled       # the rounding benchmark's r0 scaling

    env_id = "assm_gym/Trunk-Figure8-v0"
    assert all(closed_loop("trunk", f, p, "tpwl").settings.qp.solver == "Clarabel"
               for f in ("free", "planar", "obstacles") for p in ("tuned", "paper"))
    runs = []
    for eps in (0.0, 1e-9):
        ctrl = tpwl.tpwl_mpc(env_id)
        if eps:
            ctrl.model = StartScaled(ctrl.model, eps)
        r = run_episode(ctrl, env_id, seed=0,
                        env_kwargs={"randomize": dict(RANGES["trunk"]), "max_episode_steps": 260},
                        options={"robot_seed": (0, 0)})
        runs.append(r.inputs)
    assert len(runs[0]) == 260
    assert np.max(np.abs(runs[1] - runs[0])) < 0.05          # [mN] of an 800 mN range
