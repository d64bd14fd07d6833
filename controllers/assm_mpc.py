"""The aSSM MPC: a learned SSM model (any variant) as a planning model of the MPC core.

The observed delay vector y picks the static point the robot is attributed to (the
inverse chart), the local SSM-reduced model is frozen there for the horizon
(``model.local(y)``) and r0 = V^T (y - y_s) (the paper's eq. aSSM_mpc); the zeroth and
first orders are the same with the origin's SSM (Remarks 5 and 6). The optimisation is
the core's (controllers/mpc/). Settings: :mod:`controllers.mpc.settings`.
"""
from __future__ import annotations

import numpy as np

from .mpc import MPC, MPCSettings, closed_loop
from .ssm.models import SSMModel, ZerothOrderSSM


class SSMPlanningModel:
    """A fitted :class:`~controllers.ssm.models.SSMModel` seen by the MPC core.

    ``static_inputs`` is the model's learned static map at the targets (the zeroth order:
    its one static input everywhere, whatever its grid); for the other variants it exists
    only for a model gridded over the static tip (``grid="tip"``).
    """

    privileged = False

    def __init__(self, model: SSMModel) -> None:
        if not isinstance(model, SSMModel):
            raise TypeError(f"the aSSM MPC needs a fitted SSMModel (AdiabaticSSM, "
                            f"FirstOrderSSM, ZerothOrderSSM), got {type(model).__name__}")
        if not hasattr(model, "V0_"):
            raise ValueError("the aSSM MPC needs a fitted model (call fit or load_model first)")
        self.ssm = model
        self.robot, self.dt, self.n_u = model.robot_, float(model.dt_), int(model.n_u_)
        self.n_w, self.dim = len(model.tip_index_), int(model.dim)
        self.n_history = model.delay_span + 1
        self.variant = model.variant

    def check(self, spec) -> None:
        m = self.ssm
        if m.robot_ != spec.robot_name:
            raise ValueError(f"model learned on robot {m.robot_!r}, env runs {spec.robot_name!r}")
        if not np.isclose(m.dt_, spec.dt):
            raise ValueError(f"model sampled at dt = {m.dt_} s, env steps at {spec.dt} s")
        if m.n_u_ != spec.n_u or self.n_w != spec.n_w:
            raise ValueError(f"model has {m.n_u_} inputs and a {self.n_w}-D tip, env "
                             f"{spec.n_u} inputs and a {spec.n_w}-D tip")

    def localise(self, history, spec):
        m = self.ssm
        if history.shape[1:] != (m.n_obs_,):
            raise ValueError(f"model observes {m.n_obs_} values per sample, env's observable "
                             f"has shape {history.shape[1:]}")
        y = m.delay_vector(history)
        loc = m.local(y)
        return loc, loc.reduce(y)

    def localise_and_static(self, history, spec, z):
        """:meth:`localise` and :meth:`static_inputs` at the targets z (N, n_w) from one
        batched evaluation of the interpolated coefficients (the query of the observation
        and the N targets together; the same values to rounding as two evaluations):
        (local model, r0, static inputs (N, n_u) or None). A subclass that overrides
        :meth:`localise` or :meth:`static_inputs` gets its own two calls."""
        m = self.ssm
        cls = type(self)
        if (isinstance(m, ZerothOrderSSM) or m.grid != "tip" or not m._keys
                or cls.localise is not SSMPlanningModel.localise
                or cls.static_inputs is not SSMPlanningModel.static_inputs):
            loc, r0 = self.localise(history, spec)
            return loc, r0, self.static_inputs(z)
        if history.shape[1:] != (m.n_obs_,):
            raise ValueError(f"model observes {m.n_obs_} values per sample, env's observable "
                             f"has shape {history.shape[1:]}")
        y = m.delay_vector(history)
        q = np.asarray(m.grid_coords(y), float)
        z = np.asarray(z, float).reshape(-1, q.shape[-1])
        c = m.coefficients(np.concatenate([q[None], z]))
        batched = m._interpolated()
        loc = m.local_from({k: (v[0] if k in batched else v) for k, v in c.items()})
        return loc, loc.reduce(y), np.asarray(c["u_s"][1:], float)

    def static_inputs(self, z):
        m = self.ssm
        if isinstance(m, ZerothOrderSSM):      # one static point: its input everywhere
            return np.tile(m.u_s0_, (len(z), 1))
        if m.grid != "tip":
            return None
        return np.asarray(m.coefficients(z)["u_s"], float)


class ASSMMPC(MPC):
    """The MPC core on an SSM model of any variant; settings as :class:`MPC`'s. Named
    "assm-mpc" for the aSSM, "assm-mpc-first" / "assm-mpc-zeroth" for its approximations."""

    def __init__(self, model: SSMModel, settings: MPCSettings | None = None,
                 name: str | None = None, **overrides) -> None:
        planning = SSMPlanningModel(model)
        default = "assm-mpc" if model.variant == "adiabatic" else f"assm-mpc-{model.variant}"
        super().__init__(planning, settings, name=name or default, **overrides)


def pretrained_mpc(recipe: str | None = None, variant: str = "adiabatic",
                   interpolation: str | None = None, *, robot: str | None = None,
                   family: str = "free", preset: str = "tuned", **overrides) -> MPC:
    """The aSSM MPC on a shipped model with the closed-loop table's settings.

    ``pretrained_mpc(robot="trunk", family="obstacles")`` takes the model and the
    variant's settings of that row of :data:`controllers.mpc.settings.TABLE`; ``recipe`` /
    ``interpolation`` (e.g. ``"trunk_4d"``, ``"qpr"``) pick another shipped model of the
    robot (a recipe implies its robot); ``overrides`` change settings by flat name.
    """
    from .ssm.pretrained import RECIPES, load_pretrained
    if robot is None:
        if recipe is None:
            raise TypeError("pretrained_mpc needs a recipe or a robot")
        robot = next((r for r, recipes in RECIPES.items()
                      if recipe == r or any(recipe == p for p, _ in recipes)), recipe)
    row = closed_loop(robot, family, preset, model=variant)
    model = load_pretrained(recipe or row.recipe, variant, interpolation or row.interpolation)
    return ASSMMPC(model, row.settings, **overrides)
