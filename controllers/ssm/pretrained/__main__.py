"""Rebuild the shipped pretrained models of one robot: probe (seed 0, the robot's preset
in ``controllers/ssm/probing.py``), then learn every recipe and variant into this folder.

    python -m controllers.ssm.pretrained double_pendulum [--jobs 2] [--data data/]
"""
from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from controllers.cli import workers

from . import HERE, RECIPES


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m controllers.ssm.pretrained",
                                 description="Probe a robot and learn its shipped models.")
    ap.add_argument("robot", choices=sorted(RECIPES))
    ap.add_argument("-j", "--jobs", type=workers, default=2,
                    help="parallel probing episodes (a count, or -1 for every core; default 2)")
    ap.add_argument("--data", default="data", help="folder for the probing data file")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reuse", action="store_true",
                    help="learn from an existing data file instead of probing again")
    ap.add_argument("--out", default=str(HERE), help="model folder (default: the package's)")
    a = ap.parse_args(argv)
    learn_mod = importlib.import_module("controllers.ssm.learning")
    probe_mod = importlib.import_module("controllers.ssm.probing")
    data_file = Path(a.data) / f"{a.robot}_s{a.seed}.npz"
    if not (a.reuse and data_file.is_file()):
        rc = probe_mod.main([a.robot, "-o", str(data_file), "--seed", str(a.seed), "-j",
                             str(a.jobs), "--resume"])
        if rc:
            return rc
    for prefix, learn_kw in RECIPES[a.robot]:
        args = [str(data_file), "-o", a.out, "--name", prefix]
        for k, v in learn_kw.items():
            args += [f"--{k.replace('_', '-')}", str(v)]
        rc = learn_mod.main(args)
        if rc:
            return rc
    return 0


if __name__ == "__main__":
    sys.exit(main())
