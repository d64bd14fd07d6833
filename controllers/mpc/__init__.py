"""The model-agnostic MPC core: a local-model protocol, the GuSTO SCP loop on one QP per
episode, its settings and the one table of closed-loop settings."""
from .controller import (MPC, OBSERVERS, CostSettings, EstimateSettings, MPCSettings,
                         ObstacleSettings, QPSettings, SCPSettings)
from .model import Linearisation, LocalModel, PlanningModel
from .settings import TABLE, ClosedLoop, closed_loop, env_family, task_family

__all__ = ["MPC", "MPCSettings", "CostSettings", "SCPSettings", "ObstacleSettings",
           "QPSettings", "EstimateSettings", "OBSERVERS", "Linearisation", "LocalModel", "PlanningModel", "TABLE",
           "ClosedLoop", "closed_loop", "env_family", "task_family"]
