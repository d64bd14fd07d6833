"""Gymnasium envs: the one TrackingEnv class and the table of registered ids."""
from .registry import ENVS
from .tracking import TrackingEnv

__all__ = ["ENVS", "TrackingEnv"]
