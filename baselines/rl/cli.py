"""The ``assm-train`` command line: train, continue (a run or a shipped agent) and ship.

``assm-train --help`` lists every option with its default; :mod:`baselines.rl.train`
holds the training itself.
"""
from __future__ import annotations

import argparse
import json
import signal
import time
from pathlib import Path

import numpy as np

from controllers.cli import at_least

from .agents import AGENTS_DIR, agent_path, atomic_write
from .envs import ROBOTS, robot_name
from . import train as _train
from .train import (EVAL_SEEDS, N_ENVS, PRESETS, RUNTIME_DEFAULTS, SAC_DEFAULTS, RunRefused,
                    Trainer, plateau)


def seed_spread(run_dirs: list[Path]) -> dict:
    """The spread over training seeds: per run folder (one seed each, trained the same
    way), its seed, steps, best held-out ISE and plateau verdict, and the median, min and
    max of the best held-out ISE. Refuses runs of other robots, envs or held-out tracks."""
    runs = []
    for d in run_dirs:
        final = json.loads((Path(d) / "final.json").read_text())
        runs.append({"run": str(d), "seed": final["seed"], "robot": final["robot"],
                     "eval_seeds": final["evaluation"]["seeds"], "steps": final["steps"],
                     "best_ise": min(e["ise"] for e in final["evaluations"]),
                     "plateau": plateau(final["evaluations"])["reached"],
                     "stopped_by": final.get("stopped_by"),
                     **({"seed_note": final["seed_note"]} if "seed_note" in final else {})})
    for r in runs[1:]:
        if (r["robot"], r["eval_seeds"]) != (runs[0]["robot"], runs[0]["eval_seeds"]):
            raise ValueError(f"{r['run']}: another robot or other held-out tracks than "
                             f"{runs[0]['run']}")
    if len({r["seed"] for r in runs}) < len(runs):
        raise ValueError("two runs of the same seed: the spread needs distinct seeds")
    best = np.array([r["best_ise"] for r in runs])
    return {"runs": runs, "n_seeds": len(runs), "best_ise_median": float(np.median(best)),
            "best_ise_min": float(best.min()), "best_ise_max": float(best.max()),
            "what": "best held-out ISE of each seed's run, on the same held-out tracks"}


#: where ``--ship`` copies an agent unless ``--ship-into-package`` (untracked: runs/ is ignored)
SHIPPED = Path("runs") / "rl" / "shipped"


def ship(run_dir: str | Path, robot: str, which: str = "best",
         seed_runs: list[Path] | None = None, into: str | Path | None = None) -> Path:
    """Copy the run's ``best`` (lowest held-out ISE) or ``final`` agent with its card to
    ``into/ROBOT.zip`` (default :data:`SHIPPED`, outside the package;
    ``baselines.rl.agents.AGENTS_DIR`` replaces the shipped agent); ``seed_runs`` (other
    seeds' run folders) puts the spread over seeds on its card."""
    src = Path(run_dir) / f"{which}.zip"
    dst = Path(into if into is not None else SHIPPED) / f"{robot_name(robot)}.zip"
    card = json.loads(src.with_suffix(".json").read_text())
    final = json.loads((Path(run_dir) / "final.json").read_text())
    card["evaluations"] = final["evaluations"]        # the whole curve, whichever is shipped
    card["trained_steps"], card["trained_wall_s"] = final["steps"], final["wall_s"]
    card["shipped"] = which
    card["plateau"] = plateau(final["evaluations"])
    card["stopped_by"] = final.get("stopped_by")     # the run's end, not the best's moment
    if seed_runs:
        card["seed_spread"] = seed_spread([Path(run_dir), *map(Path, seed_runs)])
    atomic_write(dst, src.read_bytes())
    atomic_write(dst.with_suffix(".json"), (json.dumps(card, indent=1) + "\n").encode())
    return dst


def _curve(training_curve, dst: Path, folder: Path | None) -> Path:
    """The shipped agent's training curve: beside it (``folder``) or, for the package's own
    agent (``None``), in benchmarks/figures."""
    card = dst.with_suffix(".json")
    if folder is None:
        return training_curve(card)
    return training_curve(card, Path(folder) / f"rl_{dst.stem}_training.png")


