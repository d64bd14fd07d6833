"""Quasi-static feedforward plus PD feedback on the tip error (a privileged reference)."""
from __future__ import annotations

import numpy as np

from .base import Controller, EpisodeSpec


class QuasiStaticPD(Controller):
    """u = u_s(Gamma) + J^+ (kp e + kd de/dt), clipped to the input box.

    u_s(Gamma) is the static inverse: the input whose equilibrium tip is the target
    Gamma(t). It is tracked by ``newton_iters`` damped Gauss-Newton steps per control
    step on the simulator's ``static_tip(u)``, warm-started from the previous step
    (the target moves slowly). J = d static_tip / du at u_s is the robot's own
    ``static_jacobian`` (analytic for the trunk, forward differences by default);
    J^+ = J^T (J J^T + lam I)^-1 is its damped pseudo-inverse, which picks the smallest
    input change when the robot has more inputs than workspace coordinates; lam, a
    share ``damping`` of trace(J J^T), keeps the nearly unreachable directions (the
    inextensible arms' radial one) from demanding huge inputs.
    e = Gamma - z, z the observed tip; kp is dimensionless, kd in seconds.
    Privileged: it uses the simulator's statics, which a data-driven method must learn.
    ``robots``: the robots it runs on (the harness refuses others); by default not the
    trunk, whose static solve (a Newton FE solve, seconds) twice per control step makes an
    episode take hours; ``robots=None`` runs it anywhere (e.g. a short trunk task).
    """

    name = "quasi-static-pd"
    privileged = True
    ROBOTS = ("double_pendulum", "short_arm", "long_arm")

    def __init__(self, kp: float = 2.0, kd: float = 0.3, newton_iters: int = 2,
                 damping: float = 1e-2, robots: tuple[str, ...] | None = ROBOTS) -> None:
        self.kp, self.kd = float(kp), float(kd)
        self.newton_iters, self.damping = int(newton_iters), float(damping)
        self.robots = None if robots is None else tuple(robots)

    def reset(self, spec: EpisodeSpec) -> None:
        super().reset(spec)
        if spec.robot is None:
            raise ValueError("QuasiStaticPD needs the simulator (privileged spec)")
        self._e_prev = None
        self._u_s = np.clip(np.zeros(spec.n_u), spec.u_low, spec.u_high)

    def _pinv_jacobian(self, u: np.ndarray) -> np.ndarray:
        """Damped pseudo-inverse of d static_tip / du at ``u``."""
        J = self.spec.robot.static_jacobian(u)
        JJt = J @ J.T
        lam = self.damping * max(np.trace(JJt), 1e-300)
        return J.T @ np.linalg.inv(JJt + lam * np.eye(len(JJt)))

    def act(self, obs, info):
        tip, target, _ = self.spec.split(obs)
        r, lo, hi = self.spec.robot, self.spec.u_low, self.spec.u_high
        u_s = self._u_s
        for _ in range(self.newton_iters):
            z_s = r.static_tip(u_s)         # the robot's fastest static solve (the arms' sweep)
            G = self._pinv_jacobian(u_s)
            u_s = np.clip(u_s + G @ (target - z_s), lo, hi)
        self._u_s = u_s
        e = target - tip
        de = np.zeros_like(e) if self._e_prev is None else (e - self._e_prev) / self.spec.dt
        self._e_prev = e
        return np.clip(u_s + G @ (self.kp * e + self.kd * de), lo, hi)
