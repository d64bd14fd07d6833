"""Shipped RL agents: a small SB3 zip plus a JSON card, saved atomically, checked on load.

The card says what the agent is (algorithm, hyper-parameters, steps, wall time,
machine, seed, env id, observation/action layout and bounds, normalisation
statistics, evaluation scores, library versions) and holds the SHA-256 of its zip,
so a card and a zip that do not belong together are refused.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import platform

from pathlib import Path

import numpy as np

from controllers.sb3_policy import FEATURES, SB3Policy

from .envs import ROBOTS, robot_name

AGENTS_DIR = Path(__file__).resolve().parent.parent / "agents"
CARD_FORMAT = "assm-gym-rl-agent-1"


def atomic_write(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def versions() -> dict:
    """Library versions that matter for reloading an agent."""
    import gymnasium
    import stable_baselines3
    import torch

    import assm_gym
    return {"python": platform.python_version(), "numpy": np.__version__,
            "torch": torch.__version__, "stable_baselines3": stable_baselines3.__version__,
            "gymnasium": gymnasium.__version__, "assm_gym": assm_gym.__version__}


def machine() -> str:
    """A one-line description of the machine that trained the agent."""
    return (f"{platform.node()} {platform.machine()} {platform.system()} "
            f"{os.cpu_count()} cpus, {platform.processor() or 'cpu'}")


def layout_of(env_id: str) -> tuple[dict, dict]:
    """The observation and action layouts of ``assm_gym/<env_id>`` (card sections)."""
    import gymnasium as gym
    env = gym.make(f"assm_gym:assm_gym/{env_id}")
    e = env.unwrapped
    r = e.robot
    obs = {"n_w": r.n_w, "preview": list(e.preview), "dt": r.dt, "units": r.units,
           "size": r.n_w * (4 + len(e.preview)),
           "layout": "observed tip, Gamma(t), Gamma(t + k dt) for k in preview, "
                     "Gamma(t) - tip, (tip - previous tip) / dt"}
    act = {"n_u": r.n_u, "low": r.u_low.tolist(), "high": r.u_high.tolist(),
           "units": r.input_units, "policy_range": [-1.0, 1.0],
           "mapping": "u = low + (a + 1) / 2 (high - low)"}
    env.close()
    return obs, act


def save_agent(model, card: dict, path: str | os.PathLike) -> dict:
    """Write ``path`` (.zip, without replay buffer) and its card ``path.json``; return the card."""
    path = Path(path)
    buf = io.BytesIO()
    model.save(buf)
    data = buf.getvalue()
    card = {**card, "format": CARD_FORMAT, "features": FEATURES,
            "weights_sha256": hashlib.sha256(data).hexdigest(), "weights_bytes": len(data)}
    atomic_write(path, data)
    atomic_write(path.with_suffix(".json"), (json.dumps(card, indent=1) + "\n").encode())
    return card


def load_agent(path: str | os.PathLike, env=None):
    """Load ``path`` (.zip) and its card; return (model, card). Raises ``ValueError``.

    ``env`` (a VecEnv with the card's spaces) makes the model ready to train on it: the
    zip holds the policy, its optimiser states and entropy coefficient, and the step
    count, but no replay buffer.
    """
    from stable_baselines3 import PPO, SAC
    path = Path(path)
    card_path = path.with_suffix(".json")
    if not path.exists() or not card_path.exists():
        raise FileNotFoundError(f"an agent is {path} and its card {card_path}; "
                                f"train one with `assm-train ROBOT`")
    card = json.loads(card_path.read_text())
    if card.get("format") != CARD_FORMAT:
        raise ValueError(f"{card_path}: not an agent card of format {CARD_FORMAT!r}")
    data = path.read_bytes()
    if hashlib.sha256(data).hexdigest() != card["weights_sha256"]:
        raise ValueError(f"{path} is not the zip its card {card_path} describes (SHA-256 differs)")
    algo = {"SAC": SAC, "PPO": PPO}[card["algorithm"]]
    model = algo.load(io.BytesIO(data), env=env, device="cpu")
    if model.observation_space.shape != (card["observation"]["size"],):
        raise ValueError(f"{path}: the model observes {model.observation_space.shape}, its card "
                         f"says ({card['observation']['size']},)")
    return model, card


def agent_path(robot: str) -> Path:
    """Where the shipped agent of ``robot`` lives."""
    return AGENTS_DIR / f"{robot_name(robot)}.zip"


def make_rl_controller(env_id: str, path: str | os.PathLike | None = None,
                       name: str | None = None) -> SB3Policy:
    """The shipped agent (or the one at ``path``) of ``env_id``'s robot, as a Controller.

    ``env_id`` is any id of the robot (``"Trunk-Figure8-v0"``, with or without
    ``assm_gym/``). Raises ``ValueError`` if the agent was trained on another robot or
    observation/action layout.
    """
    robot = robot_name(env_id)
    model, card = load_agent(path if path is not None else agent_path(robot))
    if card["robot"] != robot:
        raise ValueError(f"agent {path} was trained on {card['robot']!r} ({card['env_id']}), "
                         f"not on {robot!r} ({env_id})")
    expected_obs, expected_act = layout_of(env_id.split("/")[-1])
    for key in ("n_w", "preview", "dt", "size"):
        if card["observation"][key] != expected_obs[key]:
            raise ValueError(f"agent for {card['env_id']}: observation {key} "
                             f"{card['observation'][key]} != {expected_obs[key]} of {env_id}")
    for key in ("n_u", "low", "high"):
        if not np.allclose(card["action"][key], expected_act[key]):
            raise ValueError(f"agent for {card['env_id']}: action {key} {card['action'][key]} "
                             f"!= {expected_act[key]} of {env_id} (retrain it on this robot)")
    return SB3Policy(model, name=name or f"{card['algorithm'].lower()}-rl", card=card)


def training_budget(env_id: str, path: str | Path | None = None) -> str:
    """The training budget of the shipped agent of ``env_id``'s robot, or of the agent
    ``path`` (a .zip; reads its card only)."""
    zip_path = Path(path) if path is not None else agent_path(env_id)
    return budget(json.loads(zip_path.with_suffix(".json").read_text()))


def drawn_robots(card: dict) -> str:
    """How an agent's training drew its robots, e.g. "robots drawn per episode (E +-20%,
    damping +-30%)"; "" for an agent trained on the nominal robot."""
    spec = card.get("randomize")
    if not spec:
        return ""
    parts = ", ".join(f"{k} +-{100 * v:g}%" if isinstance(v, (int, float)) else f"{k} in {v}"
                      for k, v in spec.items())
    return f"robots drawn per episode ({parts})"


def budget(card: dict) -> str:
    """The training budget of an agent, for the leaderboard: steps and wall time, and the
    drawn robots where it was trained on them."""
    h = card["wall_s"] / 3600
    text = (f"{card['algorithm']} {card['steps']:,} steps, {h:.2f} h on {card['n_envs']} "
            f"envs ({card['machine_short']})")
    if card.get("trained_steps", card["steps"]) != card["steps"]:
        text += (f"; best held-out of {card['trained_steps']:,} steps "
                 f"({card['trained_wall_s'] / 3600:.2f} h)")
    if drawn := drawn_robots(card):
        text += f"; {drawn}"
    return text


__all__ = ["ROBOTS", "save_agent", "load_agent", "make_rl_controller", "agent_path", "budget",
           "drawn_robots", "training_budget",
           "atomic_write", "versions", "machine", "layout_of"]

