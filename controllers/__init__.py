"""Controllers: the common policy interface, the episode harness and the paper's method."""
from .base import Controller, EpisodeSpec, ZeroInput
from .harness import EpisodeResult, SolveTimes, run_episode
from .quasi_static import QuasiStaticPD

__all__ = ["Controller", "EpisodeSpec", "ZeroInput", "QuasiStaticPD", "EpisodeResult",
           "SolveTimes", "run_episode"]
