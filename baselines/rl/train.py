"""Train an SB3 agent on a robot's random-target env, or continue a run or a shipped agent.

``assm-train ROBOT`` (options: ``assm-train --help``). SAC for every robot: the tasks
are continuous-control tracking with smooth, nearly deterministic dynamics and dense
rewards, where SAC's off-policy replay is far more sample-efficient than PPO, and the
simulations (0.2-2 ms a step on one core) make samples, not gradient steps, the scarce
resource. PPO stays available (``--algo ppo``).

A run continues from its checkpoint (``--resume``) or from a shipped agent
(``--from-shipped``: the zip holds the policy, its optimiser states and entropy
coefficient and the step count, the card the normalisation statistics). Where the
replay buffer is not there (a shipped agent never has one), the run first refills it
with ``refill_steps`` steps of the policy's own stochastic actions, without updates,
counted in the steps and recorded on the card (``replay_refills``).
"""
from __future__ import annotations

import copy
import csv
import io
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from controllers.sb3_policy import FEATURES

from .agents import atomic_write, layout_of, load_agent, machine, save_agent, versions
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
N_ENVS = 2
#: How ``assm-train`` runs, by default: where the envs are stepped (``"subproc"``: one worker
#: process per env; ``"dummy"``: in the training process) and torch's thread count.
#: Neither changes what is trained (same envs, data and updates). From two runs of
#: ``benchmarks/rl_throughput.py`` on this project's 2-core machine under load (load average
#: 4-8): SAC env steps per wall s, geometric mean of the four robots, subproc 44.6 / 31.7
#: and dummy 36.7 / 35.9 with one torch thread (a tie: 4% for subproc over both runs, and
#: subproc ahead on the trunk in both), 1.2-2.5 with two (README, "Training RL agents").
RUNTIME_DEFAULTS = {"vec_env": "subproc", "torch_threads": 1}
REWARD_FLOOR = -100.0
EVAL_SEEDS = tuple(10 ** 6 + i for i in range(3))   # held out: training draws tracks from seed, seed + 1


def _as_json(x):
    return json.loads(json.dumps(x))


class RunRefused(ValueError):
    """A run that would not do what it was asked (no new steps, no gradient update)."""


def _tensorboard_dir(run_dir: Path) -> str | None:
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return None
    return str(run_dir / "tensorboard")


def _zip_n_envs(model_zip: Path) -> int:
    """The number of envs a saved SB3 model was trained with (read from its zip)."""
    from stable_baselines3.common.save_util import load_from_zip_file
    return int(load_from_zip_file(model_zip, device="cpu")[0]["n_envs"])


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


#: the fewest held-out evaluations in the last share of a curve before it may count as flat
#: (two let a pair of noisy points after a steep fall stop a run: the trunk at 100k steps)
PLATEAU_MIN_EVALS = 3


def plateau(evaluations: list[dict], share: float = 0.2, tol: float = 0.1,
            min_evals: int = PLATEAU_MIN_EVALS) -> dict:
    """Whether a held-out curve has flattened: the best held-out ISE of the last ``share``
    of the steps improves on the best before them by less than ``tol`` (relative), with at
    least ``min_evals`` evaluations in that last share (one noisy point is no plateau).
    Returns {"reached", "improvement", "rule"}."""
    last = evaluations[-1]["steps"]
    cut = (1.0 - share) * last
    before = [e["ise"] for e in evaluations if e["steps"] <= cut]
    n_last = sum(e["steps"] > cut for e in evaluations)
    best_before = min(before) if before else float("inf")
    best_all = min(e["ise"] for e in evaluations)
    improvement = 1.0 - best_all / best_before if np.isfinite(best_before) else 1.0
    return {"reached": bool(improvement < tol and n_last >= min_evals),
            "improvement": round(float(improvement), 4), "evaluations_in_last_share": n_last,
            "rule": f"the last {share:.0%} of the steps improve the best held-out ISE by less "
                    f"than {tol:.0%} (at least {min_evals} evaluations in them)"}


