"""The RL baseline: SB3 agents trained on each robot's random-target env, shipped as zip + card.

``assm-train ROBOT`` trains one (see :mod:`baselines.rl.train`);
:func:`make_rl_controller` loads a shipped one as a Controller.
"""
from .agents import budget, load_agent, make_rl_controller, save_agent, training_budget
from .envs import ROBOTS, TrackingFeatures, TrainingReward, make_training_venv, robot_name
from .train import PRESETS, Trainer, evaluate

__all__ = ["ROBOTS", "PRESETS", "Trainer", "evaluate", "make_rl_controller", "load_agent",
           "save_agent", "budget", "training_budget", "TrackingFeatures", "TrainingReward", "make_training_venv",
           "robot_name"]
