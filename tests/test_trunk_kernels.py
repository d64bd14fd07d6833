"""The trunk's fast numerical kernels against the general ones (issue 29): the dynamic
element pass on scalars, the envelope Cholesky against LAPACK's banded one."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg.lapack import dpbtrf, dpbtrs

from assm_gym.robots.trunk import Trunk, fem


@pytest.fixture(scope="module")
def moved():
    """The default trunk after 0.3 s under a large, uneven pull (rotated tets, a band
    with every entry in play)."""
    r = Trunk()
    u = np.array([700.0, 0, 300, 0, 0, 500, 0, 200])
    for _ in range(30):
        r.step(u)
    return r


def _pass(r, iters, general, ab):
    q = r.q.copy()
    f, kv = np.zeros_like(r._f), np.zeros_like(r._kv)
    trace, hvec = np.zeros_like(r._trace), np.zeros_like(r._hvec)
    fn = fem._element_pass_general if general else fem.element_pass
    jmin = fn(r.x, r.v, r.tets, r.g, r.vol, r.mu, r._lam_t, q, iters, 1.1e-3, ab, r.kd + 1,
              r.n_fixed, f, kv, False, trace, hvec)
    return jmin, q, f, trace, hvec


def test_step_element_pass_matches_the_general_one(moved):
    r = moved
    out = {}
    for general in (False, True):
        ab = np.zeros((r.kd + 1) * r.n_free)
        out[general] = _pass(r, 2, general, ab) + (ab,)
    fast, ref = out[False], out[True]
    assert fast[0] == pytest.approx(ref[0], rel=1e-13)
    for a, b in zip(fast[1:], ref[1:]):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * np.max(np.abs(b)))


def test_half_angle_series_matches_libm():
    ang = np.concatenate([np.geomspace(1e-14, 0.06, 400), [0.0599999, 0.06, 0.0600001, 0.3]])
    for a in ang:
        c, s = fem._half_angle(a)
        assert c == pytest.approx(np.cos(0.5 * a), rel=3e-16, abs=0)
        assert s == pytest.approx(np.sin(0.5 * a) / a, rel=3e-16, abs=0)


def test_envelope_cholesky_matches_lapack(moved):
    r = moved
    ab = np.zeros((r.kd + 1, r.n_free), order="F")
    _pass(r, 2, False, ab.reshape(-1, order="F"))
    r._prism(r.x, r.v, r.q.copy(), 1.1e-3, ab.reshape(-1, order="F"), False)
    ab[0] += r.m_free * 1.001
    # the structural envelope holds the numerical one, and is narrower than the band
    ext_num = fem.band_envelope(ab)
    assert np.all(r._band_ext >= ext_num) and np.all(r._band_ext - np.arange(r.n_free) <= r.kd)
    assert np.mean(r._band_ext - np.arange(r.n_free)) < 0.85 * r.kd
    rhs = np.random.default_rng(0).standard_normal(r.n_free)
    c, info = dpbtrf(ab.copy(order="F"), lower=1)
    y_ref, _ = dpbtrs(c, rhs.copy(), lower=1)
    assert info == 0
    for ext in (r._band_ext, None):
        y, L = fem.banded_solve(ab.copy(order="F"), rhs.copy(), ext)
        np.testing.assert_allclose(L, c, rtol=0, atol=1e-12 * np.abs(c).max())
        np.testing.assert_allclose(y, y_ref, rtol=0, atol=1e-10 * np.abs(y_ref).max())
    bad = ab.copy(order="F")
    bad[0, 5] = -1.0
    with pytest.raises(np.linalg.LinAlgError):
        fem.banded_solve(bad, rhs.copy(), r._band_ext)
