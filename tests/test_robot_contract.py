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
