"""The paper's illustrative robot: a double pendulum of two uniform rods.

Generalised coordinates q = (theta1, theta2): the absolute angle of each rod from the
downward vertical [rad]. Two uniform rods of length l = 1 m and mass m = 1 kg, gravity
g = 9.8 m/s^2. Inputs u = (tau1, tau2) [N m]: tau1 acts at the top joint on rod 1,
tau2 at the lower joint between the rods. Linear viscous joint damping c1 at the top
joint and c2 = c1 / 2 at the lower one (the paper's "top rod damped twice as much").

Equations of motion (Lagrange, uniform rods):

    M(q) q'' + h(q, q') + G(q) = Q(u) + Q_d(q'),
    M = m l^2 [[4/3, cos(t1 - t2)/2], [cos(t1 - t2)/2, 1/3]],
    h = m l^2 sin(t1 - t2)/2 [t2'^2, -t1'^2],   G = m g l [3/2 sin t1, 1/2 sin t2],
    Q = [tau1 - tau2, tau2],   Q_d = -[c1 t1' - c2 (t2' - t1'), c2 (t2' - t1')].

Integrated by classical RK4 with ``substeps`` equal substeps per control step
(default 5 x 2 ms per 10 ms step). Workspace: the two rod angles [rad]; the observable
(what the learning pipeline sees) is the full phase space (t1, t2, t1', t2').
"""
from __future__ import annotations

import math

import numpy as np

from .base import Robot, SimulationDiverged


