"""The paper's method: probing, static SSMs, control calibration, interpolation, aSSM models.

Flow: :func:`probe` a robot -> :class:`ProbeData` file -> :class:`StaticSSM` per static
point and B per point (:func:`fit_static`) -> interpolation (:class:`MIDW`, :class:`QPR`)
-> :class:`AdiabaticSSM` / :class:`FirstOrderSSM` / :class:`ZerothOrderSSM` -> a model
file (:func:`load_model`). Command lines: ``python -m controllers.ssm.probe`` and
``python -m controllers.ssm.learn`` (code in :mod:`.probing`, :mod:`.learning`).
"""
from .data import ControlledRun, DecaySet, ProbeData, load_dataset
from .features import (delay_embed, delay_unembed, finite_difference, monomial_exponents,
                       monomials, monomials_jacobian, nmte)
from .fileio import SSMFileError
from .interp import MIDW, QPR, RBF, procrustes
from .models import (AdiabaticSSM, FirstOrderSSM, Linearisation, LocalSSM, Prediction,
                     SSMModel, StaticFits, ZerothOrderSSM, fit_static, load_model, make_model)
from .learning import learn
from .probing import probe
from .signals import lhs_signal, lorenz_signal
from .static import StaticSSM, calibrate_B
from .validate import open_loop_validation, pendulum_adiabatic_test, plot_nmte_maps

aSSM = AdiabaticSSM

__all__ = ["probe", "ProbeData", "DecaySet", "ControlledRun", "load_dataset", "StaticSSM",
           "calibrate_B", "fit_static", "StaticFits", "MIDW", "QPR", "RBF", "procrustes",
           "SSMModel", "AdiabaticSSM", "aSSM", "FirstOrderSSM", "ZerothOrderSSM", "LocalSSM",
           "Linearisation", "Prediction", "load_model", "make_model", "learn",
           "open_loop_validation", "pendulum_adiabatic_test", "plot_nmte_maps", "nmte",
           "delay_embed", "delay_unembed", "finite_difference", "monomial_exponents",
           "monomials", "monomials_jacobian", "lhs_signal", "lorenz_signal", "SSMFileError"]
