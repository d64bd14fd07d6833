"""The paper's illustrative robot: a double pendulum of two uniform rods.

Generalised coordinates q = (theta1, theta2): the absolute angle of each rod from the
downward vertical [rad]. Two uniform rods, nominally of length l1 = l2 = 1 m and mass
m1 = m2 = 1 kg (the paper's), gravity g = 9.8 m/s^2. Inputs u = (tau1, tau2) [N m]:
tau1 acts at the top joint on rod 1, tau2 at the lower joint between the rods. Linear
viscous joint damping c1 at the top joint and c2 = c1 / 2 at the lower one (the paper's
"top rod damped twice as much").

Equations of motion (Lagrange, uniform rods; with m1 = m2 = m, l1 = l2 = l they are
the paper's):

    M(q) q'' + h(q, q') + G(q) = Q(u) + Q_d(q'),
    M = [[(m1 / 3 + m2) l1^2, m2 l1 l2 cos(t1 - t2) / 2],
         [m2 l1 l2 cos(t1 - t2) / 2, m2 l2^2 / 3]],
    h = m2 l1 l2 sin(t1 - t2) / 2 [t2'^2, -t1'^2],
    G = g [(m1 / 2 + m2) l1 sin t1, m2 l2 sin t2 / 2],
    Q = [tau1 - tau2, tau2],   Q_d = -[c1 t1' - c2 (t2' - t1'), c2 (t2' - t1')].

The physical parameters m1, m2, l1, l2 and ``damping`` (c1) are data
(:meth:`DoublePendulum.physical_parameters`, docs/robots.md); the coefficients above are
computed once per parameter set, in an order that gives the nominal pendulum's
arithmetic bit for bit.

Integrated by classical RK4 with ``substeps`` equal substeps per control step
(default 5 x 2 ms per 10 ms step). Workspace: the two rod angles [rad]; the observable
(what the learning pipeline sees) is the full phase space (t1, t2, t1', t2').
"""
from __future__ import annotations

import math

import numpy as np

from .base import Robot, SimulationDiverged
from .params import Parameter, check_physical

# the physical parameters: nominal value, unit, valid range (docs/robots.md)
PARAMETERS = (
    Parameter("m1", 1.0, "kg", 0.1, 10.0, "mass of the upper rod"),
    Parameter("m2", 1.0, "kg", 0.1, 10.0, "mass of the lower rod"),
    Parameter("l1", 1.0, "m", 0.2, 5.0, "length of the upper rod"),
    Parameter("l2", 1.0, "m", 0.2, 5.0, "length of the lower rod"),
    Parameter("damping", 1.0, "N m s/rad", 0.0, 20.0,
              "c1, viscous damping of the top joint (the lower joint has c1 / 2)"),
)


