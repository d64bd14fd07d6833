"""Fast tests of the SSM learning pipeline (controllers.ssm): the whole file runs in well
under two minutes on two cores."""
from __future__ import annotations

import math
import zipfile

import numpy as np
import pytest

from controllers.ssm import (MIDW, QPR, AdiabaticSSM, FirstOrderSSM, SSMFileError, StaticSSM,
                             ZerothOrderSSM, delay_embed, delay_unembed, fit_static,
                             finite_difference, load_dataset, load_model, monomial_exponents,
                             monomials, monomials_jacobian, probe)
from assm_gym.metrics import nmte
from controllers.ssm.features import current_selector, monomial_index
from controllers.ssm.fileio import atomic_write_npz, read_npz
from controllers.ssm.validate import open_loop_validation, pendulum_adiabatic_test


# -- monomials, delays, differences ----------------------------------------------------------
def test_monomial_order_matches_graded_sklearn_order_and_round_trips():
    E = monomial_exponents(2, 3)
    assert E.tolist() == [[1, 0], [0, 1], [2, 0], [1, 1], [0, 2], [3, 0], [2, 1], [1, 2], [0, 3]]
    for d, n in [(1, 4), (2, 3), (3, 2), (5, 4), (6, 2)]:
        E = monomial_exponents(d, n)
        assert len(E) == math.comb(d + n, d) - 1
        assert np.all(np.diff(E.sum(axis=1)) >= 0)               # graded
        for i, e in enumerate(E):                                 # index <-> exponent
            assert monomial_index(E, e) == i
    E = monomial_exponents(3, 3)
    rng = np.random.default_rng(0)
    r = rng.normal(size=(7, 3))
    assert np.allclose(monomials(r, E), np.prod(r[:, None, :] ** E[None], axis=-1), atol=1e-14)
    J = monomials_jacobian(r, E)
    eps = 1e-6
    Jn = np.stack([(monomials(r + eps * np.eye(3)[j], E) - monomials(r - eps * np.eye(3)[j], E))
                   / (2 * eps) for j in range(3)], axis=-1)
    assert np.allclose(J, Jn, atol=1e-7)


def test_delay_embedding_round_trip_oldest_first():
    rng = np.random.default_rng(1)
    z = rng.normal(size=(50, 3))
    y = delay_embed(z, 4)
    assert y.shape == (47, 12)
    assert np.array_equal(y[5], np.concatenate([z[5], z[6], z[7], z[8]]))   # current last
    assert np.array_equal(delay_unembed(y, 4), z)
    C = current_selector(3, 4, [0, 1, 2])
    assert np.array_equal(y @ C.T, z[3:])
    assert np.array_equal(delay_embed(z, 1), z)
    ys = delay_embed(z, 3, stride=4)                   # tau = 4 samples
    assert ys.shape == (42, 9)
    assert np.array_equal(ys[0], np.concatenate([z[0], z[4], z[8]]))
    assert np.array_equal(delay_unembed(ys, 3, stride=4), z)


def test_finite_difference_is_exact_for_polynomials_of_its_order():
    t = np.arange(40) * 0.1
    x = 0.3 * t ** 8 - t ** 3 + 2
    dx = 2.4 * t ** 7 - 3 * t ** 2
    assert np.allclose(finite_difference(x, 0.1, 8), dx[4:-4], rtol=1e-8, atol=1e-6)
    assert not np.allclose(finite_difference(x, 0.1, 2), dx[1:-1], rtol=1e-8, atol=1e-6)


# -- a synthetic system with a known invariant graph and dynamics ---------------------------------
def _synthetic(n_traj=6, T=800, dt=0.01, seed=0):
    """r' = R phi(r) (cubic), y = W phi(r) in R^4 (graph over the first two coordinates)."""
    E = monomial_exponents(2, 3)
    R = np.zeros((2, 9))
    R[:, :2] = [[-0.3, 2.0], [-2.0, -0.3]]
    R[0, 2], R[1, 3], R[0, 5], R[1, 8] = 0.4, -0.3, -0.5, -0.2
    W = np.zeros((4, 9))
    W[0, 0] = W[1, 1] = 1.0
    W[2, 2], W[2, 4], W[3, 3], W[2, 5], W[3, 7] = 0.5, -0.4, 0.8, 0.3, -0.6
    rng = np.random.default_rng(seed)
    h, sub = dt / 10, 10
    f = lambda r: monomials(r, E) @ R.T  # noqa: E731
    r = rng.uniform(-0.6, 0.6, (n_traj, 2))           # all trajectories in one batch
    rs = [r]
    for _ in range(T - 1):
        for _ in range(sub):
            k1 = f(r); k2 = f(r + h / 2 * k1); k3 = f(r + h / 2 * k2); k4 = f(r + h * k3)
            r = r + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        rs.append(r)
    rs = np.stack(rs, axis=1)
    return [monomials(x, E) @ W.T for x in rs], R, W


