"""The Robot contract, checked on every robot of the table."""
import numpy as np
import pytest

from assm_gym.robots import ROBOTS, make_robot


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_state_is_a_copy_both_ways(name):
    r = make_robot(name)
    mid = (r.u_low + r.u_high) / 2 + 0.1 * (r.u_high - r.u_low)
    r.step(mid)
    saved = r.state
    kept = saved.copy()
    r.state = saved            # the robot must not keep a view of the caller's array
    for _ in range(3):
        r.step(mid)
    np.testing.assert_array_equal(saved, kept)
    after = r.state
    after += 1.0               # nor hand out a view of its own
    assert not np.array_equal(r.state, after)
    r.state = kept             # and restoring replays bit for bit
    tips = []
    for _ in range(2):
        r.state = kept
        r.step(mid)
        tips.append(r.tip())
    np.testing.assert_array_equal(tips[0], tips[1])
    assert r.tip().shape == (r.n_w,) and r.u_low.shape == r.u_high.shape == (r.n_u,)


@pytest.mark.parametrize("name", ["double_pendulum", "trunk"])
def test_preserved_restores_the_robot_and_record_replays_steps(name):
    r = make_robot(name)
    u = r.u_low + 0.3 * (r.u_high - r.u_low)
    r.step(u)
    before, t = r.state, r.time
    with pytest.raises(RuntimeError):
        with r.preserved():
            r.step(u)
            r.state = r.equilibrium(0.5 * u)
            raise RuntimeError("inside the block")
    np.testing.assert_array_equal(r.state, before)
    assert r.time == t
    U = np.stack([u, r.u_low, u])
    with r.preserved():
        obs = r.record(U)
    manual = [r.observable()]
    for uk in U:
        r.step(uk)
        manual.append(r.observable())
    np.testing.assert_array_equal(obs, np.array(manual))
    assert obs.shape == (4, r.observable().size) and r.time == pytest.approx(t + 3 * r.dt)


def test_quasi_static_pd_uses_the_robots_static_jacobian(monkeypatch):
    """The trunk's analytic static Jacobian is what the reference controller inverts."""
    from assm_gym.robots.trunk import Trunk
    from controllers import QuasiStaticPD, run_episode
    calls = []
    analytic = Trunk.static_jacobian

    def spy(self, u, state=None):
        calls.append(state is not None)
        return analytic(self, u, state)
    monkeypatch.setattr(Trunk, "static_jacobian", spy)
    res = run_episode(QuasiStaticPD(newton_iters=1, robots=None), "assm_gym/Trunk-Figure8-v0",
                      seed=0, env_kwargs={"task_kwargs": {"period": 0.05}})
    assert len(calls) == len(res.inputs) and not res.diverged     # one per control step


def test_a_first_compile_is_announced_once_and_a_cached_kernel_is_not(tmp_path, monkeypatch,
                                                                      capsys):
    """A kernel module never compiled on this install gets the note (a first gym.make of a
    soft robot would otherwise seem to hang); once its kernel is in numba's disk cache, a
    new process (here: a fresh import of the module) gets none."""
    import importlib
    import sys

    from assm_gym.robots import first_compile

    (tmp_path / "kern_mod.py").write_text(
        "import numba\n\n@numba.njit(cache=True)\ndef twice(x):\n    return 2.0 * x\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(first_compile, "_NOTED", set())
    mod = importlib.import_module("kern_mod")
    assert first_compile.has_cached_kernel(mod) is False
    assert first_compile.note_first_compile("toy", mod) is True
    assert "compiling the toy robot's numba kernels" in capsys.readouterr().err
    assert first_compile.note_first_compile("toy", mod) is False        # once per process
    assert mod.twice(1.5) == 3.0                                         # compiles and caches
    del sys.modules["kern_mod"]
    fresh = importlib.import_module("kern_mod")
    assert first_compile.has_cached_kernel(fresh) is True
    assert first_compile.note_first_compile("toy again", fresh) is False
    assert capsys.readouterr().err == ""
    assert first_compile.has_cached_kernel(np) is None                   # no numba kernel