class DoublePendulum(Robot):
    """Torque-controlled double pendulum of two uniform rods (see module docstring).

    Args:
        damping: c1, the top joint's viscous damping [N m s/rad]; the lower joint
            has c1 / 2. Zero gives the conservative system.
        dt: control step [s].
        substeps: RK4 substeps per control step.
        torque_limit: symmetric input bound for both joints [N m].
        physical: physical parameters by name (:data:`PARAMETERS`: m1, m2 [kg], l1, l2
            [m], damping [N m s/rad], overriding ``damping``); unnamed ones nominal.
    """

    name = "double_pendulum"
    n_u = 2
    n_w = 2
    units = "rad"
    input_units = "N m"
    length_scale = 1.0
    m = 1.0   # nominal rod mass [kg] (m1, m2: physical_parameters)
    l = 1.0   # nominal rod length [m] (l1, l2)
    g = 9.8   # gravity [m/s^2]

    def __init__(self, damping: float = 1.0, dt: float = 0.01, substeps: int = 5,
                 torque_limit: float = 10.0, physical: dict | None = None) -> None:
        super().__init__()
        if dt <= 0 or substeps < 1 or torque_limit <= 0:
            raise ValueError("dt > 0, substeps >= 1, torque_limit > 0")
        self._physical = {p.name: p.nominal for p in PARAMETERS}
        # damping= is the physical parameter's other name: the same valid range
        self._physical["damping"] = check_physical("double_pendulum", self.physical_parameters(),
                                                   {"damping": damping})["damping"]
        self._apply_physical({})
        self.set_physical(physical or {})
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.u_low = np.full(2, -float(torque_limit))
        self.u_high = np.full(2, float(torque_limit))
        self._x = [0.0, 0.0, 0.0, 0.0]

    # -- physical parameters -----------------------------------------------------
    def physical_parameters(self) -> dict:
        return {p.name: p for p in PARAMETERS}

    def _apply_physical(self, values: dict) -> None:
        """Set m1, m2, l1, l2, damping and the coefficients of the equations of motion
        (module docstring). Each is written so that with m1 = m2 = 1 kg, l1 = l2 = 1 m
        it is the nominal code's product (e.g. l1^2 (m1 + 3 m2) / 3 is 4.0 / 3.0)."""
        self._physical.update(values)
        p = self._physical
        m1, m2, l1, l2 = p["m1"], p["m2"], p["l1"], p["l2"]
        self.c1 = float(p["damping"])
        self.c2 = 0.5 * float(p["damping"])
        self._a11 = l1 * l1 * (m1 + 3.0 * m2) / 3.0
        self._a12 = m2 * l1 * l2 * 0.5           # times cos(t1 - t2); also the Coriolis factor
        self._a22 = m2 * l2 * l2 / 3.0
        self._g1 = (m1 * 0.5 + m2) * (self.g * l1)     # (m1 / 2 + m2) g l1
        self._g2 = 0.5 * (m2 * self.g * l2)      # m2 g l2 / 2

    # -- dynamics ---------------------------------------------------------------
    def _rhs(self, x, t1q, t2q):
        """d/dt (t1, t2, w1, w2) for generalised forces from torques (t1q, t2q)."""
        th1, th2, w1, w2 = x
        d = th1 - th2
        c, s = math.cos(d), math.sin(d)
        a11, a12, a22 = self._a11, self._a12 * c, self._a22
        rel = w2 - w1
        f1 = t1q - self.c1 * w1 + self.c2 * rel - self._a12 * s * w2 * w2 - self._g1 * math.sin(th1)
        f2 = t2q - self.c2 * rel + self._a12 * s * w1 * w1 - self._g2 * math.sin(th2)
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

        Closed form: sin t2 = 2 tau2 / (m2 g l2), sin t1 = (tau1 - tau2) / ((m1 / 2 + m2) g l1);
        raises ``ValueError`` when the torques exceed what gravity can balance.
        """
        u, _ = self.check_input(u)
        s1, s2 = (u[0] - u[1]) / self._g1, u[1] / self._g2
        if abs(s1) > 1 or abs(s2) > 1:
            raise ValueError(f"no hanging equilibrium for torques {u} N m")
        return np.array([math.asin(s1), math.asin(s2), 0.0, 0.0])

    def static_input(self, z, u0=None) -> np.ndarray:
        """Torques [N m] whose equilibrium has rod angles ``z`` [rad] (closed form)."""
        th1, th2 = np.asarray(z, dtype=float)
        tau2 = self._g2 * math.sin(th2)
        return np.array([self._g1 * math.sin(th1) + tau2, tau2])

    # -- analysis helpers -----------------------------------------------------------
    def energy(self) -> float:
        """Total mechanical energy [J] (zero at the hanging rest state)."""
        th1, th2, w1, w2 = self._x
        kin = (0.5 * self._a11 * w1 ** 2 + 0.5 * self._a22 * w2 ** 2
               + self._a12 * math.cos(th1 - th2) * w1 * w2)
        pot = self._g1 * (1 - math.cos(th1)) + self._g2 * (1 - math.cos(th2))
        return kin + pot

    def linearisation(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Mass [kg m^2], damping [N m s] and stiffness [N m] matrices (M, C, K) at the
        hanging rest state."""
        M = np.array([[self._a11, self._a12], [self._a12, self._a22]])
        C = np.array([[self.c1 + self.c2, -self.c2], [-self.c2, self.c2]])
        K = np.diag([self._g1, self._g2])
        return M, C, K

    def skeleton(self) -> list[np.ndarray]:
        """The two rods as one polyline (x right, z up) [m]."""
        th1, th2 = self._x[:2]
        p1 = np.array([math.sin(th1), 0.0, -math.cos(th1)]) * self._physical["l1"]
        p2 = p1 + np.array([math.sin(th2), 0.0, -math.cos(th2)]) * self._physical["l2"]
        return [np.stack([np.zeros(3), p1, p2])]
