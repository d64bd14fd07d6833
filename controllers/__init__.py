"""Controllers: the common policy interface, the episode harness and the paper's method."""
from .assm_mpc import ASSMMPC, pretrained_mpc
from .base import Controller, EpisodeSpec, ZeroInput
from .harness import EpisodeResult, SolveTimes, run_episode
from .quasi_static import QuasiStaticPD
from .sb3_policy import SB3Policy
from .ssm import (MIDW, QPR, AdiabaticSSM, FirstOrderSSM, LocalSSM, ProbeData, StaticSSM,
                  ZerothOrderSSM, fit_static, learn, load_dataset, load_model,
                  open_loop_validation, probe)
from .ssm.pretrained import load_pretrained

__all__ = ["ASSMMPC", "pretrained_mpc", "Controller", "EpisodeSpec", "ZeroInput", "QuasiStaticPD", "SB3Policy", "EpisodeResult",
           "SolveTimes", "run_episode", "probe", "ProbeData", "load_dataset", "StaticSSM", "fit_static",
           "learn", "AdiabaticSSM", "FirstOrderSSM", "ZerothOrderSSM", "LocalSSM", "load_model",
           "MIDW", "QPR", "open_loop_validation", "load_pretrained"]