def test_learning_recovers_a_known_polynomial_system_exactly():
    trajs, R, W = _synthetic()
    V = np.eye(4)[:, :2]
    ssm = StaticSSM(dim=2, n_w=3, n_r=3, V=V, dt=0.01).fit(trajs[:5])
    assert np.abs(ssm.W_ - W).max() < 1e-8
    assert np.abs(ssm.R_ - R).max() < 1e-6
    assert ssm.score(trajs[5:]) < 1e-4
    # with the SVD chart the coefficients change with the chart, but the linear spectrum
    # is chart-independent and the predictions stay exact
    svd = StaticSSM(dim=2, n_w=3, n_r=3, dt=0.01).fit(trajs[:5])
    lam = np.sort_complex(svd.linear_spectrum())
    assert np.allclose(lam, np.sort_complex(np.linalg.eigvals(R[:, :2])), rtol=2e-3)
    assert svd.score(trajs[5:]) < 0.5
    # a wrong (too low) order is measurably worse: the test can fail
    assert StaticSSM(dim=2, n_w=1, n_r=1, dt=0.01).fit(trajs[:5]).score(trajs[5:]) > 1.0


def _three_mode_decays(n=6, T=600, dt=0.02, seed=3):
    """A linear oscillator of three damped modes observed at one point: mode 1 slow and
    strong, mode 2 slower than mode 3 but weakly excited, mode 3 fast with more variance
    than mode 2. Returns the scalar decays (T, 1) and the true eigenvalues."""
    lam = np.array([-0.1 + 1.0j, -0.3 + 5.0j, -3.0 + 20.0j])
    amp = np.array([1.0, 0.05, 0.5])
    rng = np.random.default_rng(seed)
    t = np.arange(T) * dt
    out = []
    for _ in range(n):
        ph = rng.uniform(0, 2 * np.pi, 3)
        a = amp * rng.uniform(0.5, 1.0, 3)
        out.append(np.sum(a * np.exp(lam * t[:, None]).real * np.cos(ph)
                          - a * np.exp(lam * t[:, None]).imag * np.sin(ph), axis=1)[:, None])
    return out, lam


def test_spectral_tangent_recovers_a_weak_slow_pair_that_the_svd_misses():
    """The tangent space by spectrum (controllers/ssm/tangent.py): in a delay embedding of
    one observed coordinate, the SVD ranks the fast but large third mode above the weak
    second one, so a 4D SVD chart holds modes 1 and 3; the spectral choice holds 1 and 2."""
    decays, lam = _three_mode_decays()
    kw = dict(dim=4, n_w=1, n_r=1, n_copies=8, stride=2, dt=0.02)
    svd = StaticSSM(**kw).fit(decays[:5])
    spec = StaticSSM(**kw, tangent="spectral").fit(decays[:5])
    got_svd = np.sort_complex(svd.linear_spectrum()[svd.linear_spectrum().imag > 0])
    got = np.sort_complex(spec.linear_spectrum()[spec.linear_spectrum().imag > 0])
    want = np.sort_complex(lam[:2])
    assert np.allclose(got, want, rtol=1e-3), got
    assert not np.allclose(got_svd, want, rtol=0.1), got_svd   # the SVD misses mode 2
    assert spec.score(decays[5:]) < 0.5 * svd.score(decays[5:])
    # the chart is orthonormal and d wide; an impossible d is refused with its reason
    assert np.allclose(spec.V_.T @ spec.V_, np.eye(4), atol=1e-10)
    with pytest.raises(ValueError, match="overfill"):
        StaticSSM(**dict(kw, dim=3), tangent="spectral").fit(decays[:5])
    with pytest.raises(ValueError, match="tangent"):
        StaticSSM(dim=2, n_w=1, n_r=1, tangent="pca")


