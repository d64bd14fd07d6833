"""An adapter that makes any stable-baselines3 model (or anything with ``predict``) a Controller.

Two ways to use it:

* a raw model trained on the env's own observation and physical action box
  (``SB3Policy(model)``), or
* a shipped agent (``SB3Policy(model, card=card)``): trained by ``baselines.rl`` on the
  tracking features of :func:`tracking_features`, with observations normalised by the
  card's running statistics and actions in [-1, 1]. The card names the robot and the
  observation/action layout; :meth:`SB3Policy.reset` refuses an episode of another one.
"""
from __future__ import annotations

import numpy as np

from .base import Controller, EpisodeSpec

FEATURES = "tracking-v1"


def tracking_features(obs: np.ndarray, prev_obs: np.ndarray | None, n_w: int, dt: float) -> np.ndarray:
    """The agents' input: the env's observation plus the error and a tip velocity.

    ``[obs, Gamma(t) - tip, (tip - tip_prev) / dt]`` (float32, length
    ``len(obs) + 2 n_w``): the tracking error and a backward-difference tip velocity
    [workspace units / s] (zero at the first step), which the env does not observe
    and a memoryless policy cannot otherwise infer. ``prev_obs`` is the previous
    observation of the episode, ``None`` at its first step.
    """
    obs = np.asarray(obs, dtype=np.float64)
    tip, target = obs[:n_w], obs[n_w:2 * n_w]
    velocity = np.zeros(n_w) if prev_obs is None else (tip - np.asarray(prev_obs, float)[:n_w]) / dt
    return np.concatenate([obs, target - tip, velocity]).astype(np.float32)


def check_card(card: dict, spec: EpisodeSpec, name: str = "agent") -> None:
    """Raise ``ValueError`` if the episode's robot or layouts differ from the card's."""
    problems = []
    if card["robot"] != spec.robot_name:
        problems.append(f"robot {card['robot']!r} != {spec.robot_name!r}")
    layout = card["observation"]
    if layout["n_w"] != spec.n_w or tuple(layout["preview"]) != tuple(spec.preview):
        problems.append(f"observation (n_w={layout['n_w']}, preview={tuple(layout['preview'])}) != "
                        f"(n_w={spec.n_w}, preview={tuple(spec.preview)})")
    if abs(layout["dt"] - spec.dt) > 1e-12:
        problems.append(f"dt {layout['dt']} != {spec.dt}")
    act = card["action"]
    if (act["n_u"] != spec.n_u or not np.allclose(act["low"], spec.u_low)
            or not np.allclose(act["high"], spec.u_high)):
        problems.append(f"action box {act['n_u']} inputs [{act['low']}, {act['high']}] != "
                        f"{spec.n_u} inputs [{spec.u_low.tolist()}, {spec.u_high.tolist()}]")
    if problems:
        raise ValueError(f"{name} was trained on {card.get('env_id', '?')} and cannot run this "
                         f"episode: " + "; ".join(problems))


class SB3Policy(Controller):
    """Wraps an object with SB3's ``predict(obs, deterministic=...) -> (action, state)``.

    Without a card the model must have been trained on an env with the same
    observation layout (same robot, same ``preview``) and act in the env's physical
    units. With a card (the JSON of a shipped agent, see ``baselines.rl``) the policy
    sees :func:`tracking_features` normalised by the card's statistics and its
    action in [-1, 1] is mapped linearly onto the input box. Either way the action is
    clipped to the box; recurrent state is carried between steps and reset at every
    episode.

    Args:
        model: a stable-baselines3 model (``SAC``, ``PPO``, ...) or any predictor.
        name: the leaderboard name.
        deterministic: use the policy's mean action.
        card: a shipped agent's card (dict), or ``None`` for a raw model.
        torch_threads: if set, ``torch.set_num_threads`` at every reset (process-wide):
            a small MLP runs fastest on one thread, and on a busy machine a second
            one costs ~50 ms a step (0.6 ms with one); ``None`` leaves torch alone.
    """

    def __init__(self, model, name: str = "sb3", deterministic: bool = True,
                 card: dict | None = None, torch_threads: int | None = 1) -> None:
        self.model, self.name, self.deterministic, self.card = model, name, deterministic, card
        self.torch_threads = torch_threads
        if card is not None:
            if card.get("features") != FEATURES:
                raise ValueError(f"{name}: card features {card.get('features')!r}, this "
                                 f"controller computes {FEATURES!r}")
            norm = card["obs_normalisation"]
            self._mean = np.asarray(norm["mean"], dtype=np.float64)
            self._std = np.sqrt(np.asarray(norm["var"], dtype=np.float64) + norm["epsilon"])
            self._clip = float(norm["clip_obs"])

    def reset(self, spec: EpisodeSpec) -> None:
        super().reset(spec)
        if self.torch_threads is not None:
            import torch
            torch.set_num_threads(self.torch_threads)
        if self.card is not None:
            check_card(self.card, spec, self.name)
            expected = spec.n_w * (4 + len(spec.preview))
        else:
            expected = spec.n_w * (2 + len(spec.preview))
        space = getattr(self.model, "observation_space", None)
        if space is not None and space.shape != (expected,):
            raise ValueError(f"{self.name}: model observes shape {space.shape}, the env gives "
                             f"({expected},): trained on another robot or preview?")
        act_space = getattr(self.model, "action_space", None)
        if act_space is not None and act_space.shape != (spec.n_u,):
            raise ValueError(f"{self.name}: model acts with shape {act_space.shape}, the env's "
                             f"robot takes ({spec.n_u},) inputs: trained on another robot?")
        self._state, self._start, self._prev = None, np.array([True]), None

    def policy_input(self, obs) -> np.ndarray:
        """What the model sees for ``obs`` (advances the tip-velocity memory)."""
        if self.card is None:
            return np.asarray(obs, dtype=np.float32)
        x = tracking_features(obs, self._prev, self.spec.n_w, self.spec.dt)
        self._prev = np.array(obs, dtype=np.float64)
        return np.clip((x - self._mean) / self._std, -self._clip, self._clip).astype(np.float32)

    def act(self, obs, info):
        action, self._state = self.model.predict(self.policy_input(obs), state=self._state,
                                                 episode_start=self._start,
                                                 deterministic=self.deterministic)
        self._start = np.array([False])
        a = np.asarray(action, dtype=float).reshape(self.spec.n_u)
        if self.card is not None:   # [-1, 1] -> the input box (as gymnasium's RescaleAction)
            low, high = self.spec.u_low, self.spec.u_high
            a = low + (np.clip(a, -1.0, 1.0) + 1.0) * 0.5 * (high - low)
        return np.clip(a, self.spec.u_low, self.spec.u_high)
