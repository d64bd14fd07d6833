"""Helpers shared by several test modules (imported as ``helpers``: pytest puts tests/ on
the path)."""
from __future__ import annotations

import numpy as np


def step_jacobian(robot, h: float = 1e-6) -> np.ndarray:
    """The control step's Jacobian at the zero state under zero input (central differences
    of ``robot.step``), for a robot whose state is its phase space (the double pendulum)."""
    n = robot.state.size
    J = np.zeros((n, n))
    for j in range(n):
        cols = []
        for sgn in (1, -1):
            x = np.zeros(n)
            x[j] = sgn * h
            robot.state = x
            robot.step(np.zeros(robot.n_u))
            cols.append(robot.state)
        J[:, j] = (cols[0] - cols[1]) / (2 * h)
    return J