def _per_robot(key: str, fallback=None) -> str:
    return ", ".join(f"{r} {PRESETS[r].get(key, fallback):,}" for r in sorted(PRESETS))


def build_parser() -> argparse.ArgumentParser:
    """The ``assm-train`` command line; every option says its default."""
    p = argparse.ArgumentParser(prog="assm-train", description=_train.__doc__.split("\n\n")[0])
    p.add_argument("robot", help=f"one of {', '.join(sorted(ROBOTS))} (or pendulum, or an env id)")
    p.add_argument("--steps", type=at_least(1), default=None,
                   help="total env steps to reach (continuing: the new total, above the "
                        f"steps done); default per robot: {_per_robot('steps')}")
    p.add_argument("--until-plateau", action="store_true",
                   help="stop at the first held-out evaluation where the curve has flattened "
                        "(the last 20%% of the steps improve the best held-out ISE by less "
                        "than 10%%, with 3 evaluations in them); --steps is then the cap "
                        "(default: train to --steps)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --run-dir from its checkpoint (default: a new run)")
    p.add_argument("--from-shipped", action="store_true",
                   help="continue the shipped agent baselines/agents/ROBOT.zip (+ .json) in a "
                        "new run in --run-dir: its policy, optimiser states and normalisation "
                        "statistics; the replay buffer is refilled first (--refill-steps); "
                        "needs --steps (default: a new run)")
    p.add_argument("--refill-steps", type=at_least(0), default=None,
                   help="policy steps without updates that refill the replay buffer of a run "
                        "continued without one (--from-shipped); default: the agent's "
                        f"learning_starts ({SAC_DEFAULTS['learning_starts']:,} for the shipped ones)")
    p.add_argument("--seed", type=int, default=None,
                   help="seeds the model and the training tracks (default: 0 for a new run; "
                        "--resume: the run's own seed, from its checkpoint)")
    p.add_argument("--randomize", default=None, metavar="SPEC",
                   help="train (and evaluate on the held-out tracks) under robots drawn per "
                        "episode: relative half-widths of the physical parameters, e.g. "
                        "E=0.2,damping=0.3 (NAME=LOW:HIGH for a range; names and valid ranges: "
                        "docs/mismatch.md); recorded on the card (default: the nominal robot; "
                        "--resume: the run's own, from its checkpoint)")
    p.add_argument("--algo", choices=("sac", "ppo"), default="sac",
                   help="the algorithm of a new run (default: %(default)s)")
    p.add_argument("--n-envs", type=at_least(1), default=None,
                   help=f"envs stepped in parallel (default: {N_ENVS}; continuing: the "
                        "checkpoint's or the agent's)")
    p.add_argument("--vec-env", choices=("dummy", "subproc"), default=RUNTIME_DEFAULTS["vec_env"],
                   help="step the envs in this process (dummy) or one worker process each "
                        "(subproc); the same training either way (default: %(default)s; "
                        "tied with dummy in benchmarks/rl_throughput.py on a loaded 2-core "
                        "machine)")
    p.add_argument("--torch-threads", type=at_least(1), default=RUNTIME_DEFAULTS["torch_threads"],
                   help="torch's threads for the updates (default: %(default)s; 2 were 6-44 "
                        "times slower in benchmarks/rl_throughput.py on a loaded 2-core machine)")
    p.add_argument("--run-dir", default=None, help="the run's folder (default: runs/rl/ROBOT)")
    p.add_argument("--eval-every", type=at_least(1), default=None,
                   help="env steps between held-out evaluations; default per robot: "
                        f"{_per_robot('eval_every')}")
    p.add_argument("--checkpoint-every", type=at_least(1), default=20_000,
                   help="env steps between checkpoints (default: %(default)s)")
    p.add_argument("--eval-episodes", type=at_least(1), default=None,
                   help="held-out tracks per evaluation; default per robot: "
                        f"{_per_robot('eval_episodes', len(EVAL_SEEDS))}")
    p.add_argument("--ship", choices=("best", "final"), default=None,
                   help=f"copy this agent of the run with its card to {SHIPPED}/ROBOT.zip "
                        "(+ .json, + its training curve .png; outside the package: "
                        "assm-leaderboard --agent takes it); with --resume and no --steps, "
                        "ship the finished run without training (default: ship nothing)")
    p.add_argument("--ship-into-package", action="store_true",
                   help="with --ship: replace the shipped agent baselines/agents/ROBOT.zip "
                        "and its curve in benchmarks/figures instead (changes the "
                        "leaderboard's sac-rl entry; default: off)")
    p.add_argument("--seed-runs", nargs="+", default=None, metavar="RUN_DIR",
                   help="with --ship: run folders of other seeds, trained the same way; the "
                        "card records the spread of the best held-out ISE over all the seeds "
                        "(default: none)")
    return p