def test_static_gain_control_matrix_is_exact_for_linear_dynamics_in_a_modal_chart():
    """B = -A_r V^T dx_s/du (controllers/ssm/static.py:static_B): for dx/dt = A x + B u
    observed in full, the chart V spanning the slow pair's left eigenvectors and
    A_r = V^T A V, the static-gain matrix is V^T B exactly, whatever the fast mode."""
    from controllers.ssm.static import static_B
    rng = np.random.default_rng(7)
    lam = [-0.2 + 1.5j, -2.0 + 9.0j]
    T = rng.normal(size=(4, 4))
    J = np.zeros((4, 4))
    for k, l in enumerate(lam):
        J[2 * k:2 * k + 2, 2 * k:2 * k + 2] = [[l.real, l.imag], [-l.imag, l.real]]
    A = T @ J @ np.linalg.inv(T)
    B = rng.normal(size=(4, 3))
    w, vl = np.linalg.eig(A.T)                       # left eigenvectors of A
    slow = np.argsort(-w.real)[:2]
    V, _ = np.linalg.qr(np.column_stack([vl[:, slow[0]].real, vl[:, slow[0]].imag]))
    A_r = V.T @ A @ V
    gain = -np.linalg.solve(A, B)                    # d x_s / d u
    np.testing.assert_allclose(static_B(A_r, V, gain, 1), V.T @ B, atol=1e-10)
    # with p copies of a static observable: the same B
    V3 = np.vstack([V] * 3) / np.sqrt(3)
    np.testing.assert_allclose(static_B(A_r, V3, gain, 3), np.sqrt(3) * V.T @ B, atol=1e-10)


def test_static_gains_are_probed_and_fix_the_models_static_response(pendulum_data, tmp_path):
    """assm-probe --gain-step records d obs_s/d u at each static point (the pendulum's
    from its closed-form statics), the file keeps it, and control="static" gives every
    static point's local model the measured static response: -A_i^-1 B_i du = V_i^T dy_s."""
    from assm_gym.robots import make_robot
    data = probe("double_pendulum", seed=0, n_jobs=1, progress=False, grid=2, n_decays=3,
                 t_decay=20.0, t_ctrl=1.0, t_large=20.0, gain_step=0.02)
    data.save(tmp_path / "g.npz")
    data = load_dataset(tmp_path / "g.npz")
    assert "static gains" in data.summary()
    robot = make_robot("double_pendulum")
    for d in data.decays:
        th = d.obs_s[:2]
        eps = 1e-6                                   # d u_s / d theta of the closed form, inverted
        J = np.column_stack([(robot.static_input(th + eps * e) - robot.static_input(th - eps * e))
                             / (2 * eps) for e in np.eye(2)])
        np.testing.assert_allclose(d.static_gain[:2], np.linalg.inv(J), rtol=2e-3, atol=1e-6)
        np.testing.assert_allclose(d.static_gain[2:], 0.0, atol=1e-9)   # at rest: no velocity
    fits = fit_static(data, **SETTINGS, control="static")
    for ssm, B, d in zip(fits.ssms, fits.B, data.decays):
        A = ssm.R_[:, :2]
        np.testing.assert_allclose(-np.linalg.solve(A, B), ssm.V_.T @ d.static_gain, atol=1e-10)
    # data without gains is refused, saying how to probe them
    with pytest.raises(ValueError, match="gain-step"):
        fit_static(load_dataset(pendulum_data), **SETTINGS, control="static")
    with pytest.raises(ValueError, match="control"):
        fit_static(data, **SETTINGS, control="measured")


# -- interpolation ---------------------------------------------------------------------------------
def test_midw_reproduces_nodes_and_is_a_convex_combination():
    rng = np.random.default_rng(2)
    Q = rng.uniform(-1, 1, (25, 2))
    Z = rng.normal(size=(25, 6))
    f = MIDW(k=8, l=2).fit(Q, Z)
    assert np.allclose(f(Q), Z, atol=1e-12)
    q = rng.uniform(-1.2, 1.2, (200, 2))
    a = f.weights(q)
    assert np.all(a >= 0) and np.allclose(a.sum(axis=1), 1.0)
    assert np.all((a > 0).sum(axis=1) <= 8)
    vals = f(q)
    assert np.allclose(vals, a @ Z)
    assert np.all(vals <= Z.max(axis=0) + 1e-12) and np.all(vals >= Z.min(axis=0) - 1e-12)
    # not a constant: queries near different nodes see different values
    assert np.ptp(vals[:, 0]) > 0.5 * np.ptp(Z[:, 0])


