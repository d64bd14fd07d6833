"""The Robot contract: a simulator with a fixed step, seen through its tip.

Every robot of the suite (the double pendulum, the soft trunk, the soft arms)
subclasses :class:`Robot`. Physics lives here only: a robot knows nothing of tasks,
targets or rewards.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from contextlib import contextmanager

import numpy as np
from scipy.optimize import least_squares


class SimulationDiverged(RuntimeError):
    """Raised by :meth:`Robot.step` when the state becomes non-finite or explodes."""


class Robot(ABC):
    """A simulator with a fixed control step ``dt`` and inputs in physical units.

    Subclasses set the class attributes and implement the abstract methods.

    Attributes:
        name: short identifier, e.g. ``"double_pendulum"``.
        n_u: number of inputs.
        n_w: number of workspace (tip) coordinates.
        u_low, u_high: input bounds, shape ``(n_u,)``, in ``input_units``.
        dt: control step of :meth:`step` [s]; the input is held constant over it.
        units: unit of the workspace coordinates (``"mm"``, ``"m"``, ``"rad"``).
        input_units: unit of the inputs (``"mN"``, ``"N m"``).
        length_scale: the robot's characteristic length in ``units`` (L of the
            normalised ISE: the undeformed arm length, the trunk length, ...).
    """

    name: str = "robot"
    n_u: int
    n_w: int
    u_low: np.ndarray
    u_high: np.ndarray
    dt: float
    units: str
    input_units: str
    length_scale: float

    def __init__(self) -> None:
        self.time = 0.0  # simulated time since reset [s]

    # -- inputs -----------------------------------------------------------------
    def check_input(self, u) -> tuple[np.ndarray, int]:
        """Validate ``u`` and clip it to the input box.

        Returns the clipped input (a new float array) and the number of clipped
        components. Raises ``ValueError`` on a wrong shape or a non-finite value.
        """
        u = np.asarray(u, dtype=float)
        if u.shape != (self.n_u,):
            raise ValueError(
                f"{self.name}: expected an input of shape ({self.n_u},) in "
                f"{self.input_units}, got shape {u.shape}")
        if not np.all(np.isfinite(u)):
            raise ValueError(f"{self.name}: input must be finite, got {u}")
        clipped = np.clip(u, self.u_low, self.u_high)
        return clipped, int(np.count_nonzero(clipped != u))

    # -- the contract -----------------------------------------------------------
    @abstractmethod
    def reset(self) -> None:
        """Return to the rest state (the equilibrium under zero input), time 0."""

    @abstractmethod
    def step(self, u) -> int:
        """Advance by ``dt`` with input ``u`` held constant.

        ``u`` is clipped to the input box; returns the number of clipped components.
        Raises ``ValueError`` for a bad input and :class:`SimulationDiverged` when
        the state stops being finite or physical.
        """

    @abstractmethod
    def tip(self) -> np.ndarray:
        """The workspace coordinates of the tip, shape ``(n_w,)``, in ``units``."""

    @property
    @abstractmethod
    def state(self) -> np.ndarray:
        """A copy of the full state (flat array); assigning it restores the robot."""

    @state.setter
    @abstractmethod
    def state(self, value: np.ndarray) -> None: ...

    @abstractmethod
    def equilibrium(self, u) -> np.ndarray:
        """The static (zero-velocity) state under the constant input ``u``."""

    # -- physical parameters (assm_gym.robots.params, docs/robots.md) ---------------
    def physical_parameters(self) -> dict:
        """name -> :class:`~assm_gym.robots.params.Parameter` (nominal value, unit, valid
        range) of every physical parameter this robot lets be set and drawn; the base
        class has none."""
        return {}

    @property
    def physical(self) -> dict:
        """The current value of every physical parameter (a copy), in their units."""
        return dict(getattr(self, "_physical", {}))

    def set_physical(self, values: dict | None = None, **kw) -> None:
        """Set physical parameters by name (others keep their value) and rebuild what
        depends on them; the state is reset to the new robot's rest state when anything
        changed. Raises ``ValueError`` for an unknown name or a value outside its valid
        range, listing every parameter with its range."""
        from .params import check_physical
        values = check_physical(self.name, self.physical_parameters(), {**(values or {}), **kw})
        changed = {k: v for k, v in values.items() if self._physical.get(k) != v}
        if changed:
            self._apply_physical(changed)
            self.reset()

    def _apply_physical(self, values: dict) -> None:
        """Store the checked ``values`` in ``self._physical`` and rebuild what depends on
        them (subclasses with parameters override it)."""
        if values:
            raise ValueError(f"{self.name} has no physical parameters")

    # -- derived conveniences ---------------------------------------------------
    def observable(self) -> np.ndarray:
        """What an experimenter measures: the tip by default; it starts with the tip.

        The double pendulum overrides it with its full phase space, as in the paper.
        """
        return self.tip()

    # -- keeping and replaying the robot -------------------------------------------
    def snapshot(self):
        """What :meth:`restore` needs to bring the robot back: its state and time. A robot
        that keeps more between steps (a simulator clock, caches) extends both."""
        return self.state, self.time

    def restore(self, snap) -> None:
        """Bring the robot back to a :meth:`snapshot`."""
        self.state, self.time = snap

    @contextmanager
    def preserved(self):
        """``with robot.preserved(): ...``: whatever the block does to the robot (steps,
        state assignments, static solves), its snapshot is restored on leaving, also
        on an exception."""
        snap = self.snapshot()
        try:
            yield self
        finally:
            self.restore(snap)

    def record(self, U) -> np.ndarray:
        """Apply the inputs ``U`` (T, n_u) in turn, each held for one ``dt``, from the
        current state; returns the :meth:`observable` at the start and after every step,
        (T + 1, n_obs) (its first ``n_w`` entries are the tip). Inputs are clipped as by
        :meth:`step`; :class:`SimulationDiverged` propagates."""
        U = np.asarray(U, dtype=float).reshape(-1, self.n_u)
        y0 = self.observable()
        out = np.empty((len(U) + 1, y0.size))
        out[0] = y0
        for k, u in enumerate(U):
            self.step(u)
            out[k + 1] = self.observable()
        return out

    def static_point(self, u) -> tuple[np.ndarray, np.ndarray]:
        """The equilibrium state under constant input ``u`` and its tip (state untouched)."""
        with self.preserved():
            self.state = state = self.equilibrium(u)
            return state, self.tip()

    def static_tip(self, u) -> np.ndarray:
        """The tip of the equilibrium under constant input ``u`` (state untouched)."""
        return self.static_point(u)[1]

    def _static_state(self, u) -> np.ndarray:
        """:meth:`equilibrium` with the robot's own state and time kept."""
        with self.preserved():
            return self.equilibrium(u)

    def _tip_of(self, state) -> np.ndarray:
        """The tip in ``state`` (the robot's own state untouched)."""
        with self.preserved():
            self.state = state
            return self.tip()

    def static_jacobian(self, u, state=None) -> np.ndarray:
        """d static tip / du (n_w, n_u) at input ``u`` whose equilibrium is ``state``
        (solved if None). Generic: forward differences with an absolute step of 1e-3 of
        each input's range (scipy's relative default is below a static solver's
        tolerance near u = 0), stepping inward at the upper bound; an input with no
        static state counts as far away. Robots with an analytic one override it."""
        u = np.asarray(u, float)
        f0 = self.static_tip(u) if state is None else self._tip_of(state)
        h = 1e-3 * (self.u_high - self.u_low)
        J = np.empty((f0.size, self.n_u))
        for i in range(self.n_u):
            du = h[i] if u[i] + h[i] <= self.u_high[i] else -h[i]
            e = u.copy()
            e[i] += du
            try:
                fi = self.static_tip(e)
            except RuntimeError:
                fi = np.full(f0.shape, 1e3 * self.length_scale)
            J[:, i] = (fi - f0) / du
        return J

    def static_input(self, z, u0=None) -> np.ndarray:
        """The input whose equilibrium tip is closest to ``z`` (inverse statics).

        Generic bounded least squares over the static tip with :meth:`static_jacobian`
        (each equilibrium solved once for the residual and the Jacobian); robots with a
        closed form override it. Costly for large simulators. An input with no static
        state (``SimulationDiverged`` or a failed static solve) counts as far away.
        """
        z = np.asarray(z, dtype=float)
        u0 = np.clip(np.zeros(self.n_u) if u0 is None else np.asarray(u0, float),
                     self.u_low, self.u_high)
        last: dict = {}

        def static(u):
            if last.get("u") is None or not np.array_equal(last["u"], u):
                try:
                    last["s"] = self._static_state(u)
                except RuntimeError:
                    last["s"] = None
                last["u"] = u.copy()
            return last["s"]

        def residual(u):
            s = static(u)
            return np.full(z.shape, 1e3 * self.length_scale) if s is None else self._tip_of(s) - z

        def jac(u):
            s = static(u)
            return np.zeros((z.size, self.n_u)) if s is None else self.static_jacobian(u, s)

        return least_squares(residual, u0, jac=jac, bounds=(self.u_low, self.u_high),
                             xtol=1e-10).x

    def skeleton(self) -> list[np.ndarray]:
        """Polylines of the body for rendering, each ``(k, 3)`` in the robot frame.

        Empty when the robot has nothing to draw.
        """
        return []
