"""The paper's method: probing, static SSMs, control calibration, interpolation, aSSM models.

Flow: :func:`probe` a robot -> :class:`ProbeData` file -> :class:`StaticSSM` per static
point and B per point (:func:`fit_static`, :mod:`.fitting`) -> interpolation (:class:`MIDW`, :class:`QPR`)
-> :class:`AdiabaticSSM` / :class:`FirstOrderSSM` / :class:`ZerothOrderSSM` -> a model
file (:func:`load_model`, :mod:`.model_io`). The local model an MPC linearises is
:class:`LocalSSM` (:mod:`.local`). Command lines: ``python -m controllers.ssm.probe`` and
``python -m controllers.ssm.learn`` (code in :mod:`.probing`, :mod:`.learning`).
"""
from .data import ControlledRun, DecaySet, ProbeData, load_dataset
from assm_gym.metrics import nmte

from .features import (delay_embed, delay_unembed, finite_difference, monomial_exponents,
                       monomials, monomials_jacobian, rk4)
from .fileio import SSMFileError
from .interp import MIDW, QPR, RBF, procrustes
from .fitting import StaticFits, StaticSettings, fit_static
from .local import Linearisation, LocalSSM, Prediction
from .models import AdiabaticSSM, FirstOrderSSM, SSMModel, ZerothOrderSSM, load_model, make_model
from .learning import learn
from .probing import probe
from .signals import lhs_signal, lorenz_signal
from .static import StaticSSM, calibrate_B
from .validate import open_loop_validation, pendulum_adiabatic_test, plot_nmte_maps

aSSM = AdiabaticSSM

__all__ = ["probe", "ProbeData", "DecaySet", "ControlledRun", "load_dataset", "StaticSSM",
           "calibrate_B", "fit_static", "StaticFits", "StaticSettings", "MIDW", "QPR", "RBF", "procrustes",
           "SSMModel", "AdiabaticSSM", "aSSM", "FirstOrderSSM", "ZerothOrderSSM", "LocalSSM",
           "Linearisation", "Prediction", "load_model", "make_model", "learn",
           "open_loop_validation", "pendulum_adiabatic_test", "plot_nmte_maps", "nmte",
           "delay_embed", "delay_unembed", "finite_difference", "monomial_exponents",
           "monomials", "monomials_jacobian", "rk4", "lhs_signal", "lorenz_signal", "SSMFileError"]
