"""The RL baseline: SB3 agents trained on each robot's random-target env, shipped as zip + card.

``assm-train ROBOT`` trains one, ``assm-train ROBOT --from-shipped --steps N`` continues
a shipped one (:mod:`baselines.rl.cli`, :mod:`baselines.rl.train`);
:func:`make_rl_controller` loads a shipped one as a Controller.
"""
from .agents import budget, load_agent, make_rl_controller, save_agent, training_budget
from .envs import ROBOTS, TrackingFeatures, TrainingReward, make_training_venv, robot_name
from .train import PRESETS, RunRefused, Trainer, evaluate

__all__ = ["ROBOTS", "PRESETS", "RunRefused", "Trainer", "evaluate", "make_rl_controller", "load_agent",
           "save_agent", "budget", "training_budget", "TrackingFeatures", "TrainingReward", "make_training_venv",
           "robot_name"]
