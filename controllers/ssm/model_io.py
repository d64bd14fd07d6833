"""Model files: an SSM model written to and read from the project's npz format
(:mod:`.fileio`: JSON header, content hash, atomic write), every array checked on load
against the dimensions the header implies.

A model file (kind ``assm_model``) holds the variant, the constructor's settings, the
robot's facts (name, keyword arguments, dt, n_u, n_obs) and the fitted arrays: the
origin's V0 (p, d), W0 (p, m_w), R0 (d, m_r), B0 (d, n_u), y_s0 (p,), u_s0 (n_u,), the
grid coordinates q_nodes (N, g) of the N static points, their flattened interpolated
coefficients Z_nodes (N, P) and test NMTE static_nmte (N,), with p = n_obs n_copies,
m_w, m_r the monomial counts of the degrees n_w, n_r and g the grid's dimension.
"""
from __future__ import annotations

import numpy as np

from .fileio import SSMFileError, atomic_write_npz, read_npz, to_jsonable

MODEL_KIND = "assm_model"
MODEL_VERSION = 1
_ARRAYS = ("tip_index", "u_low", "u_high", "V0", "W0", "R0", "B0", "y_s0", "u_s0", "q_nodes",
           "Z_nodes", "static_nmte")


def save_model(model, path, extra: dict | None = None) -> str:
    """Write a fitted model atomically to ``path``; returns the content hash."""
    meta = {"kind": MODEL_KIND, "format_version": MODEL_VERSION, "variant": model.variant,
            "settings": to_jsonable(model.get_params()), "robot": model.robot_,
            "robot_kwargs": to_jsonable(model.robot_kwargs_), "dt": model.dt_,
            "n_u": model.n_u_, "n_obs": model.n_obs_, "data_hash": model.data_hash_,
            "extra": to_jsonable(extra or {}), "info": {"fit_s": round(float(model.fit_s_), 3)}}
    arrays = {"tip_index": model.tip_index_, "u_low": model.u_low_, "u_high": model.u_high_,
              "V0": model.V0_, "W0": model.W0_, "R0": model.R0_, "B0": model.B0_,
              "y_s0": model.y_s0_, "u_s0": model.u_s0_, "q_nodes": model.q_nodes_,
              "Z_nodes": model.Z_nodes_, "static_nmte": model.static_nmte_}
    return atomic_write_npz(path, meta, arrays)


def expected_shapes(model, n_nodes: int) -> dict[str, tuple]:
    """The shape each array of ``model``'s file must have, for ``n_nodes`` static points
    (``model`` has its settings and robot facts set)."""
    p, d, n_u = model.n_obs_ * model.n_copies, model.dim, model.n_u_
    m_w, m_r = model.exps_w_.shape[0], model.exps_r_.shape[0]
    g = model.tip_index_.size if model.grid == "tip" else model.grid_dim
    per_node = {"V": p * d, "W": p * m_w, "R": d * m_r, "B": d * n_u, "B1": d * n_u,
                "u_s": n_u, "y_s": p}
    return {"tip_index": (model.tip_index_.size,), "u_low": (n_u,), "u_high": (n_u,),
            "V0": (p, d), "W0": (p, m_w), "R0": (d, m_r), "B0": (d, n_u), "y_s0": (p,),
            "u_s0": (n_u,), "q_nodes": (n_nodes, g),
            "Z_nodes": (n_nodes, sum(per_node[k] for k in model._keys)),
            "static_nmte": (n_nodes,)}


def load_model(path, classes: dict[str, type], expect: type | None = None):
    """Read a model file of any variant of ``classes`` (variant name -> model class; the
    models module passes its own, so this module imports no model code), or only of
    class ``expect``.

    Raises :class:`.fileio.SSMFileError` for a missing, corrupted or altered file, another
    kind, version or variant, missing settings or arrays, and any array whose shape does
    not fit the header's dimensions (say a W0 with a column missing).
    """
    meta, a = read_npz(path, MODEL_KIND, (MODEL_VERSION,))
    variant = meta.get("variant")
    klass = classes.get(variant)
    if klass is None:
        raise SSMFileError(f"{path}: unknown model variant {variant!r}")
    if expect is not None and klass is not expect:
        raise SSMFileError(f"{path}: holds a {variant!r} model, not {expect.variant!r} "
                           f"(use controllers.ssm.load_model to load any variant)")
    missing = [k for k in _ARRAYS if k not in a]
    if missing:
        raise SSMFileError(f"{path}: {variant} model file without the array(s) {missing}")
    try:
        model = klass(**meta["settings"])
        model._set_facts(meta["robot"], meta["robot_kwargs"], meta["dt"], meta["n_u"],
                         meta["n_obs"], a["tip_index"], a["u_low"], a["u_high"])
        if a["q_nodes"].ndim != 2:
            raise ValueError(f"q_nodes must be 2-D, got shape {a['q_nodes'].shape}")
        want = expected_shapes(model, a["q_nodes"].shape[0])
        bad = [f"{k} {a[k].shape} (expected {s})" for k, s in want.items() if a[k].shape != s]
        if bad:
            raise SSMFileError(
                f"{path}: {variant} model arrays do not fit the header (dim={model.dim}, "
                f"n_w={model.n_w}, n_r={model.n_r}, n_obs={model.n_obs_}, "
                f"n_copies={model.n_copies}, n_u={model.n_u_}): " + "; ".join(bad))
        if np.any((model.tip_index_ < 0) | (model.tip_index_ >= model.n_obs_)):
            raise ValueError(f"tip_index {model.tip_index_} outside 0..{model.n_obs_ - 1}")
        model.V0_, model.W0_, model.R0_, model.B0_ = a["V0"], a["W0"], a["R0"], a["B0"]
        model.y_s0_, model.u_s0_ = a["y_s0"], a["u_s0"]
        model.q_nodes_, model.Z_nodes_, model.static_nmte_ = a["q_nodes"], a["Z_nodes"], a["static_nmte"]
        model.data_hash_, model.fit_s_ = meta["data_hash"], meta.get("info", {}).get("fit_s", 0.0)
        model.file_meta_ = meta
        model._setup()
    except (KeyError, TypeError, ValueError) as e:
        if isinstance(e, SSMFileError):
            raise
        raise SSMFileError(f"{path}: inconsistent {variant} model file ({e})") from None
    return model


__all__ = ["MODEL_KIND", "MODEL_VERSION", "save_model", "load_model", "expected_shapes"]
