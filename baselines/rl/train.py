"""Train an SB3 agent on a robot's random-target env: ``assm-train ROBOT`` (see ``--help``).

SAC for every robot: the tasks are continuous-control tracking with smooth, nearly
deterministic dynamics and dense rewards, where SAC's off-policy replay is far more
sample-efficient than PPO, and the simulations (0.2-2 ms a step on one core) make
samples, not gradient steps, the scarce resource. PPO stays available (``--algo ppo``).
"""
from __future__ import annotations

import argparse
import copy
import csv
import io
import json
import math
import os
import signal
import time
from pathlib import Path

import numpy as np

from controllers.sb3_policy import FEATURES

from .agents import AGENTS_DIR, atomic_write, layout_of, machine, save_agent, versions
from .envs import ROBOTS, make_training_venv, robot_name

#: Per-robot settings, chosen on the random-target envs only (see the README).
#: ``steps`` are the shipped agents' budgets (README, "Training RL agents").
PRESETS: dict[str, dict] = {
    "double_pendulum": {"steps": 20_000, "reward_scale": 0.1, "eval_every": 10_000},
    "trunk": {"steps": 60_000, "reward_scale": 0.1, "eval_every": 10_000},
    "short_arm": {"steps": 70_000, "reward_scale": 0.1, "eval_every": 5_000},
    # its random tracks last 228 s (11,426 steps): one held-out track per evaluation
    "long_arm": {"steps": 60_000, "reward_scale": 0.1, "eval_every": 10_000, "eval_episodes": 1},
}
#: SAC hyper-parameters shared by every robot (2 x 128 networks: ~1 MB zips).
SAC_DEFAULTS = {"learning_rate": 1e-3, "buffer_size": 200_000, "batch_size": 256,
                "gamma": 0.98, "tau": 0.02, "train_freq": 1, "gradient_steps": 1,
                "learning_starts": 2_000, "ent_coef": "auto",
                "policy_kwargs": {"net_arch": [128, 128]}}
PPO_DEFAULTS = {"learning_rate": 3e-4, "n_steps": 1024, "batch_size": 256, "gamma": 0.98,
                "gae_lambda": 0.95, "n_epochs": 10, "policy_kwargs": {"net_arch": [128, 128]}}
#: How ``assm-train`` runs, by default: where the envs are stepped (``"subproc"``: one worker
#: process per env; ``"dummy"``: in the training process) and torch's thread count.
#: Neither changes what is trained (same envs, data and updates).
RUNTIME_DEFAULTS = {"vec_env": "subproc", "torch_threads": 1}
REWARD_FLOOR = -100.0
EVAL_SEEDS = tuple(10 ** 6 + i for i in range(3))   # held out: training draws tracks from seed, seed + 1


def _tensorboard_dir(run_dir: Path) -> str | None:
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return None
    return str(run_dir / "tensorboard")


def evaluate(controller, env_id: str, seeds=EVAL_SEEDS, env_kwargs: dict | None = None) -> dict:
    """Mean harness scores and env return of ``controller`` on held-out episodes of ``env_id``."""
    import gymnasium as gym

    from controllers import run_episode
    ise, nise, ret = [], [], []
    for s in seeds:
        env = gym.wrappers.RecordEpisodeStatistics(gym.make(f"assm_gym:assm_gym/{env_id}",
                                                               **(env_kwargs or {})))
        r = run_episode(controller, env, seed=s)
        ise.append(r.metrics["ise"])
        nise.append(r.metrics["normalised_ise"])
        ret.append(float(env.return_queue[-1]) if env.return_queue else math.nan)
        env.close()
    return {"ise": float(np.mean(ise)), "normalised_ise": float(np.mean(nise)),
            "return": float(np.mean(ret))}


