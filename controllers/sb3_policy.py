"""An adapter that makes any stable-baselines3 model (or anything with ``predict``) a Controller."""
from __future__ import annotations

import numpy as np

from .base import Controller, EpisodeSpec


class SB3Policy(Controller):
    """Wraps an object with SB3's ``predict(obs, deterministic=...) -> (action, state)``.

    The model must have been trained on an env with the same observation layout
    (same robot, same ``preview``); the action it returns is in the env's physical
    units and is clipped to the input box. Recurrent state is carried between steps
    and reset at every episode.

    Args:
        model: a stable-baselines3 model (``SAC``, ``PPO``, ...) or any predictor.
        name: the leaderboard name.
        deterministic: use the policy's mean action.
    """

    def __init__(self, model, name: str = "sb3", deterministic: bool = True) -> None:
        self.model, self.name, self.deterministic = model, name, deterministic

    def reset(self, spec: EpisodeSpec) -> None:
        super().reset(spec)
        expected = spec.n_w * (2 + len(spec.preview))
        space = getattr(self.model, "observation_space", None)
        if space is not None and space.shape != (expected,):
            raise ValueError(f"{self.name}: model observes shape {space.shape}, the env gives "
                             f"({expected},): trained on another robot or preview?")
        self._state, self._start = None, np.array([True])

    def act(self, obs, info):
        action, self._state = self.model.predict(np.asarray(obs, dtype=np.float32),
                                                 state=self._state, episode_start=self._start,
                                                 deterministic=self.deterministic)
        self._start = np.array([False])
        return np.clip(np.asarray(action, dtype=float).reshape(self.spec.n_u),
                       self.spec.u_low, self.spec.u_high)
