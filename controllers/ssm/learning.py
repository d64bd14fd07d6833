"""Learn aSSM models (and the zeroth/first-order approximations) from a probing data file.

Command line (``assm-learn``)::

    python -m controllers.ssm.learn data/double_pendulum_s0.npz -o models/

fits the static SSMs once, calibrates B per static point, and writes one model file per
(variant, interpolation): ``<name>_adiabatic_qpr.npz``, ``<name>_first_midw.npz``,
``<name>_zeroth.npz`` ... Settings default to the robot's :data:`LEARN_PRESETS`.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from ..cli import presets_epilog
from .data import load_dataset
from .fileio import SSMFileError
from .fitting import CONTROLS, StaticSettings, fit_static
from .models import VARIANTS, make_model

# Per-robot learning defaults (docs/methods.md, "Learning"): d, n_w, n_r, delay copies p, truncation, grid.
LEARN_PRESETS: dict[str, dict] = {
    "double_pendulum": dict(dim=2, n_w=3, n_r=3, n_copies=1, t_trunc=2.0, grid="tip"),
    # trunk: p = 4 delays, MIDW over the static tip (3-D), QPR over the first two reduced
    # coordinates. The paper's n_w = 4, n_r = 2 fit the test decays (5D: 0.68%) but blow up
    # in the open-loop validation (0.05 s windows; the fast run leaves the static points'
    # region, where a quadratic R extrapolates), as does n_w = 2, n_r = 2 with QPR on the
    # fast run; a linear R (n_w = 2, n_r = 1: 0.58%) keeps every prediction bounded.
    "trunk": dict(dim=5, n_w=2, n_r=1, n_copies=4, t_trunc=0.3, grid="tip", qpr_grid="reduced"),
    "trunk4d": dict(dim=4, n_w=2, n_r=1, n_copies=4, t_trunc=0.3, grid="tip", qpr_grid="reduced"),
    # arms: d = 4 (the bending pairs). The paper's 6D fails here: the third slow mode
    # (axial, the slowest-decaying one) sits at 25.0 Hz = the Nyquist frequency of the
    # short arm's 0.02 s sampling and moves the long arm's tip by ~1e-4 of the bending,
    # so SVD directions 5-6 are aliased / nonlinear junk and 6D fits diverge (evidence:
    # benchmarks/arm_6d_diagnosis.py, pretrained/README.md)
    # a linear R, as every soft robot here: with n_r = 2 the interpolated quadratic parts make
    # GuSTO reject 45-95 SCP steps per training episode and the aSSM MPC lose to its zeroth
    # order; with n_r = 1 none (benchmarks/model_vs_koopman.py; test NMTE 0.54% against 0.32%)
    # the arms' B_i from their measured static gains (control="static"): on the training
    # seeds 101-105 of the *-Random-v0 tasks, each model at its tuned row, the aSSM MPC's
    # median ISE 0.55x (short arm) and 0.57x (long arm) of the calibrated B's
    # (benchmarks/static_gain_control.py, docs/mpc.md); the trunk keeps its calibrated B
    # (the static one: 9.45x on its training seeds)
    "short_arm": dict(dim=4, n_w=2, n_r=1, n_copies=5, t_trunc=0.2, grid="tip", control="static"),
    # the long arm is slow (0.22 Hz): delays tau = 5 dt = 0.1 s so the delay vector spans
    # 0.4 s; a linear R (test NMTE 1.47% against 4.01% with n_r = 2, 30 s prediction 16-18%
    # against 24%)
    "long_arm": dict(dim=4, n_w=2, n_r=1, n_copies=5, stride=5, t_trunc=0.5, grid="tip",
                     control="static"),
}
GENERIC = dict(dim=2, n_w=3, n_r=3, n_copies=1, t_trunc=0.5, grid="tip")


def learn(data, variants=("adiabatic", "first", "zeroth"), interpolations=("qpr", "midw"),
          preset: str | None = None, **settings) -> dict:
    """Fit every requested (variant, interpolation) model from a ProbeData.

    Returns {"adiabatic_qpr": model, ..., "zeroth": model} and a "_fits" entry with the
    shared static fits. ``settings`` override the preset (see :class:`SSMModel`).
    """
    s = dict(LEARN_PRESETS.get(preset or data.robot, GENERIC))
    s.update({k: v for k, v in settings.items() if v is not None})
    fits = fit_static(data, StaticSettings.of(s))
    out = {"_fits": fits}
    for v in variants:
        for it in (interpolations if v != "zeroth" else ("qpr",)):
            name = v if v == "zeroth" else f"{v}_{it}"
            grid = s.get("grid", "tip")
            if it == "qpr" and s.get("qpr_grid"):
                grid = s["qpr_grid"]
            kw = {k: s[k] for k in s if k not in ("qpr_grid",)}
            kw.update(interpolation=it, grid=grid)
            out[name] = make_model(v, **kw).fit(data, fits)
    return out


def _epilog() -> str:
    """The learning settings of each preset (:data:`LEARN_PRESETS`; others: GENERIC), and
    the defaults (:class:`~controllers.ssm.models.SSMModel`'s) of those no preset sets."""
    import inspect

    from .models import SSMModel
    preset_keys = {k for p in [*LEARN_PRESETS.values(), GENERIC] for k in p}
    other = {k: v.default for k, v in inspect.signature(SSMModel.__init__).parameters.items()
             if k in ("stride", "t_max", "fd_order", "ridge", "alignment", "tangent", "forcing",
                      "control")
             and k not in preset_keys - {"stride"}}
    return presets_epilog(
        "the settings of each preset (LEARN_PRESETS; a robot without one: GENERIC); otherwise: "
        + ", ".join(f"{k.replace('_', '-')}={'none (all of each decay)' if v is None else v}"
                    for k, v in other.items()),
        {**LEARN_PRESETS, "GENERIC": GENERIC}, names={"n_copies": "copies"})


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="assm-learn", description="Learn aSSM-reduced models "
                                 "(aSSM, first- and zeroth-order) from a probing data file. The numeric "
                                 "settings left unset take the preset's values (below).",
                                 epilog=_epilog(), formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("data", help="data-set file written by assm-probe")
    ap.add_argument("-o", "--out", default="models", help="output folder (default models/)")
    ap.add_argument("--name", help="file name prefix (default: the robot name)")
    ap.add_argument("--preset", help="learning preset (default: the data set's robot; "
                    f"known: {', '.join(LEARN_PRESETS)})")
    ap.add_argument("--dim", type=int, help="SSM dimension d")
    ap.add_argument("--n-w", type=int, help="degree of the parametrisation W")
    ap.add_argument("--n-r", type=int, help="degree of the reduced dynamics R")
    ap.add_argument("--copies", type=int, dest="n_copies", help="delay copies p of the observable")
    ap.add_argument("--stride", type=int, help="samples between delay copies (tau = stride dt)")
    ap.add_argument("--t-trunc", type=float, help="seconds dropped at the start of each decay")
    ap.add_argument("--t-max", type=float, help="seconds kept at most of each decay")
    ap.add_argument("--fd-order", type=int, help="finite-difference accuracy order")
    ap.add_argument("--ridge", type=float, help="ridge on scaled features")
    ap.add_argument("--alignment", choices=["global", "procrustes"], help="tangent-basis "
                    "alignment: one chart V_0 (global, default) or Procrustes onto V_0")
    ap.add_argument("--tangent", choices=["svd", "spectral"], help="how the origin's chart "
                    "V_0 is chosen: the d directions of largest variance (svd, default) or the "
                    "slowest d modes of a linear (DMD) fit of the decays (spectral)")
    ap.add_argument("--grid", choices=["tip", "reduced"], help="grid coordinates q")
    ap.add_argument("--qpr-grid", choices=["tip", "reduced"], help="grid for QPR models only")
    ap.add_argument("--forcing", choices=["taylor", "interpolated"], help="static forcing "
                    "between static points: Taylor-corrected (default) or u_s interpolated")
    ap.add_argument("--control", choices=CONTROLS, help="each static point's "
                    "control matrix: least squares on its controlled run (calibrated, default) or "
                    "from its measured static gain (static; the data needs assm-probe --gain-step)")
    ap.add_argument("--variants", default="adiabatic,first,zeroth",
                    help=f"comma list of {', '.join(VARIANTS)} (default: adiabatic,first,zeroth)")
    ap.add_argument("--interp", default="qpr,midw",
                    help=f"comma list of {', '.join(INTERPOLATIONS)} (default: qpr,midw)")
    return ap


INTERPOLATIONS = ("qpr", "midw", "rbf")


def _choices(ap, option: str, text: str, valid) -> list[str]:
    """The comma list ``text`` of ``option``, each one of ``valid`` (else exit 2 at once)."""
    items = [x.strip() for x in text.split(",") if x.strip()]
    bad = [x for x in items if x not in valid]
    if bad or not items:
        ap.error(f"{option} {text!r}: {', '.join(map(repr, bad)) or 'nothing'} not valid; "
                 f"valid: {', '.join(valid)} (comma separated)")
    return items


def main(argv=None) -> int:
    """Entry point of ``assm-learn``."""
    ap = build_parser()
    a = ap.parse_args(argv)
    variants = _choices(ap, "--variants", a.variants, VARIANTS)   # before any fitting
    interps = _choices(ap, "--interp", a.interp, INTERPOLATIONS)
    if a.preset is not None and a.preset not in LEARN_PRESETS:
        ap.error(f"--preset {a.preset!r}: unknown; valid: {', '.join(LEARN_PRESETS)}")
    try:
        data = load_dataset(a.data)
    except SSMFileError as e:
        print(f"assm-learn: {e}", file=sys.stderr)
        return 2
    settings = {k: getattr(a, k) for k in ("dim", "n_w", "n_r", "n_copies", "stride", "t_trunc",
                                           "t_max", "fd_order", "ridge", "alignment", "grid",
                                           "qpr_grid", "forcing", "tangent", "control")}
    t0 = time.perf_counter()
    try:
        models = learn(data, variants, interps, a.preset, **settings)
    except ValueError as e:          # e.g. control="static" on data without static gains
        print(f"assm-learn: {e}", file=sys.stderr)
        return 2
    fit_s = time.perf_counter() - t0
    fits = models.pop("_fits")
    out = Path(a.out)
    name = a.name or data.robot
    print(data.summary())
    print(f"settings {json.dumps(fits.settings)}")
    nm = fits.test_nmte
    print(f"static SSMs: {len(nm)}, test NMTE mean {np.nanmean(nm):.3f}% "
          f"(median {np.nanmedian(nm):.3f}%, max {np.nanmax(nm):.3f}%)")
    lam = fits.ssms[fits.origin].linear_spectrum()
    print("origin linear spectrum: " + ", ".join(f"{z.real:.4f}{z.imag:+.4f}i" for z in lam))
    print(f"fit time (all variants) {fit_s:.2f} s, static fits {fits.fit_s:.2f} s")
    for key, m in models.items():
        path = out / f"{name}_{key}.npz"
        m.save(path, extra={"static_nmte_mean": float(np.nanmean(nm)),
                            "data_file": Path(a.data).name})
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
