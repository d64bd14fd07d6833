"""The Pacman divergence input, statically: the trunk with and without its volume barrier.

    python benchmarks/trunk_inversion.py               # the shipped trunk, ~1 min on 1 core
    python benchmarks/trunk_inversion.py --no-barrier  # the corotational tets alone

Without the volume barrier (docs/robots.md, "Resistance to inversion") the linear
corotational tets have no resistance to inversion, so under two or more cables near the
800 mN bound the elements near the long cables' last notches, just above the tip,
collapse. The input below is the one the aSSM MPC applied on
Trunk-Pacman-v0 (seed 0) at t = 1.87 s, when the simulation diverged (a diagnosis of
that episode; no setting is chosen here). This script scales it by s = 0.5 .. 1.0 and
solves the static state at each (``Trunk.equilibrium``): the smallest det F of the tets
and the tip height, or the inversion. Headline: the largest scale that holds, and the
static tip height there.
"""
from __future__ import annotations

import numpy as np

from assm_gym.robots import SimulationDiverged, make_robot

U_PACMAN = np.array([244.5, 375.0, 692.5, 762.7, 560.0, 374.0, 0.0, 0.0])   # [mN]


def main(argv=None) -> None:
    import argparse
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scales", type=float, nargs="+", default=[0.5, 0.7, 0.8, 0.9, 0.95, 1.0],
                    help="shares of the input to solve (default 0.5 0.7 0.8 0.9 0.95 1)")
    ap.add_argument("--no-barrier", action="store_true",
                    help="the trunk without its volume barrier (the material before it)")
    args = ap.parse_args(argv)
    trunk = make_robot("trunk", **({"barrier": None} if args.no_barrier else {}))
    ok, z_ok = 0.0, float("nan")
    print("scale | max tension [mN] | min det F | static tip [mm]")
    for s in args.scales:
        u = s * U_PACMAN
        try:
            trunk.state = trunk.equilibrium(u)
        except (SimulationDiverged, RuntimeError) as e:
            print(f"{s:.2f} | {u.max():.0f} | inverted | ({e})")
            continue
        tip = trunk.tip()
        print(f"{s:.2f} | {u.max():.0f} | {trunk.min_volume_ratio():.3f} | "
              f"{np.array2string(np.asarray(tip), precision=2)}")
        ok, z_ok = s, float(np.asarray(tip)[2])
    print(f"largest_scale_holding={ok:g}")
    print(f"static_tip_z_there_mm={z_ok:.3g}")


if __name__ == "__main__":
    main()
