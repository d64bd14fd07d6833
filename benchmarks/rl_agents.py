"""Score the shipped RL agents on every fixed track of their robot, beside zero input.

    python benchmarks/rl_agents.py [ROBOT ...]      # default: every shipped agent

One harness episode (seed 0) per (controller, track), as the leaderboard runs them;
the aSSM MPC's ISE is read from the leaderboard's results
(the committed reference, ``leaderboard/reference/full/leaderboard.csv``, else the quick one) where it has an entry. Prints a Markdown table, writes ``benchmarks/results/rl_agents.csv`` and
ends with one ``name=value`` line per (robot, track). An episode that diverged
(``rl_completed`` < 1) does not count as beating zero input. Evaluation only: no setting of
the agents is chosen from these tracks.
"""
from __future__ import annotations

import argparse
import csv
import io
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from baselines.rl import ROBOTS, make_rl_controller  # noqa: E402
from baselines.rl.agents import agent_path, atomic_write, budget, load_agent  # noqa: E402
from controllers import ZeroInput, run_episode  # noqa: E402


def mpc_ise() -> dict[str, float]:
    """The aSSM MPC's median ISE per env without noise, from the full leaderboard (else the
    quick one)."""
    for path in (ROOT / "leaderboard" / "reference" / "full" / "leaderboard.csv",
                 ROOT / "leaderboard" / "reference" / "quick" / "leaderboard.csv"):
        if path.exists():
            with open(path) as f:
                return {r["env_id"].split("/")[-1]: float(r["ise_median"])
                        for r in csv.DictReader(f)
                        if r["controller"] == "assm-mpc" and r["noise"] == "none"}
    return {}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("robots", nargs="*", help=f"default: every shipped agent of {sorted(ROBOTS)}")
    a = p.parse_args(argv)
    robots = a.robots or [r for r in ROBOTS if agent_path(r).exists()]
    mpc = mpc_ise()
    rows = []
    for robot in robots:
        card = load_agent(agent_path(robot))[1]
        for track in ROBOTS[robot][1]:
            agent = run_episode(make_rl_controller(track), f"assm_gym/{track}", seed=0).metrics
            zero = run_episode(ZeroInput(), f"assm_gym/{track}", seed=0).metrics
            rows.append({"robot": robot, "env": track, "rl_ise": agent["ise"], "zero_ise": zero["ise"],
                         "rl_over_zero": agent["ise"] / zero["ise"],
                         "assm_mpc_ise": mpc.get(track, float("nan")),
                         "rl_over_mpc": agent["ise"] / mpc[track] if track in mpc else float("nan"),
                         "rl_violation_ratio": agent["violation_ratio"],
                         "rl_tube_fraction": agent["tube_fraction"], "rl_diverged": agent["diverged"],
                         "rl_completed": agent["completed"],
                         "rl_solve_ms_median": agent["solve_ms_median"], "budget": budget(card)})
    keys = list(rows[0])
    print("| " + " | ".join(keys) + " |\n|" + "---|" * len(keys))
    for r in rows:
        print("| " + " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in r.values()) + " |")
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys)
    w.writeheader()
    w.writerows(rows)
    atomic_write(ROOT / "benchmarks" / "results" / "rl_agents.csv", buf.getvalue().encode())
    for r in rows:
        print(f"{r['env']}_rl_over_zero={r['rl_over_zero']:.4g}")
    # a diverged episode's ISE covers only the steps before the blow-up: no win
    print(f"beats_zero_everywhere={int(all(r['rl_over_zero'] < 1 and not r['rl_diverged'] for r in rows))}")


if __name__ == "__main__":
    main()