class Trainer:
    """One training run: its folder holds checkpoints, the evaluation log and best/final agents.

    Args:
        robot: a robot of :data:`ROBOTS` (or an alias / env id).
        run_dir: the run's folder (created).
        seed: seeds the model, the envs (``seed + steps done + rank``) and everything random;
            ``None``: 0 for a new run, the checkpoint's for a resumed one (a resumed run
            refuses another seed).
        algo: ``"SAC"`` or ``"PPO"``.
        n_envs: envs stepped in parallel; ``None``: :data:`N_ENVS` for a new run, the
            checkpoint's or the agent's when continuing one.
        hyper: overrides of the algorithm's defaults, for a new run (a continued run keeps
            its own, from its checkpoint or card).
        reward_scale: of :class:`~baselines.rl.envs.TrainingReward` (``None``: the robot's
            :data:`PRESETS` value, 0.1 for all four).
        subprocess: step the envs in worker processes (``SubprocVecEnv``) rather than in
            this one; ``None``: :data:`RUNTIME_DEFAULTS`.
        eval_seeds: the held-out episodes of every evaluation (harness seeds).
        env_kwargs: keyword arguments of the env (tests use short tracks); none for agents
            to ship but ``randomize`` (the robot's physical parameters drawn per episode,
            :mod:`assm_gym.robots.params`; ``assm-train --randomize``), which the training
            and the held-out evaluations both use and the card records.
        torch_threads: ``torch.set_num_threads`` for the run; ``None``: :data:`RUNTIME_DEFAULTS`.
        refill_steps: env steps of the policy, without updates, that refill the replay
            buffer of a run continued without one; ``None``: its ``learning_starts``.
    """

    def __init__(self, robot: str, run_dir: str | Path, seed: int | None = None, algo: str = "SAC",
                 n_envs: int | None = None, hyper: dict | None = None,
                 reward_scale: float | None = None, subprocess: bool | None = None,
                 eval_seeds=EVAL_SEEDS, env_kwargs: dict | None = None,
                 torch_threads: int | None = None, refill_steps: int | None = None) -> None:
        self.robot = robot_name(robot)
        self.env_id = ROBOTS[self.robot][0]
        self.run_dir = Path(run_dir)
        self._seed_asked = seed
        self.seed, self.algo = int(0 if seed is None else seed), algo.upper()
        if self.algo not in ("SAC", "PPO"):
            raise ValueError(f"algo must be SAC or PPO, got {algo!r}")
        self._n_envs_asked = n_envs
        self.n_envs = int(n_envs or N_ENVS)
        base = SAC_DEFAULTS if self.algo == "SAC" else PPO_DEFAULTS
        self.hyper = copy.deepcopy({**base, **(hyper or {})})   # SB3 edits policy_kwargs
        self.reward_scale = reward_scale or PRESETS[self.robot]["reward_scale"]
        self.subprocess = (RUNTIME_DEFAULTS["vec_env"] == "subproc" if subprocess is None
                           else bool(subprocess))
        self.torch_threads = int(torch_threads or RUNTIME_DEFAULTS["torch_threads"])
        self.refill_steps = refill_steps
        self.eval_seeds = tuple(int(s) for s in eval_seeds)
        self.env_kwargs = dict(env_kwargs or {})
        self.history: list[dict] = []
        self.wall_s = 0.0        # training time [s]: env steps and updates, all sittings
        self.elapsed_s = 0.0     # real time [s] of this folder's sittings, evaluations included
        self.best_ise = math.inf
        self.refills: list[dict] = []
        self.continued_from: dict | None = None
        self._sitting: tuple[float, float] | None = None   # (perf_counter at start, elapsed_s then)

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

    def _plan(self, resume: bool, agent: Path | None) -> tuple[int, int]:
        """(steps done, refill steps) of the run to come, from its files; sets hyper, n_envs."""
        if resume:
            if not (self.ckpt / "state.json").exists():
                raise FileNotFoundError(f"--resume: no checkpoint in {self.ckpt}")
            state = json.loads((self.ckpt / "state.json").read_text())
            start, buffered = state["steps"], (self.ckpt / "replay_buffer.pkl").exists()
            self.hyper = state.get("hyper", self.hyper)     # older checkpoints: the defaults
            if "seed" in state:       # a resumed run keeps its seed (older checkpoints: asked)
                if self._seed_asked not in (None, state["seed"]):
                    raise RunRefused(f"the checkpoint's run has seed {state['seed']}, not "
                                     f"{self._seed_asked}: resume it without --seed")
                self.seed = int(state["seed"])
            # a resumed run keeps its drawn robots (as its seed): the checkpoint's
            # randomize where none is asked, another one refused (compared as JSON: a
            # range is a tuple asked and a list in the checkpoint)
            drawn = state.get("randomize")
            if "randomize" not in self.env_kwargs and drawn is not None:
                self.env_kwargs["randomize"] = drawn
            elif _as_json(drawn) != _as_json(self.env_kwargs.get("randomize")):
                raise RunRefused(f"the checkpoint's run drew its robots with randomize="
                                 f"{drawn}, not {self.env_kwargs.get('randomize')}: resume "
                                 "it without --randomize (it keeps its own) or with the same")
            n_envs = state.get("n_envs") or _zip_n_envs(self.ckpt / "model.zip")
            if buffered and self._n_envs_asked not in (None, n_envs):
                raise RunRefused(f"the checkpoint's replay buffer holds {n_envs} envs, "
                                 f"not {self._n_envs_asked}")
            self.n_envs = n_envs
        elif agent is not None:
            card = json.loads(agent.with_suffix(".json").read_text())
            if card["robot"] != self.robot or card["algorithm"] != self.algo:
                raise RunRefused(f"{agent} is a {card['algorithm']} agent of {card['robot']}, "
                                 f"not a {self.algo} agent of {self.robot}")
            start, buffered = card["steps"], False
            self.hyper = copy.deepcopy(card["hyper_parameters"])
            self.n_envs = int(self._n_envs_asked or card["n_envs"])
        else:
            start, buffered = 0, True
        if self.algo != "SAC" or buffered:
            return start, 0
        refill = self.hyper["learning_starts"] if self.refill_steps is None else self.refill_steps
        return start, int(refill)

    def _check(self, steps: int, start: int, refill: int) -> None:
        """Refuse a run that would add no step or no gradient update (:class:`RunRefused`)."""
        if steps <= start:
            raise RunRefused(f"--steps {steps}: the run already has {start} steps; --steps is "
                             f"the total to reach")
        if self.algo != "SAC":
            return
        first = max(self.hyper["learning_starts"], start + refill)
        if steps <= first:
            why = (f"{refill} policy steps refill the replay buffer, which a continued run "
                   f"does not have" if start + refill >= self.hyper["learning_starts"] else
                   f"learning_starts = {self.hyper['learning_starts']} steps of random actions "
                   f"fill the replay buffer first")
            raise RunRefused(f"--steps {steps}: SAC's first gradient update comes after step "
                             f"{first} ({why}), so this run would not learn: give --steps "
                             f"above {first}")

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
        state = json.loads((self.ckpt / "state.json").read_text())
        venv = VecNormalize.load(str(self.ckpt / "vecnormalize.pkl"), self._venv(state["steps"]))
        algo = SAC if self.algo == "SAC" else PPO
        model = algo.load(self.ckpt / "model.zip", env=venv, device="cpu",
                          tensorboard_log=_tensorboard_dir(self.run_dir))
        if (self.ckpt / "replay_buffer.pkl").exists() and hasattr(model, "load_replay_buffer"):
            model.load_replay_buffer(self.ckpt / "replay_buffer.pkl")
        self.history, self.wall_s = state["history"], state["wall_s"]
        self.best_ise, self.zero = state["best_ise"], state["zero_input"]
        self.elapsed_s = state.get("elapsed_s", self.wall_s)   # older checkpoints: training time
        self.refills = state.get("replay_refills", [])
        self.continued_from = state.get("continued_from")
        return model

    def _from_agent(self, path: Path):
        """The agent at ``path`` ready to train on (:meth:`load_for_training`), with the card's
        curve up to it where this run measures as its card did; returns (model, card, same)."""
        from controllers import ZeroInput
        model, card = self.load_for_training(path)
        self.wall_s = float(card["wall_s"])
        self.continued_from = {"agent": path.name, "weights_sha256": card["weights_sha256"],
                               "steps": card["steps"], "wall_s": card["wall_s"]}
        same = (card.get("env_kwargs", {}) == self.env_kwargs
                and list(card["evaluation"]["seeds"]) == list(self.eval_seeds))
        self.history = [r for r in card["evaluations"] if r["steps"] < card["steps"]] if same else []
        if self.history:
            self.zero = {"ise": self.history[0]["zero_input_ise"],
                         "return": self.history[0]["zero_input_return"]}
        else:
            self.zero = evaluate(ZeroInput(), self.env_id, self.eval_seeds, self.env_kwargs)
        return model, card, same

    def load_for_training(self, path: str | Path):
        """(model, card) of the agent at ``path`` (zip + card) on this run's training envs:
        its weights, optimiser states, entropy coefficient and step count (the zip) and its
        observation normalisation statistics (the card), with an empty replay buffer."""
        from stable_baselines3.common.vec_env import VecNormalize
        path = Path(path)
        card = json.loads(path.with_suffix(".json").read_text())
        norm = card["obs_normalisation"]
        venv = VecNormalize(self._venv(card["steps"]), norm_obs=True, norm_reward=False,
                            clip_obs=norm["clip_obs"], gamma=card["hyper_parameters"]["gamma"],
                            epsilon=norm["epsilon"])
        venv.obs_rms.mean = np.asarray(norm["mean"], dtype=np.float64)
        venv.obs_rms.var = np.asarray(norm["var"], dtype=np.float64)
        venv.obs_rms.count = float(norm["count"])
        model, card = load_agent(path, env=venv)
        model.tensorboard_log = _tensorboard_dir(self.run_dir)
        return model, card

    # -- cards ------------------------------------------------------------------------
    def _tick(self) -> None:
        """Bring :attr:`elapsed_s` up to now (during :meth:`run`)."""
        if self._sitting is not None:
            t0, elapsed0 = self._sitting
            self.elapsed_s = elapsed0 + time.perf_counter() - t0

    def card(self, model, evaluation: dict | None) -> dict:
        self._tick()
        rms = model.get_vec_normalize_env()
        obs, act = layout_of(self.env_id)
        return {
            "algorithm": self.algo, "features": FEATURES, "robot": self.robot, "env_id": self.env_id,
            "env_kwargs": self.env_kwargs, "hyper_parameters": self.hyper, "steps": int(model.num_timesteps),
            "randomize": self.env_kwargs.get("randomize"),   # drawn robots (None: the nominal one)
            "wall_s": round(self.wall_s, 1), "elapsed_s": round(self.elapsed_s, 1),
            "n_envs": self.n_envs, "seed": self.seed,
            "vec_env": "subproc" if self.subprocess else "dummy", "torch_threads": self.torch_threads,
            "machine": machine(), "machine_short": f"{os.cpu_count()}-core CPU",
            "observation": obs, "action": act,
            "obs_normalisation": {"mean": rms.obs_rms.mean.tolist(), "var": rms.obs_rms.var.tolist(),
                                  "count": float(rms.obs_rms.count), "clip_obs": rms.clip_obs,
                                  "epsilon": rms.epsilon},
            "reward": {"train": "scale * max(env reward, floor); diverged: scale * floor / (1 - gamma)",
                       "scale": self.reward_scale, "floor": REWARD_FLOOR},
            "evaluation": {"env_id": self.env_id, "seeds": list(self.eval_seeds), **(evaluation or {})},
            "evaluations": self.history, "replay_refills": self.refills,
            "continued_from": self.continued_from, "stopped_by": self.stopped_by,
            "versions": versions(),
        }

    # -- the run ----------------------------------------------------------------------
    def run(self, steps: int, resume: bool = False, eval_every: int = 10_000,
            checkpoint_every: int = 20_000, progress: bool = True,
            from_agent: str | Path | None = None, until_plateau: bool = False):
        """Train until ``steps`` environment steps in all; returns the model.

        ``resume`` continues the run's checkpoint, ``from_agent`` an agent (zip + card, e.g.
        a shipped one) in a new run folder. ``until_plateau`` stops earlier, after the first
        held-out evaluation at which the curve has flattened (:func:`plateau`, with at least
        :data:`PLATEAU_MIN_EVALS` evaluations in its last share): ``steps`` is then the cap.
        Sets :attr:`stopped_by` to ``"plateau"``, ``"steps"`` or ``"interrupt"``. Raises
        :class:`RunRefused` (before any work) if no step or no gradient update would be done.
        """
        import torch
        from stable_baselines3.common.utils import set_random_seed

        from controllers import SB3Policy, ZeroInput
        t_start = time.perf_counter()
        if resume and from_agent is not None:
            raise RunRefused("resume a run or continue an agent, not both")
        agent = None if from_agent is None else Path(from_agent)
        start, refill = self._plan(resume, agent)
        self._check(int(steps), start, refill)
        torch.set_num_threads(self.torch_threads)
        set_random_seed(self.seed)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if resume:
            model = self._resume()
            self._sitting = (t_start, self.elapsed_s)
        elif agent is not None:
            self._sitting = (t_start, 0.0)
            model, card, same = self._from_agent(agent)
            self._evaluate(model, SB3Policy, None)    # the agent as shipped: the curve goes on
            print(f"continuing {agent.name} at {start} steps: held-out ISE "
                  f"{self.history[-1]['ise']:.6g}"
                  + (f" (its card: {card['evaluation']['ise']:.6g})" if same else ""), flush=True)
        else:
            self._sitting = (t_start, 0.0)
            model = self._new()
            self.zero = evaluate(ZeroInput(), self.env_id, self.eval_seeds, self.env_kwargs)
            self.history = []
            self._evaluate(model, SB3Policy, None)    # the untrained policy: the curve's start
        self.until_plateau = bool(until_plateau)
        self.stopped_by = None
        try:
            done = True
            if refill:
                done = self._refill(model, start + refill, progress)
            if done:
                done = self._learn(model, steps, progress, eval_every, checkpoint_every)
            if not done:
                self.stopped_by = "interrupt"
            elif self.stopped_by is None:
                self.stopped_by = "steps"
            if not self.history or self.history[-1]["steps"] != model.num_timesteps:
                self._evaluate(model, SB3Policy, None)
            self.save_checkpoint(model)
            save_agent(model, self.card(model, self.history[-1]), self.run_dir / "final.zip")
        finally:
            model.get_env().close()
        return model

    def _refill(self, model, until: int, progress: bool) -> bool:
        """Step the policy (stochastic, no updates) until ``until`` steps; False if interrupted."""
        gradient_steps, start = model.gradient_steps, model.num_timesteps
        model.gradient_steps = 0
        try:
            done = self._learn(model, until, progress, None, None, "refilling the replay buffer")
        finally:
            model.gradient_steps = gradient_steps
        self.refills.append({"at_steps": start, "steps": int(model.num_timesteps - start),
                             "actions": "the policy's stochastic actions, no gradient updates"})
        return done

    def _learn(self, model, total: int, progress: bool, eval_every: int | None,
               checkpoint_every: int | None, desc: str | None = None) -> bool:
        """``model.learn`` until ``total`` env steps in all, evaluating and checkpointing on the
        way; adds its time to :attr:`wall_s`. Returns False if Ctrl-C / SIGTERM stopped it."""
        from stable_baselines3.common.callbacks import BaseCallback
        from tqdm.auto import tqdm

        from controllers import SB3Policy
        trainer = self

        def after(n: int, every: int | None) -> float:
            return math.inf if every is None else (n // every + 1) * every

        class Callback(BaseCallback):
            t0 = None

            def _on_training_start(self):
                self.bar = tqdm(total=total, initial=self.num_timesteps, unit="step",
                                desc=desc or f"{trainer.algo} {trainer.env_id}",
                                disable=not progress, mininterval=5.0, smoothing=0.05)
                self.t0 = time.perf_counter()
                self.next_eval = after(self.num_timesteps, eval_every)
                self.next_ckpt = after(self.num_timesteps, checkpoint_every)

            def clock(self):
                now = time.perf_counter()
                trainer.wall_s += now - self.t0
                self.t0 = now

            def _on_step(self):
                self.bar.update(self.model.n_envs)
                if self.num_timesteps >= self.next_eval:
                    self.next_eval += eval_every
                    self.clock()
                    trainer._evaluate(self.model, SB3Policy, self.logger)
                    self.bar.set_postfix(ise=f"{trainer.history[-1]['ise']:.3g}",
                                         zero=f"{trainer.zero['ise']:.3g}")
                    self.t0 = time.perf_counter()   # evaluation time is not training time
                    if trainer.until_plateau and plateau(trainer.history)["reached"]:
                        trainer.stopped_by = "plateau"
                        return False                # model.learn ends here
                if self.num_timesteps >= self.next_ckpt:
                    self.next_ckpt += checkpoint_every
                    self.clock()
                    trainer.save_checkpoint(self.model)
                    self.t0 = time.perf_counter()
                return True

        callback = Callback()
        try:
            model.learn(total_timesteps=total - model.num_timesteps, callback=callback,
                        reset_num_timesteps=model.num_timesteps == 0, tb_log_name=self.algo)
            return True
        except KeyboardInterrupt:   # Ctrl-C / SIGTERM: keep what was learnt
            print(f"interrupted at {model.num_timesteps} steps; saving", flush=True)
            return False
        finally:
            if callback.t0 is not None:
                callback.clock()
                callback.bar.close()

    until_plateau = False
    stopped_by: str | None = None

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
        writer = csv.DictWriter(buf, fieldnames=list(row), extrasaction="ignore")
        writer.writeheader()
        writer.writerows(self.history)
        atomic_write(self.run_dir / "evaluations.csv", buf.getvalue().encode())
        if scores["ise"] < self.best_ise:   # held-out random tracks, never the fixed ones
            self.best_ise = scores["ise"]
            save_agent(model, self.card(model, row), self.run_dir / "best.zip")

    def save_checkpoint(self, model) -> None:
        """Model, replay buffer, normalisation statistics and the log, each written atomically."""
        self._tick()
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
                 "steps": int(model.num_timesteps), "zero_input": self.zero,
                 "elapsed_s": self.elapsed_s, "hyper": self.hyper, "n_envs": self.n_envs,
                 "seed": self.seed, "replay_refills": self.refills, "continued_from": self.continued_from,
                 "randomize": self.env_kwargs.get("randomize")}
        atomic_write(self.ckpt / "state.json", json.dumps(state, indent=1).encode())