def main(argv=None) -> None:
    t_start = time.perf_counter()
    p = build_parser()
    a = p.parse_args(argv)
    signal.signal(signal.SIGTERM, signal.default_int_handler)   # `kill` stops like Ctrl-C
    try:
        robot = robot_name(a.robot)
    except KeyError as exc:
        p.error(exc.args[0])
    if a.ship_into_package and not a.ship:
        p.error("--ship-into-package goes with --ship")
    into, curve_dir = (AGENTS_DIR, None) if a.ship_into_package else (SHIPPED, SHIPPED)
    run_dir = Path(a.run_dir or f"runs/rl/{robot}")
    agent = None
    if a.from_shipped:
        agent = agent_path(robot)
        if a.resume or a.steps is None:
            p.error("--from-shipped starts a new run from the shipped agent: give --steps "
                    "(the new total), without --resume")
        if (run_dir / "checkpoint" / "state.json").exists():
            p.error(f"{run_dir} already holds a run: continue it with --resume, or give "
                    f"another --run-dir")
    if a.seed_runs and not a.ship:
        p.error("--seed-runs goes with --ship")
    if a.ship and a.resume and a.steps is None:      # ship a finished run as it is
        from .plots import training_curve
        dst = ship(run_dir, robot, a.ship, a.seed_runs, into)
        print(f"shipped={dst}\ncurve={_curve(training_curve, dst, curve_dir)}")
        return
    env_kwargs = {}
    if a.randomize:
        import gymnasium as gym
        from assm_gym.robots.params import parse_randomize_text
        try:
            env_kwargs["randomize"] = parse_randomize_text(a.randomize)
            gym.make(f"assm_gym:assm_gym/{ROBOTS[robot][0]}", **env_kwargs).close()   # checked now
        except (ValueError, TypeError) as e:
            p.error(f"--randomize: {e}")
    steps = a.steps or PRESETS[robot]["steps"]
    n_eval = a.eval_episodes or PRESETS[robot].get("eval_episodes", len(EVAL_SEEDS))
    trainer = Trainer(robot, run_dir, seed=a.seed, algo=a.algo, n_envs=a.n_envs,
                      subprocess=a.vec_env == "subproc", torch_threads=a.torch_threads,
                      refill_steps=a.refill_steps, env_kwargs=env_kwargs,
                      eval_seeds=tuple(10 ** 6 + i for i in range(n_eval)))
    try:
        trainer.run(steps, resume=a.resume, eval_every=a.eval_every or PRESETS[robot]["eval_every"],
                    checkpoint_every=a.checkpoint_every, from_agent=agent,
                    until_plateau=a.until_plateau)
    except (RunRefused, FileNotFoundError) as e:
        p.error(str(e))
    last = trainer.history[-1]
    lines = [f"steps={last['steps']}", f"eval_ise={last['ise']:.6g}",
             f"best_eval_ise={trainer.best_ise:.6g}", f"zero_input_ise={trainer.zero['ise']:.6g}",
             f"training_wall_s={trainer.wall_s:.0f}", f"elapsed_s={trainer.elapsed_s:.0f}",
             f"stopped_by={trainer.stopped_by}",
             f"plateau={plateau(trainer.history)['reached']}"]
    if a.ship:
        from .plots import training_curve
        dst = ship(run_dir, robot, a.ship, a.seed_runs, into)
        lines += [f"shipped={dst}", f"curve={_curve(training_curve, dst, curve_dir)}"]
    print("\n".join(lines + [f"wall_s={time.perf_counter() - t_start:.0f}"]))


if __name__ == "__main__":
    main()
