"""Quasi-static feedforward plus PD feedback on the tip error (a privileged reference)."""
from __future__ import annotations

import numpy as np

from .base import Controller, EpisodeSpec


class QuasiStaticPD(Controller):
    """u = u_s(Gamma) + G(Gamma) (kp e + kd de/dt), clipped to the input box.

    u_s is the simulator's static inverse (the input whose equilibrium tip is the
    target Gamma(t)); G = du_s/dz, by central differences of u_s, maps the workspace
    error e = Gamma - z (observed tip z) to inputs. kp is dimensionless, kd in seconds.
    Privileged: it uses the simulator's statics, which a data-driven method must learn.
    """

    name = "quasi-static-pd"
    privileged = True

    def __init__(self, kp: float = 2.0, kd: float = 0.3, fd_step: float = 1e-4) -> None:
        self.kp, self.kd, self.fd_step = float(kp), float(kd), float(fd_step)

    def reset(self, spec: EpisodeSpec) -> None:
        super().reset(spec)
        if spec.robot is None:
            raise ValueError("QuasiStaticPD needs the simulator (privileged spec)")
        self._e_prev = None

    def _gain(self, z: np.ndarray) -> np.ndarray:
        r, h = self.spec.robot, self.fd_step
        cols = [(r.static_input(z + h * e) - r.static_input(z - h * e)) / (2 * h)
                for e in np.eye(len(z))]
        return np.stack(cols, axis=-1)

    def act(self, obs, info):
        tip, target, _ = self.spec.split(obs)
        e = target - tip
        de = np.zeros_like(e) if self._e_prev is None else (e - self._e_prev) / self.spec.dt
        self._e_prev = e
        u = self.spec.robot.static_input(target) + self._gain(target) @ (self.kp * e + self.kd * de)
        return np.clip(u, self.spec.u_low, self.spec.u_high)