class DoublePendulum(Robot):
    """Torque-controlled double pendulum of two uniform rods (see module docstring).

    Args:
        damping: c1, the top joint's viscous damping [N m s/rad]; the lower joint
            has c1 / 2. Zero gives the conservative system.
        dt: control step [s].
        substeps: RK4 substeps per control step.
        torque_limit: symmetric input bound for both joints [N m].
    """

    name = "double_pendulum"
    n_u = 2
    n_w = 2
    units = "rad"
    input_units = "N m"
    length_scale = 1.0
    m = 1.0   # rod mass [kg]
    l = 1.0   # rod length [m]
    g = 9.8   # gravity [m/s^2]

    def __init__(self, damping: float = 1.0, dt: float = 0.01, substeps: int = 5,
                 torque_limit: float = 10.0) -> None:
        super().__init__()
        if damping < 0 or dt <= 0 or substeps < 1 or torque_limit <= 0:
            raise ValueError("damping >= 0, dt > 0, substeps >= 1, torque_limit > 0")
        self.c1 = float(damping)
        self.c2 = 0.5 * float(damping)
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.u_low = np.full(2, -float(torque_limit))
        self.u_high = np.full(2, float(torque_limit))
        self._x = [0.0, 0.0, 0.0, 0.0]

    # -- dynamics ---------------------------------------------------------------
    def _rhs(self, x, t1q, t2q):
        """d/dt (t1, t2, w1, w2) for generalised forces from torques (t1q, t2q)."""
        th1, th2, w1, w2 = x
        ml2 = self.m * self.l * self.l
        mgl = self.m * self.g * self.l
        d = th1 - th2
        c, s = math.cos(d), math.sin(d)
        a11, a12, a22 = ml2 * 4.0 / 3.0, ml2 * 0.5 * c, ml2 / 3.0
        rel = w2 - w1
        f1 = t1q - self.c1 * w1 + self.c2 * rel - ml2 * 0.5 * s * w2 * w2 - 1.5 * mgl * math.sin(th1)
        f2 = t2q - self.c2 * rel + ml2 * 0.5 * s * w1 * w1 - 0.5 * mgl * math.sin(th2)
        det = a11 * a22 - a12 * a12
        return (w1, w2, (a22 * f1 - a12 * f2) / det, (a11 * f2 - a12 * f1) / det)

    def _rk4(self, x, q1, q2, h):
        k1 = self._rhs(x, q1, q2)
        k2 = self._rhs([x[i] + 0.5 * h * k1[i] for i in range(4)], q1, q2)
        k3 = self._rhs([x[i] + 0.5 * h * k2[i] for i in range(4)], q1, q2)
        k4 = self._rhs([x[i] + h * k3[i] for i in range(4)], q1, q2)
        return [x[i] + h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(4)]

    # -- the Robot contract -------------------------------------------------------
    def reset(self) -> None:
        self._x = [0.0, 0.0, 0.0, 0.0]
        self.time = 0.0

    def step(self, u) -> int:
        u, n_clipped = self.check_input(u)
        q1, q2 = float(u[0] - u[1]), float(u[1])
        h = self.dt / self.substeps
        x = self._x
        for _ in range(self.substeps):
            x = self._rk4(x, q1, q2, h)
        if not all(math.isfinite(v) for v in x) or max(abs(x[2]), abs(x[3])) > 1e3:
            raise SimulationDiverged(f"double pendulum diverged at t={self.time:.3f} s: {x}")
        self._x = x
        self.time += self.dt
        return n_clipped

    def tip(self) -> np.ndarray:
        """The rod angles (theta1, theta2) [rad]."""
        return np.array(self._x[:2])

    def observable(self) -> np.ndarray:
        """The full phase space (theta1, theta2, theta1', theta2') [rad, rad/s]."""
        return np.array(self._x)

    @property
    def state(self) -> np.ndarray:
        return np.array(self._x)

    @state.setter
    def state(self, value) -> None:
        value = np.asarray(value, dtype=float)
        if value.shape != (4,) or not np.all(np.isfinite(value)):
            raise ValueError(f"double pendulum state must be 4 finite values, got {value}")
        self._x = [float(v) for v in value]

    def equilibrium(self, u) -> np.ndarray:
        """The hanging (stable) static state under constant torques ``u`` [N m].

        Closed form: sin t2 = 2 tau2 / (m g l), sin t1 = 2 (tau1 - tau2) / (3 m g l);
        raises ``ValueError`` when the torques exceed what gravity can balance.
        """
        u, _ = self.check_input(u)
        mgl = self.m * self.g * self.l
        s1, s2 = (u[0] - u[1]) / (1.5 * mgl), u[1] / (0.5 * mgl)
        if abs(s1) > 1 or abs(s2) > 1:
            raise ValueError(f"no hanging equilibrium for torques {u} N m")
        return np.array([math.asin(s1), math.asin(s2), 0.0, 0.0])

    def static_input(self, z, u0=None) -> np.ndarray:
        """Torques [N m] whose equilibrium has rod angles ``z`` [rad] (closed form)."""
        th1, th2 = np.asarray(z, dtype=float)
        mgl = self.m * self.g * self.l
        tau2 = 0.5 * mgl * math.sin(th2)
        return np.array([1.5 * mgl * math.sin(th1) + tau2, tau2])

    # -- analysis helpers -----------------------------------------------------------
    def energy(self) -> float:
        """Total mechanical energy [J] (zero at the hanging rest state)."""
        th1, th2, w1, w2 = self._x
        ml2, mgl = self.m * self.l ** 2, self.m * self.g * self.l
        kin = ml2 * (2.0 / 3.0 * w1 ** 2 + w2 ** 2 / 6.0 + 0.5 * math.cos(th1 - th2) * w1 * w2)
        pot = mgl * (1.5 * (1 - math.cos(th1)) + 0.5 * (1 - math.cos(th2)))
        return kin + pot

    def linearisation(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Mass, damping and stiffness matrices (M, C, K) at the hanging rest state."""
        ml2, mgl = self.m * self.l ** 2, self.m * self.g * self.l
        M = ml2 * np.array([[4 / 3, 0.5], [0.5, 1 / 3]])
        C = np.array([[self.c1 + self.c2, -self.c2], [-self.c2, self.c2]])
        K = mgl * np.diag([1.5, 0.5])
        return M, C, K

    def skeleton(self) -> list[np.ndarray]:
        """The two rods as one polyline (x right, z up) [m]."""
        th1, th2 = self._x[:2]
        p1 = np.array([math.sin(th1), 0.0, -math.cos(th1)]) * self.l
        p2 = p1 + np.array([math.sin(th2), 0.0, -math.cos(th2)]) * self.l
        return [np.stack([np.zeros(3), p1, p2])]
