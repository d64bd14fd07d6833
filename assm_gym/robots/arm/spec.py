"""The arms' physical parameters (SI units): the paper's section 6, plus the calibrated
couple bound (docs/arms.md)."""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ArmSpec", "SHORT_ARM", "LONG_ARM"]


@dataclass(frozen=True)
class ArmSpec:
    """Physical parameters of one arm (SI units), from the paper (section 6)."""

    name: str
    length: float            # undeformed length L [m]
    radius: float            # cross-section radius r [m]
    youngs_modulus: float    # E [Pa]
    dissipation: float       # nu, damping per unit length [kg/(m s)]
    poisson_ratio: float     # [-]; shear modulus G = E / (2 (1 + poisson))
    density: float           # rho [kg/m^3]
    n_points: int            # couple points along the arm
    torque_limit: float      # calibrated bound on each couple component [N m] (docs/arms.md)
    seed_torque_limit: float  # the paper's bound [N m] (15 short, 3 long), kept as an option
    # measured stability limits of the damped PositionVerlet substep [s], by n_elem
    stable_dt: tuple = ()

    @property
    def shear_modulus(self) -> float:
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def area(self) -> float:
        return math.pi * self.radius ** 2

    @property
    def second_moment(self) -> float:
        """I = pi r^4 / 4 [m^4]."""
        return math.pi * self.radius ** 4 / 4.0

    def euler_bernoulli_frequency(self, mode: int = 1) -> float:
        """Cantilever bending frequency f_k = (beta_k L)^2 / (2 pi) sqrt(E I / (rho A L^4)) [Hz]."""
        beta_l = (1.8751040687119611, 4.6940911329741745, 7.8547574382376126)[mode - 1]
        return beta_l ** 2 / (2 * math.pi) * math.sqrt(
            self.youngs_modulus * self.second_moment / (self.density * self.area * self.length ** 4))

    def stability_limit(self, n_elem: int) -> float:
        """The largest stable substep [s]: measured where available, else the fit.

        The fit, 1 / dt^2 = 0.942 (E/rho) / dl^2 + 0.658 G / (rho r^2), matches the four
        measurements (both arms, n_elem 20 and 50) within 6%.
        """
        table = dict(self.stable_dt)
        if n_elem in table:
            return table[n_elem]
        dl = self.length / n_elem
        inv2 = (0.942 * self.youngs_modulus / self.density / dl ** 2
                + 0.658 * self.shear_modulus / (self.density * self.radius ** 2))
        return 1.0 / math.sqrt(inv2)


SHORT_ARM = ArmSpec("short_arm", length=1.0, radius=0.05, youngs_modulus=10e6,
                    dissipation=7.0, poisson_ratio=0.5, density=1000.0, n_points=3,
                    torque_limit=45.0, seed_torque_limit=15.0, stable_dt=((20, 4.9e-4), (50, 1.9e-4)))
LONG_ARM = ArmSpec("long_arm", length=3.0, radius=0.05, youngs_modulus=20e6,
                   dissipation=5.0, poisson_ratio=0.5, density=1000.0, n_points=4,
                   torque_limit=20.0, seed_torque_limit=3.0, stable_dt=((20, 6.1e-4), (50, 3.8e-4)))