def test_qpr_recovers_a_quadratic_field_exactly():
    rng = np.random.default_rng(3)
    Q = rng.uniform(-1, 1, (15, 2))
    A = rng.normal(size=(6, 4))
    field = lambda q: np.stack([np.ones(len(q)), q[:, 0], q[:, 1], q[:, 0] ** 2,  # noqa: E731
                                q[:, 0] * q[:, 1], q[:, 1] ** 2], axis=1) @ A
    f = QPR(degree=2).fit(Q, field(Q))
    q = rng.uniform(-2, 2, (50, 2))
    assert np.allclose(f(q), field(q), atol=1e-9)
    cubic = QPR(degree=2).fit(Q, Q[:, :1] ** 3)
    assert not np.allclose(cubic(q), q[:, :1] ** 3, atol=1e-3)


# -- the pendulum end to end (small data), model files, Jacobians ----------------------------------------
SETTINGS = dict(dim=2, n_w=3, n_r=3, t_trunc=2.0)


@pytest.fixture(scope="module")
def pendulum_data(tmp_path_factory):
    data = probe("double_pendulum", seed=0, n_jobs=1, progress=False, grid=3, n_decays=3,
                 t_decay=20.0, t_ctrl=10.0, t_large=20.0)
    path = tmp_path_factory.mktemp("data") / "pendulum.npz"
    data.save(path)
    return path


@pytest.fixture(scope="module")
def pendulum_models(pendulum_data):
    data = load_dataset(pendulum_data)
    fits = fit_static(data, **SETTINGS)
    return data, fits, {
        "adiabatic": AdiabaticSSM(**SETTINGS, interpolation="qpr").fit(data, fits),
        "first": FirstOrderSSM(**SETTINGS, interpolation="qpr").fit(data, fits),
        "zeroth": ZerothOrderSSM(**SETTINGS).fit(data, fits),
        "adiabatic_midw": AdiabaticSSM(**SETTINGS, interpolation="midw").fit(data, fits)}


def test_probing_is_seeded_and_backend_independent(tmp_path_factory):
    kw = dict(progress=False, grid=2, n_decays=2, t_decay=1.0, t_ctrl=0.5, t_large=0.5)
    a = probe("double_pendulum", seed=4, n_jobs=1, **kw)
    b = probe("double_pendulum", seed=4, n_jobs=2, **kw)
    c = probe("double_pendulum", seed=5, n_jobs=1, **kw)
    assert np.array_equal(np.stack([d.trajectories for d in a.decays]),
                          np.stack([d.trajectories for d in b.decays]))
    assert np.array_equal(a.large.u, b.large.u)
    tmp = tmp_path_factory.mktemp("seeded")
    assert a.save(tmp / "a.npz") == b.save(tmp / "b.npz")     # same data, same hash
    assert a.hash != c.save(tmp / "c.npz")
    assert not np.array_equal(a.decays[1].trajectories, c.decays[1].trajectories)
    assert np.all(np.abs(a.controlled[2].u - a.controlled[2].u_s) <= a.params["delta"] + 1e-12)
    assert np.allclose(a.decays[0].u_s, 0) and a.origin == 0