class Trainer:
    """One training run: its folder holds checkpoints, the evaluation log and best/final agents.

    Args:
        robot: a robot of :data:`ROBOTS` (or an alias / env id).
        run_dir: the run's folder (created).
        seed: seeds the model, the envs (``seed + rank``) and everything random.
        algo: ``"SAC"`` or ``"PPO"``.
        n_envs: envs stepped in parallel worker processes.
        hyper: overrides of the algorithm's defaults.
        reward_scale: of :class:`~baselines.rl.envs.TrainingReward` (default per robot).
        subprocess: step the envs in worker processes (``SubprocVecEnv``).
        eval_seeds: the held-out episodes of every evaluation (harness seeds).
        env_kwargs: keyword arguments of the env (tests use short tracks); none for agents
            to ship.
    """

    def __init__(self, robot: str, run_dir: str | Path, seed: int = 0, algo: str = "SAC",
                 n_envs: int = 2, hyper: dict | None = None, reward_scale: float | None = None,
                 subprocess: bool = True, eval_seeds=EVAL_SEEDS,
                 env_kwargs: dict | None = None) -> None:
        self.robot = robot_name(robot)
        self.env_id = ROBOTS[self.robot][0]
        self.run_dir = Path(run_dir)
        self.seed, self.algo, self.n_envs = int(seed), algo.upper(), int(n_envs)
        if self.algo not in ("SAC", "PPO"):
            raise ValueError(f"algo must be SAC or PPO, got {algo!r}")
        base = SAC_DEFAULTS if self.algo == "SAC" else PPO_DEFAULTS
        self.hyper = copy.deepcopy({**base, **(hyper or {})})   # SB3 edits policy_kwargs
        self.reward_scale = reward_scale or PRESETS[self.robot]["reward_scale"]
        self.subprocess = subprocess
        self.eval_seeds = tuple(int(s) for s in eval_seeds)
        self.env_kwargs = dict(env_kwargs or {})
        self.history: list[dict] = []
        self.wall_s = 0.0
        self.best_ise = math.inf

    # -- building ---------------------------------------------------------------------
    def _venv(self, steps: int = 0):
        # a resumed run seeds its envs from the checkpoint's step count: new tracks, and
        # the same checkpoint resumes the same way (not bit-identical to an unbroken run)
        return make_training_venv(self.env_id, self.n_envs, self.seed + steps, self.reward_scale,
                                  REWARD_FLOOR, self.hyper["gamma"], self.subprocess,
                                  self.env_kwargs)

    @property
    def ckpt(self) -> Path:
        return self.run_dir / "checkpoint"

    def _new(self):
        from stable_baselines3 import PPO, SAC
        from stable_baselines3.common.vec_env import VecNormalize
        venv = VecNormalize(self._venv(), norm_obs=True, norm_reward=False, clip_obs=10.0,
                            gamma=self.hyper["gamma"])
        algo = SAC if self.algo == "SAC" else PPO
        return algo("MlpPolicy", venv, seed=self.seed, device="cpu", verbose=0,
                    tensorboard_log=_tensorboard_dir(self.run_dir), **self.hyper)

    def _resume(self):
        from stable_baselines3 import PPO, SAC
        from stable_baselines3.common.vec_env import VecNormalize
        steps = json.loads((self.ckpt / "state.json").read_text())["steps"]
        venv = VecNormalize.load(str(self.ckpt / "vecnormalize.pkl"), self._venv(steps))
        algo = SAC if self.algo == "SAC" else PPO
        model = algo.load(self.ckpt / "model.zip", env=venv, device="cpu",
                          tensorboard_log=_tensorboard_dir(self.run_dir))
        if (self.ckpt / "replay_buffer.pkl").exists() and hasattr(model, "load_replay_buffer"):
            model.load_replay_buffer(self.ckpt / "replay_buffer.pkl")
        state = json.loads((self.ckpt / "state.json").read_text())
        self.history, self.wall_s = state["history"], state["wall_s"]
        self.best_ise = state["best_ise"]
        return model

    # -- cards ------------------------------------------------------------------------
    def card(self, model, evaluation: dict | None) -> dict:
        rms = model.get_vec_normalize_env()
        obs, act = layout_of(self.env_id)
        return {
            "algorithm": self.algo, "features": FEATURES, "robot": self.robot, "env_id": self.env_id,
            "env_kwargs": self.env_kwargs, "hyper_parameters": self.hyper, "steps": int(model.num_timesteps),
            "wall_s": round(self.wall_s, 1), "n_envs": self.n_envs, "seed": self.seed,
            "machine": machine(), "machine_short": f"{os.cpu_count()}-core CPU",
            "observation": obs, "action": act,
            "obs_normalisation": {"mean": rms.obs_rms.mean.tolist(), "var": rms.obs_rms.var.tolist(),
                                  "count": float(rms.obs_rms.count), "clip_obs": rms.clip_obs,
                                  "epsilon": rms.epsilon},
            "reward": {"train": "scale * max(env reward, floor); diverged: scale * floor / (1 - gamma)",
                       "scale": self.reward_scale, "floor": REWARD_FLOOR},
            "evaluation": {"env_id": self.env_id, "seeds": list(self.eval_seeds), **(evaluation or {})},
            "evaluations": self.history, "versions": versions(),
        }

    # -- the run ----------------------------------------------------------------------
    def run(self, steps: int, resume: bool = False, eval_every: int = 10_000,
            checkpoint_every: int = 20_000, progress: bool = True):
        """Train until ``steps`` environment steps in all; returns the model."""
        import torch
        from stable_baselines3.common.utils import set_random_seed

        from controllers import SB3Policy, ZeroInput
        torch.set_num_threads(1)
        set_random_seed(self.seed)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if resume and not (self.ckpt / "state.json").exists():
            raise FileNotFoundError(f"--resume: no checkpoint in {self.ckpt}")
        model = self._resume() if resume else self._new()
        if not resume:
            self.zero = evaluate(ZeroInput(), self.env_id, self.eval_seeds, self.env_kwargs)
            self.history = []
            self._evaluate(model, SB3Policy, None)    # the untrained policy: the curve's start
        else:
            self.zero = json.loads((self.ckpt / "state.json").read_text())["zero_input"]
        trainer = self

        from stable_baselines3.common.callbacks import BaseCallback
        from tqdm.auto import tqdm

        class Callback(BaseCallback):
            def _on_training_start(self):
                self.bar = tqdm(total=steps, initial=self.num_timesteps, unit="step",
                                desc=f"{trainer.algo} {trainer.env_id}", disable=not progress,
                                mininterval=5.0, smoothing=0.05)
                self.t0 = time.perf_counter()
                self.next_eval = (self.num_timesteps // eval_every + 1) * eval_every
                self.next_ckpt = (self.num_timesteps // checkpoint_every + 1) * checkpoint_every

            def _clock(self):
                now = time.perf_counter()
                trainer.wall_s += now - self.t0
                self.t0 = now

            def _on_step(self):
                self.bar.update(self.model.n_envs)
                if self.num_timesteps >= self.next_eval:
                    self.next_eval += eval_every
                    self._clock()
                    trainer._evaluate(self.model, SB3Policy, self.logger)
                    self.bar.set_postfix(ise=f"{trainer.history[-1]['ise']:.3g}",
                                         zero=f"{trainer.zero['ise']:.3g}")
                    self.t0 = time.perf_counter()   # evaluation time is not training time
                if self.num_timesteps >= self.next_ckpt:
                    self.next_ckpt += checkpoint_every
                    self._clock()
                    trainer.save_checkpoint(self.model)
                    self.t0 = time.perf_counter()
                return True

            def _on_training_end(self):
                self._clock()
                self.bar.close()

        remaining = steps - model.num_timesteps
        try:
            if remaining > 0:
                try:
                    model.learn(total_timesteps=remaining, callback=Callback(),
                                reset_num_timesteps=not resume, tb_log_name=self.algo)
                except KeyboardInterrupt:   # Ctrl-C / SIGTERM: keep what was learnt
                    print(f"interrupted at {model.num_timesteps} steps; saving", flush=True)
            if not self.history or self.history[-1]["steps"] != model.num_timesteps:
                self._evaluate(model, SB3Policy, None)
            self.save_checkpoint(model)
            save_agent(model, self.card(model, self.history[-1]), self.run_dir / "final.zip")
        finally:
            model.get_env().close()
        return model

    def _evaluate(self, model, policy_cls, logger) -> None:
        card = self.card(model, None)
        scores = evaluate(policy_cls(model, card=card), self.env_id, self.eval_seeds, self.env_kwargs)
        row = {"steps": int(model.num_timesteps), "wall_s": round(self.wall_s, 1), **scores,
               "zero_input_ise": self.zero["ise"], "zero_input_return": self.zero["return"]}
        self.history.append(row)
        if logger is not None:
            for k in ("ise", "normalised_ise", "return"):
                logger.record(f"eval/{k}", scores[k])
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=list(row))
        writer.writeheader()
        writer.writerows(self.history)
        atomic_write(self.run_dir / "evaluations.csv", buf.getvalue().encode())
        if scores["ise"] < self.best_ise:   # held-out random tracks, never the fixed ones
            self.best_ise = scores["ise"]
            save_agent(model, self.card(model, row), self.run_dir / "best.zip")

    def save_checkpoint(self, model) -> None:
        """Model, replay buffer, normalisation statistics and the log, each written atomically."""
        self.ckpt.mkdir(parents=True, exist_ok=True)
        for name, save in (("model.zip", model.save),
                           ("vecnormalize.pkl", model.get_vec_normalize_env().save)):
            tmp = self.ckpt / f"{name}.tmp"
            save(str(tmp))
            Path(tmp).replace(self.ckpt / name)
        if hasattr(model, "save_replay_buffer"):
            tmp = self.ckpt / "replay_buffer.pkl.tmp"
            model.save_replay_buffer(tmp)
            tmp.replace(self.ckpt / "replay_buffer.pkl")
        state = {"history": self.history, "wall_s": self.wall_s, "best_ise": self.best_ise,
                 "steps": int(model.num_timesteps), "zero_input": self.zero}
        atomic_write(self.ckpt / "state.json", json.dumps(state, indent=1).encode())


def ship(run_dir: str | Path, robot: str, which: str = "best") -> Path:
    """Copy the run's ``best`` (lowest held-out ISE) or ``final`` agent to ``baselines/agents``."""
    src = Path(run_dir) / f"{which}.zip"
    dst = AGENTS_DIR / f"{robot_name(robot)}.zip"
    card = json.loads(src.with_suffix(".json").read_text())
    final = json.loads((Path(run_dir) / "final.json").read_text())
    card["evaluations"] = final["evaluations"]        # the whole curve, whichever is shipped
    card["trained_steps"], card["trained_wall_s"] = final["steps"], final["wall_s"]
    card["shipped"] = which
    atomic_write(dst, src.read_bytes())
    atomic_write(dst.with_suffix(".json"), (json.dumps(card, indent=1) + "\n").encode())
    return dst


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="assm-train", description=__doc__.splitlines()[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("robot", help=f"one of {sorted(ROBOTS)} (or pendulum, or an env id)")
    p.add_argument("--steps", type=int, default=None,
                   help="total env steps (with --resume: the new total); default per robot")
    p.add_argument("--resume", action="store_true", help="continue the run in --run-dir")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--algo", choices=("sac", "ppo"), default="sac")
    p.add_argument("--n-envs", type=int, default=2, help="parallel envs (worker processes)")
    p.add_argument("--run-dir", default=None, help="default runs/rl/ROBOT")
    p.add_argument("--eval-every", type=int, default=None,
                   help="env steps between evaluations (default per robot)")
    p.add_argument("--checkpoint-every", type=int, default=20_000)
    p.add_argument("--eval-episodes", type=int, default=None,
                   help="held-out tracks per evaluation (default per robot, 3 or 1)")
    p.add_argument("--ship", choices=("best", "final"), default=None,
                   help="copy this agent of the run to baselines/agents/ROBOT.zip (+ .json) "
                        "and its curve to benchmarks/figures")
    a = p.parse_args(argv)
    signal.signal(signal.SIGTERM, signal.default_int_handler)   # `kill` stops like Ctrl-C
    robot = robot_name(a.robot)
    run_dir = Path(a.run_dir or f"runs/rl/{robot}")
    steps = a.steps or PRESETS[robot]["steps"]
    n_eval = a.eval_episodes or PRESETS[robot].get("eval_episodes", len(EVAL_SEEDS))
    trainer = Trainer(robot, run_dir, seed=a.seed, algo=a.algo, n_envs=a.n_envs,
                      eval_seeds=tuple(10 ** 6 + i for i in range(n_eval)))
    trainer.run(steps, resume=a.resume, eval_every=a.eval_every or PRESETS[robot]["eval_every"],
                checkpoint_every=a.checkpoint_every)
    last = trainer.history[-1]
    print(f"steps={last['steps']}\nwall_s={trainer.wall_s:.0f}\neval_ise={last['ise']:.6g}\n"
          f"best_eval_ise={trainer.best_ise:.6g}\nzero_input_ise={trainer.zero['ise']:.6g}")
    if a.ship:
        from .plots import training_curve
        dst = ship(run_dir, robot, a.ship)
        png = training_curve(dst.with_suffix(".json"))
        print(f"shipped={dst}\ncurve={png}")


if __name__ == "__main__":
    main()
