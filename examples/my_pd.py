"""A PD controller of your own on the leaderboard (docs/leaderboard.md):

    assm-leaderboard --quick --entry examples/my_pd.py:MyPD
"""
import numpy as np

from controllers import Controller


class MyPD(Controller):
    """u = kp e + kd de/dt on the tip error e = Gamma(t) - tip, clipped to the input box."""

    name = "my-pd"
    robots = ("double_pendulum",)     # where it runs (None: every robot)
    kp, kd = 100.0, 10.0             # [N m / rad], [N m s / rad]

    def reset(self, spec):
        super().reset(spec)           # keeps spec: dt [s], u_low/u_high, n_w, ...
        self.e_prev = None

    def act(self, obs, info):
        tip, target, preview = self.spec.split(obs)
        e = target - tip
        de = 0 * e if self.e_prev is None else (e - self.e_prev) / self.spec.dt
        self.e_prev = e
        return np.clip(self.kp * e + self.kd * de, self.spec.u_low, self.spec.u_high)