def test_pendulum_pipeline_reaches_its_nmte_bound(pendulum_models):
    data, fits, models = pendulum_models
    assert len(fits.test_nmte) == 9
    assert np.nanmean(fits.test_nmte) <= 5.0
    lam = fits.ssms[fits.origin].linear_spectrum()   # the slow pair of the pendulum
    from assm_gym.robots import make_robot
    M, C, K = make_robot("double_pendulum").linearisation()   # M q'' + C q' + K q = 0
    n = len(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    exact = np.linalg.eigvals(A)
    slow = exact[np.argsort(-exact.real)][:2]        # the slowest pair, -0.158 +- 2.675i
    assert np.allclose(sorted(lam.imag), sorted(slow.imag), rtol=0.02)
    assert np.allclose(lam.real, slow.real, rtol=0.1)
    res = pendulum_adiabatic_test(models, make_robot("double_pendulum"), deltas=(0.0, 1.2),
                                  eps=0.02)
    for r in res.values():
        e = r["nmte"]
        assert e["adiabatic"] < e["zeroth"] and e["first"] < e["zeroth"]
        assert e["adiabatic"] < 15.0


def test_open_loop_validation_per_start_point(pendulum_models):
    data, _, models = pendulum_models
    run = data.controlled[4]
    res = open_loop_validation(models["adiabatic"], run, horizon=0.05, fraction=0.5, seed=1)
    n_cand = run.u.shape[0] - 5 + 1
    assert len(res.nmte) == round(0.5 * n_cand) and len(set(res.starts)) == len(res.starts)
    assert np.all(np.isfinite(res.nmte)) and res.mean < 10.0 and res.mean_ms > 0


def test_model_files_round_trip_and_reject_wrong_files(pendulum_models, pendulum_data, tmp_path):
    data, _, models = pendulum_models
    y0, U = data.controlled[3].obs[50], data.controlled[3].u[50:80]
    for name, m in models.items():
        path = tmp_path / f"{name}.npz"
        m.save(path)
        back = load_model(path)
        assert type(back) is type(m) and back.data_hash_ == data.hash
        assert np.array_equal(back.simulate(y0, U).z, m.simulate(y0, U).z)
    assert not list(tmp_path.glob("*.tmp"))
    with pytest.raises(SSMFileError, match="zeroth"):
        AdiabaticSSM.load(tmp_path / "zeroth.npz")
    with pytest.raises(SSMFileError, match="assm_dataset"):
        load_model(pendulum_data)
    with pytest.raises(SSMFileError, match="assm_model"):
        load_dataset(tmp_path / "adiabatic.npz")
    raw = (tmp_path / "adiabatic.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(SSMFileError):
        load_model(tmp_path / "cut.npz")
    meta, arrays = read_npz(tmp_path / "adiabatic.npz", "assm_model", (1,))
    arrays["R0"] = arrays["R0"] + 1e-3                      # edited behind the hash's back
    atomic_write_npz(tmp_path / "edit.npz", {k: v for k, v in meta.items() if k != "hash"}, arrays)
    with zipfile.ZipFile(tmp_path / "edit.npz") as zf, zipfile.ZipFile(tmp_path / "bad.npz", "w") as out:
        for item in zf.infolist():
            body = zf.read(item)
            if item.filename == "__hash__.npy":
                body = zipfile.ZipFile(tmp_path / "adiabatic.npz").read("__hash__.npy")
            out.writestr(item, body)
    with pytest.raises(SSMFileError, match="hash"):
        load_model(tmp_path / "bad.npz")
    meta2 = {k: v for k, v in meta.items() if k != "hash"}
    meta2["format_version"] = 99
    atomic_write_npz(tmp_path / "v99.npz", meta2, arrays)
    with pytest.raises(SSMFileError, match="version"):
        load_model(tmp_path / "v99.npz")


@pytest.mark.parametrize("variant, name, cut", [("zeroth", "W0", 1), ("zeroth", "R0", 1),
                                               ("adiabatic", "V0", 0), ("adiabatic", "Z_nodes", 1)])
def test_model_file_arrays_must_fit_the_header(pendulum_models, tmp_path, variant, name, cut):
    """A file whose array lacks a row or column (rewritten with a valid hash) is refused on
    load with SSMFileError naming the array, not at first use deep inside numpy."""
    _, _, models = pendulum_models
    models[variant].save(tmp_path / "ok.npz")
    meta, arrays = read_npz(tmp_path / "ok.npz", "assm_model", (1,))
    arrays[name] = np.delete(arrays[name], -1, axis=cut)
    atomic_write_npz(tmp_path / "short.npz", {k: v for k, v in meta.items() if k != "hash"}, arrays)
    with pytest.raises(SSMFileError, match=name):
        load_model(tmp_path / "short.npz")
    assert load_model(tmp_path / "ok.npz").W0_.shape == models[variant].W0_.shape


def test_get_params_follows_the_constructor_and_rk4_is_fourth_order():
    import inspect

    from controllers.ssm import rk4
    names = [p for p in inspect.signature(AdiabaticSSM.__init__).parameters if p != "self"]
    m = AdiabaticSSM(dim=3, midw_k=5, forcing="interpolated")
    assert list(m.get_params()) == names and m.get_params()["midw_k"] == 5
    assert type(m)(**m.get_params()).get_params() == m.get_params()
    err = [abs(rk4(lambda k, r: -r, np.ones(1), n, 1.0 / n)[-1, 0] - np.exp(-1.0)) for n in (5, 10)]
    assert 12 < err[0] / err[1] < 20                         # halving h: error / 2^4
    r = rk4(lambda k, r: -r + np.array([[0.0], [1.0]]), np.zeros(1), 3, 0.1)   # broadcast batch
    assert r.shape == (2, 4, 1) and np.all(r[0] == 0) and r[1, -1, 0] > 0.25


def test_local_model_jacobians_are_analytic_and_exact(pendulum_models):
    data, _, models = pendulum_models
    y = data.controlled[5].obs[120]
    for m in models.values():
        loc = m.local(y)
        r = loc.reduce(y) + np.array([0.05, -0.03])
        u = data.controlled[5].u[120]
        A, B = loc.jacobians(r)
        H = loc.output_jacobian(r)
        eps = 1e-6
        An = np.stack([(loc.rhs(r + eps * e, u) - loc.rhs(r - eps * e, u)) / (2 * eps)
                       for e in np.eye(2)], axis=1)
        Bn = np.stack([(loc.rhs(r, u + eps * e) - loc.rhs(r, u - eps * e)) / (2 * eps)
                       for e in np.eye(2)], axis=1)
        Hn = np.stack([(loc.output(r + eps * e) - loc.output(r - eps * e)) / (2 * eps)
                       for e in np.eye(2)], axis=1)
        assert np.allclose(A, An, atol=1e-6) and np.allclose(B, Bn, atol=1e-6)
        assert np.allclose(H, Hn, atol=1e-6)
        lin = loc.linearise(r[None], u[None])
        assert np.allclose(lin.A[0] @ r + lin.B[0] @ u + lin.c[0], loc.rhs(r, u))
        assert np.allclose(lin.H[0] @ r + lin.g[0], loc.output(r))
        Ad, Bd, cd = lin.backward_euler(0.01)
        assert np.allclose(Ad[0], np.linalg.inv(np.eye(2) - 0.01 * lin.A[0]))


def test_local_model_is_the_static_point_of_the_observation(pendulum_models):
    data, _, models = pendulum_models
    m = models["adiabatic_midw"]
    for i in [1, 4, 7]:          # at a node, MIDW returns that static SSM exactly
        loc = m.local(data.decays[i].obs_s)
        assert np.allclose(loc.y_s, data.decays[i].obs_s, atol=1e-12)
        assert np.allclose(loc.u_s, data.decays[i].u_s, atol=1e-12)
        assert np.allclose(loc.reduce(data.decays[i].obs_s), 0.0, atol=1e-12)
    z = models["zeroth"].local(data.decays[4].obs_s)
    assert np.allclose(z.u_s, 0.0) and np.allclose(z.R, models["zeroth"].R0_)


def _redundant_linear_model(forcing, interpolation, seed=0):
    """An aSSM model built by hand for the linear system dq/dt = A q + B u with a 2-D
    tip q = r and 4 redundant inputs: static point i holds q_i with one of many inputs,
    B u_i = -A q_i, u_i = B^+ (-A q_i) + a random null-space part."""
    from controllers.ssm.features import monomial_exponents
    rng = np.random.default_rng(seed)
    A = np.array([[-1.0, 2.0], [-3.0, -0.5]])
    B = rng.normal(size=(2, 4))
    null = np.linalg.svd(B)[2][2:]                        # (2, 4) rows span ker B
    Q = rng.uniform(-1, 1, size=(12, 2))
    U = (np.linalg.pinv(B) @ (-A @ Q.T)).T + 3 * rng.normal(size=(12, 2)) @ null
    m = AdiabaticSSM(dim=2, n_w=1, n_r=1, interpolation=interpolation, forcing=forcing)
    m.n_u_, m.n_obs_, m.dt_, m.tip_index_ = 4, 2, 0.01, np.array([0, 1])
    m.exps_w_, m.exps_r_ = monomial_exponents(2, 1), monomial_exponents(2, 1)
    m.V0_, m.W0_, m.R0_, m.B0_ = np.eye(2), np.eye(2), A, B
    m.y_s0_, m.u_s0_ = np.zeros(2), np.zeros(4)
    m.C_ = current_selector(2, 1, m.tip_index_)
    m.q_nodes_ = Q
    m.Z_nodes_ = np.concatenate([np.tile(np.eye(2).ravel(), (12, 1)),    # V
                                 np.tile(np.eye(2).ravel(), (12, 1)),    # W
                                 np.tile(A.ravel(), (12, 1)),            # R
                                 np.tile(B.ravel(), (12, 1)), U, Q], axis=1)
    m._setup()
    return m, A, B


@pytest.mark.parametrize("interpolation", ["midw", "qpr"])
def test_taylor_forcing_is_exact_for_a_redundant_linear_system(interpolation):
    """Between static points the forcing B u_s(q) must hold the observed static state q:
    B u_s(q) = -A q. The Taylor-corrected forcing is exact for a linear system whatever
    the interpolation weights; MIDW of u_s averages unlike (redundant) inputs."""
    q = np.random.default_rng(1).uniform(-0.8, 0.8, size=(20, 2))
    m, A, B = _redundant_linear_model("taylor", interpolation)
    loc = m.local(q)
    np.testing.assert_allclose(np.einsum("kdu,ku->kd", loc.B, loc.u_s), -q @ A.T, atol=1e-9)
    if interpolation == "midw":     # (QPR reproduces this affine field exactly either way)
        m, A, B = _redundant_linear_model("interpolated", interpolation)
        loc = m.local(q)
        bias = np.einsum("kdu,ku->kd", loc.B, loc.u_s) + q @ A.T
        assert np.abs(bias).max() > 0.1
    with pytest.raises(ValueError, match="forcing"):
        AdiabaticSSM(forcing="nope")


def test_nmte_definition():
    y = np.array([[1.0, 0.0], [0.0, 2.0], [0.0, -1.0]])
    assert nmte(y + [0.2, 0.0], y) == pytest.approx(10.0)
    # averaged over trajectories: (10% + 0%) / 2
    assert nmte([y + [0.2, 0.0], 2 * y], [y, 2 * y]) == pytest.approx(5.0)


def test_command_lines_have_help(capsys):
    import importlib
    for mod in (importlib.import_module("controllers.ssm.probing"),
                importlib.import_module("controllers.ssm.learning")):
        with pytest.raises(SystemExit) as e:
            mod.main(["--help"])
        assert e.value.code == 0
    out = capsys.readouterr().out
    assert "assm-probe" in out and "assm-learn" in out


def test_every_shipped_model_loads_and_holds_its_rest_state():
    """The committed pretrained files: each loads, names a known robot, comes from one
    data set per recipe, and its model keeps the rest state under zero input and stays
    finite under a bounded random input for 0.5 s."""
    from assm_gym.robots import ROBOTS
    from controllers.ssm.pretrained import HERE, RECIPES, available
    names = available()
    assert len(names) == 5 * sum(len(r) for r in RECIPES.values())
    rng = np.random.default_rng(0)
    hashes: dict = {}
    for name in names:
        m = load_model(HERE / f"{name}.npz")
        assert m.robot_ in ROBOTS and m.forcing == "taylor"
        hashes.setdefault(name.rsplit("_", 2)[0] if "zeroth" not in name
                          else name.rsplit("_", 1)[0], set()).add(m.data_hash_)
        y0 = m.y_s0_
        n = int(round(0.5 / m.dt_))
        rest = m.simulate(y0, np.tile(m.u_s0_, (n, 1))).z
        # QPR regresses (does not interpolate) the coefficients: a small bias at the origin
        # (largest: the linear-R short arm's aSSM, 1.7 cm in 0.5 s, 2.6% of its 0.68 m reach)
        ys = m.Z_nodes_[:, m._slices["y_s"][0]] if "y_s" in m._slices else y0[None]
        span = max(np.abs(m.C_ @ (ys - y0).T).max(), 1e-12)     # the static tips' reach
        drift = np.abs(rest - rest[0]).max()
        assert drift < (0.03 * span if "qpr" in name else 1e-9 * span), (name, drift, span)
        U = m.u_low_ + (m.u_high_ - m.u_low_) * rng.uniform(0.3, 0.7, size=(n, m.n_u_))
        assert np.all(np.isfinite(m.simulate(y0, U).z)), name
    assert all(len(h) == 1 for h in hashes.values()), hashes


def test_kernels_of_a_frozen_local_model_equal_its_numpy_equations():
    """An unbatched LocalSSM's rhs on rows, RK4 step and linearisation (numba kernels) equal
    the numpy methods (a batch-of-one model takes that path) to 1e-12."""
    from controllers.ssm.local import LocalSSM
    rng = np.random.default_rng(3)
    d, p, n_u, N, h = 4, 15, 6, 5, 0.01
    E_w, E_r = monomial_exponents(d, 2), monomial_exponents(d, 3)
    coef = {"V": rng.normal(size=(p, d)), "W": rng.normal(size=(p, len(E_w))),
            "R": rng.normal(size=(d, len(E_r))), "B": rng.normal(size=(d, n_u)),
            "u_s": rng.normal(size=n_u), "y_s": rng.normal(size=p)}
    rest = {"C": current_selector(3, 5, [0, 1, 2]), "exps_w": E_w, "exps_r": E_r, "dt": h}
    loc = LocalSSM(**coef, **rest)
    ref = LocalSSM(**{k: v[None] for k, v in coef.items()}, **rest)
    assert loc._kernel is not None and ref._kernel is None
    r, u = 0.5 * rng.normal(size=(N, d)), rng.normal(size=(N, n_u))
    close = {"rtol": 1e-12, "atol": 1e-12}
    np.testing.assert_allclose(loc.rhs(r, u), ref.rhs(r, u), **close)
    for k in range(N):
        np.testing.assert_allclose(loc.step(r[k], u[k], h), ref.step(r[k], u[k], h)[0], **close)
    a, b = loc.linearise(r, u), ref.linearise(r, u)
    for name in ("A", "B", "c", "H", "g"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), **close, err_msg=name)
    # the Taylor-corrected static input (kernel) against its numpy expression, a batch of q
    m, _, _ = _redundant_linear_model("taylor", "qpr")
    q = rng.uniform(-0.8, 0.8, size=(6, 2))
    c = m.coefficients(q)
    dr = np.einsum("npd,...np->...nd", m._t_V, c["y_s"][..., None, :] - m._t_y)
    f = np.einsum("...n,...nd->...d", m._t_weights(q),
                  m._t_f - np.einsum("nde,...ne->...nd", m._t_A, dr))
    np.testing.assert_allclose(c["u_s"], np.einsum("kud,kd->ku", np.linalg.pinv(c["B"]), f), **close)


def test_a_spectral_chart_model_round_trips_and_the_cli_refuses_a_bad_tangent(pendulum_data, tmp_path):
    """assm-learn --tangent spectral writes models that keep the setting and predict as
    before; the pendulum's 2D spectral chart holds its slowest pair like the SVD one."""
    from controllers.ssm.learning import main as learn_main
    assert learn_main([str(pendulum_data), "-o", str(tmp_path), "--dim", "2", "--tangent",
                       "spectral", "--variants", "adiabatic", "--interp", "qpr"]) == 0
    m = load_model(tmp_path / "double_pendulum_adiabatic_qpr.npz")
    assert m.tangent == "spectral"
    data = load_dataset(pendulum_data)
    svd = fit_static(data, **SETTINGS).ssms[data.origin].linear_spectrum()
    spec = fit_static(data, **dict(SETTINGS, tangent="spectral")).ssms[data.origin].linear_spectrum()
    assert np.allclose(np.sort_complex(spec), np.sort_complex(svd), rtol=0.05)
    with pytest.raises(SystemExit):
        learn_main([str(pendulum_data), "-o", str(tmp_path), "--tangent", "dmd"])


def test_midw_one_query_is_the_batch_to_the_bit():
    """The MPC's one-query MIDW path (no batch indexing) gives the batch's weights to the
    bit, on nodes, between them and far off, and the model's coefficients use one set of
    weights for the interpolated coefficients and the static forcing without changing them."""
    from controllers.ssm.pretrained import load_pretrained
    rng = np.random.default_rng(0)
    Q, Z = rng.normal(size=(40, 3)), rng.normal(size=(40, 7))
    m = MIDW().fit(Q, Z)
    queries = [Q[5], Q[5] + 1e-14, rng.normal(size=3) * 50.0] + list(rng.normal(size=(300, 3)))
    for q in queries:
        np.testing.assert_array_equal(m.weights(q), m.weights(q[None])[0])
    model = load_pretrained("long_arm_4d", "adiabatic", "midw")
    q = model.q_nodes_[3] + 0.01
    w = model._t_weights(q)
    np.testing.assert_array_equal(w, model._interp.weights(q))
    np.testing.assert_array_equal(model.coefficients(q)["R"],
                                  model._interp(q)[model._slices["R"][0]].reshape(model._slices["R"][1]))
