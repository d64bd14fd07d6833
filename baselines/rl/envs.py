"""The training side of the RL baseline: which env each robot trains on, and its wrappers.

Every robot trains on its random-target env (a new track per reset) and is scored on
its fixed tracks, which training never sees.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np

from controllers.sb3_policy import tracking_features

#: robot name -> (training env id, the fixed evaluation tracks), ids without "assm_gym/".
ROBOTS: dict[str, tuple[str, tuple[str, ...]]] = {
    "double_pendulum": ("DoublePendulum-Random-v0", ("DoublePendulum-Track-v0",)),
    "trunk": ("Trunk-Random-v0", ("Trunk-Figure8-v0", "Trunk-SphericalRandom-v0",
                                  "Trunk-SphericalRandomFast-v0", "Trunk-Pacman-v0",
                                  "Trunk-PacmanObstacles-v0")),
    "short_arm": ("ShortArm-Random-v0", ("ShortArm-Trifolium-v0",)),
    "long_arm": ("LongArm-Random-v0", ("LongArm-Spiral-v0",)),
}
_ALIASES = {"pendulum": "double_pendulum", "doublependulum": "double_pendulum",
            "shortarm": "short_arm", "longarm": "long_arm"}


def robot_name(name: str) -> str:
    """A robot of :data:`ROBOTS` from its name, an alias or an env id (``Trunk-Figure8-v0``)."""
    whole = name.split("/")[-1].lower().replace("-", "_").replace(" ", "_")
    if _ALIASES.get(whole, whole) in ROBOTS:          # short_arm, short-arm, pendulum
        return _ALIASES.get(whole, whole)
    key = name.split("/")[-1].split("-")[0].lower()   # an env id: ShortArm-Trifolium-v0
    key = _ALIASES.get(key, key)
    if key not in ROBOTS:
        raise KeyError(f"no RL agent for {name!r}; robots: {', '.join(sorted(ROBOTS))} "
                       "(hyphens allowed, pendulum = double_pendulum, or an env id)")
    return key


class TrackingFeatures(gym.ObservationWrapper):
    """Observation -> :func:`controllers.sb3_policy.tracking_features` (error, tip velocity)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        n = env.observation_space.shape[0] + 2 * env.unwrapped.robot.n_w
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), dtype=np.float32)
        self._prev = None

    def reset(self, **kwargs):
        self._prev = None
        return super().reset(**kwargs)

    def observation(self, obs):
        e = self.env.unwrapped
        x = tracking_features(obs, self._prev, e.robot.n_w, e.dt)
        self._prev = np.array(obs, dtype=np.float64)
        return x


class TrainingReward(gym.Wrapper):
    """The reward the agents train on: ``scale * max(r, floor)``, r the env's reward.

    The env's -(e / l)^2 is unbounded: one flung pendulum gives -3000 a step and
    swamps the critic's targets, so it is floored (``floor`` = -100: ten tube radii
    off) and scaled to order one. A diverged simulation ends the episode with
    ``scale * floor / (1 - gamma)``, the value of staying at the floor for ever, so
    ending an episode early never pays. The harness never sees this reward.
    """

    def __init__(self, env: gym.Env, scale: float, floor: float, gamma: float) -> None:
        super().__init__(env)
        if not (scale > 0 and floor < 0 and 0 < gamma < 1):
            raise ValueError("scale > 0, floor < 0 and 0 < gamma < 1 required")
        self.scale, self.floor, self.gamma = float(scale), float(floor), float(gamma)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        r = self.floor / (1.0 - self.gamma) if info.get("diverged") else max(reward, self.floor)
        return obs, self.scale * r, terminated, truncated, info


def wrap_for_training(env: gym.Env, reward_scale: float, reward_floor: float,
                      gamma: float) -> gym.Env:
    """Actions in [-1, 1] (gymnasium's ``RescaleAction``), tracking features, training reward."""
    env = gym.wrappers.RescaleAction(env, -1.0, 1.0)
    env = TrackingFeatures(env)
    return TrainingReward(env, reward_scale, reward_floor, gamma)


def make_training_venv(env_id: str, n_envs: int, seed: int, reward_scale: float,
                       reward_floor: float, gamma: float, subprocess: bool = True,
                       env_kwargs: dict | None = None):
    """``n_envs`` wrapped copies of ``assm_gym/<env_id>`` (in worker processes if asked).

    Seeded ``seed, seed + 1, ...``; the ``"assm_gym:assm_gym/<id>"`` form makes every
    fresh worker import the package.
    """
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv
    return make_vec_env(f"assm_gym:assm_gym/{env_id}", n_envs=n_envs, seed=seed,
                        env_kwargs=env_kwargs,
                        wrapper_class=wrap_for_training,
                        wrapper_kwargs={"reward_scale": reward_scale,
                                        "reward_floor": reward_floor, "gamma": gamma},
                        vec_env_cls=SubprocVecEnv if subprocess and n_envs > 1 else DummyVecEnv)
