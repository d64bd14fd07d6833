"""Controllers: the common policy interface, the episode harness and the paper's method."""
from .base import Controller, EpisodeSpec, ZeroInput
from .harness import EpisodeResult, SolveTimes, run_episode
from .quasi_static import QuasiStaticPD
from .sb3_policy import SB3Policy

__all__ = ["Controller", "EpisodeSpec", "ZeroInput", "QuasiStaticPD", "SB3Policy", "EpisodeResult",
           "SolveTimes", "run_episode"]
