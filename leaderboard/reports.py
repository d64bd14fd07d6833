"""Tables: ``episodes.csv`` (one row per episode), ``leaderboard.csv`` (median and
interquartile range over seeds per cell) and ``leaderboard.md`` (a table per track, and
a table per robot of the generalisation grid).

The relative ISE of an episode is :func:`assm_gym.metrics.relative_ise` against the
episode of the same env, seed and noise of ``assm-mpc`` (``relative_ise``, the paper's
convention) and of ``zero-input`` (``relative_ise_zero``); NaN where that reference did
not run or failed.
"""
from __future__ import annotations

import csv
import io
import math

import numpy as np

from assm_gym.metrics import relative_ise

from .entries import RANDOM_ENVS, REFERENCE, ZERO

EPISODE_COLUMNS = [
    "controller", "family", "env_id", "seed", "noise", "noise_bound", "status", "error",
    "ise", "relative_ise", "relative_ise_zero", "normalised_ise", "rmse", "violation_ratio",
    "max_violation", "tube_fraction", "sync_tube_fraction", "solve_ms_median", "solve_ms_mean",
    "solve_ms_p95", "n_clipped", "diverged", "completed", "steps", "max_steps", "privileged",
    "training_budget", "wall_s"]
# where a run scores its own entries against the committed reference: each row's origin
SOURCE = "source"
REFERENCE_ROW, THIS_RUN = "reference", "this run"
# aggregated over seeds (median, q25, q75) where present
METRICS = ["ise", "relative_ise", "relative_ise_zero", "normalised_ise", "rmse",
           "violation_ratio", "max_violation", "tube_fraction", "sync_tube_fraction",
           "solve_ms_median", "solve_ms_mean", "solve_ms_p95", "n_clipped", "completed"]
CELL = ["env_id", "noise", "noise_bound", "controller", "family", "privileged",
        "training_budget", "n_seeds", "n_ok", "seeds", "errors"]
# the two tube fractions, one line each under every track table
TUBE_DEFINITIONS = (
    "Path tube: share of samples whose tip is within the tube radius of the nearest point "
    "of the whole track (the paper's; a tip at rest on the track scores 1).",
    "Time tube: share of samples whose tip is within the tube radius of the current target "
    "Gamma(t) (doing nothing cannot score well).")


def merged(rows) -> bool:
    """Whether any row or cell carries a source: reference rows merged beside this run's."""
    return any(SOURCE in r for r in rows)


def _cell(row) -> tuple:
    return row["env_id"], row["noise"], row["max_steps"]


def add_relative_ise(rows: list[dict]) -> list[dict]:
    """Add ``relative_ise`` (to the aSSM) and ``relative_ise_zero`` to every row, in place."""
    refs = {(name, _cell(r), r["seed"]): r["ise"] for r in rows for name in (REFERENCE, ZERO)
            if r["controller"] == name and r["status"] == "ok"}
    for r in rows:
        for column, name in (("relative_ise", REFERENCE), ("relative_ise_zero", ZERO)):
            ref = refs.get((name, _cell(r), r["seed"]))
            ok = r["status"] == "ok" and ref is not None and ref > 0
            r[column] = relative_ise(r["ise"], ref) if ok else math.nan
    return rows


def extra_metrics(rows: list[dict]) -> list[str]:
    """Numeric columns the harness's metrics carry beyond :data:`EPISODE_COLUMNS`
    (e.g. a controller's ``solver_failures`` or ``rejected`` counts)."""
    seen = {k for r in rows for k, v in r.items()
            if k not in EPISODE_COLUMNS and isinstance(v, (int, float)) and not isinstance(v, bool)}
    return sorted(seen)


def aggregate(rows: list[dict]) -> list[dict]:
    """One row per (env, noise, controller): median, q25 and q75 over the seeds whose
    episode finished (status ok) of every metric; ``n_ok`` of ``n_seeds``. Envs in the
    order of ``rows``, noise-free first, controllers by median ISE (failed ones last)."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["env_id"], r["noise"], r["controller"]), []).append(r)
    metrics = METRICS + extra_metrics(rows)
    cells = []
    for (env_id, noise, name), rs in groups.items():
        ok = [r for r in rs if r["status"] == "ok"]
        cell = {"env_id": env_id, "noise": noise, "noise_bound": rs[0]["noise_bound"],
                "controller": name, "family": rs[0]["family"], "privileged": rs[0]["privileged"],
                "training_budget": rs[0]["training_budget"], "n_seeds": len(rs), "n_ok": len(ok),
                "seeds": " ".join(str(x) for x in sorted({int(r["seed"]) for r in rs})),
                **({SOURCE: rs[0][SOURCE]} if SOURCE in rs[0] else {}),
                "errors": "; ".join(sorted({r["error"] for r in rs if r["error"]}))[:300]}
        for m in metrics:
            v = np.array([r.get(m, math.nan) for r in ok], dtype=float)
            v = v[np.isfinite(v)]
            q = np.percentile(v, [50, 25, 75]) if v.size else [math.nan] * 3
            cell.update({f"{m}_median": float(q[0]), f"{m}_q25": float(q[1]),
                         f"{m}_q75": float(q[2])})
        cells.append(cell)
    order = {env_id: i for i, env_id in enumerate(dict.fromkeys(r["env_id"] for r in rows))}
    cells.sort(key=lambda c: (order[c["env_id"]], c["noise"] != "none", _rank_key(c)))
    return cells


def _rank_key(cell) -> tuple:
    ise = cell["ise_median"]
    return (not math.isfinite(ise), ise if math.isfinite(ise) else 0.0, cell["controller"])


def generalisation_order(cells: list[dict]) -> list[dict]:
    """Cells ranked by the median over seeds of the ISE relative to the aSSM MPC's, then
    to zero input's, then the ISE (NaN last at each step)."""
    def key(c):
        return tuple(x for m in ("relative_ise_median", "relative_ise_zero_median", "ise_median")
                     for x in ((not math.isfinite(c[m])), c[m] if math.isfinite(c[m]) else 0.0)
                     ) + (c["controller"],)
    return sorted(cells, key=key)


def to_csv(rows: list[dict], columns: list[str]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({c: _csv_value(r.get(c, "")) for c in columns})
    return buf.getvalue()


def _csv_value(v):
    if isinstance(v, float):
        return repr(v)  # round-trips exactly
    return v


def episode_columns(rows: list[dict]) -> list[str]:
    mixed = [SOURCE] if merged(rows) else []
    return EPISODE_COLUMNS[:2] + mixed + EPISODE_COLUMNS[2:] + extra_metrics(rows)


def cell_columns(cells: list[dict]) -> list[str]:
    mixed = [SOURCE] if merged(cells) else []
    metric_cols = [k for k in (cells[0] if cells else {}) if k not in CELL and k != SOURCE]
    return CELL[:5] + mixed + CELL[5:] + metric_cols


def _num(v: float) -> str:
    if not math.isfinite(v):
        return "-"
    return f"{v:.3g}"


def _spread(cell, m: str) -> str:
    med, lo, hi = cell[f"{m}_median"], cell[f"{m}_q25"], cell[f"{m}_q75"]
    if not math.isfinite(med):
        return "-"
    if cell["n_ok"] < 2 or np.isclose(lo, hi, rtol=1e-9, atol=0):
        return _num(med)
    return f"{_num(med)} [{_num(lo)}, {_num(hi)}]"


UNITS = {"mm": "mm² s", "m": "m² s", "rad": "rad² s"}

PREAMBLE = ("Per track: median over seeds [interquartile range] of the finished episodes; "
            "ISE = integral of |z - Gamma|^2 dt; relative ISE against the aSSM MPC "
            "(`assm-mpc`, the paper's convention) and against zero input, episode by "
            "episode (same seed and noise); solve time of one `act()` in ms (median / 95th "
            "percentile per episode); violations: share of samples inside an obstacle and "
            "deepest penetration; path tube and time tube: the two tube fractions defined "
            "under each table (the tube widened by the noise bound); ok: finished episodes of "
            "those run. Privileged controllers read the simulator.")
GENERALISATION = ("Every entry on the test seeds of each robot's random-target env (a new "
                  "track per seed, none of them a track any setting was tuned or any agent "
                  "trained or selected on): median [interquartile range] over the seeds of "
                  "the ISE relative to the aSSM MPC's and to zero input's on the same seed, "
                  "ranked by the median relative to the aSSM; ok: finished episodes of "
                  "those run.")


def _figure_line(figures, env_id) -> list[str]:
    if not figures.get(env_id):
        return []
    return ["Figures: " + ", ".join(f"[{label}]({path})" for label, path in figures[env_id]), ""]


def _failures(cs) -> list[str]:
    failed = [f"- `{c['controller']}` failed: {c['errors']}" for c in cs if c["errors"]]
    return [""] + failed + ([""] if failed else [])


def _track_tables(env_id: str, cells: list[dict], u: str) -> list[str]:
    out = []
    mixed = merged(cells)
    for noise in dict.fromkeys(c["noise"] for c in cells if c["env_id"] == env_id):
        cs = [c for c in cells if c["env_id"] == env_id and c["noise"] == noise]
        bound = cs[0]["noise_bound"]
        out += ["Feedback noise: " + ("none" if noise == "none" else
                                      f"bounded Gaussian, bound {bound:g} {u} (the paper's)"), ""]
        out += ["| # | controller | " + ("row | " if mixed else "") + "ISE ["
                + UNITS.get(u, u + "² s") + "] | rel. aSSM | "
                "rel. zero | violation ratio | max violation [" + u + "] | path tube | "
                "time tube | solve ms median | solve ms p95 | privileged | training budget | ok |",
                "|---|---|" + ("---|" if mixed else "") + "---|---|---|---|---|---|---|---|---|---|---|---|"]
        for rank, c in enumerate(cs, 1):
            out.append("| " + " | ".join([
                str(rank) if c["n_ok"] else "-", f"`{c['controller']}`"]
                + ([c.get(SOURCE, THIS_RUN)] if mixed else []) + [_spread(c, "ise"),
                _spread(c, "relative_ise"), _spread(c, "relative_ise_zero"),
                _spread(c, "violation_ratio"), _spread(c, "max_violation"),
                _spread(c, "tube_fraction"), _spread(c, "sync_tube_fraction"),
                _spread(c, "solve_ms_median"),
                _spread(c, "solve_ms_p95"), "yes" if c["privileged"] else "no",
                c["training_budget"] or "-", f"{c['n_ok']}/{c['n_seeds']}"]) + " |")
        out += [""] + [f"{line}  " if i == 0 else line for i, line in enumerate(TUBE_DEFINITIONS)]
        out += _failures(cs)
    return out


def _seed_span(seeds: str) -> str:
    s = [int(x) for x in seeds.split()]
    return f"seeds {s[0]}-{s[-1]}" if s == list(range(s[0], s[-1] + 1)) and len(s) > 1 else \
        "seed" + ("s " if len(s) > 1 else " ") + ", ".join(map(str, s))


def _generalisation_table(env_id: str, cells: list[dict], u: str) -> list[str]:
    cs = generalisation_order([c for c in cells if c["env_id"] == env_id and c["noise"] == "none"])
    if not cs:
        return []
    robot = next((r for r, e in RANDOM_ENVS.items() if e == env_id), "robot")
    seeds = max((c["seeds"] for c in cs), key=lambda x: len(x.split()))
    mixed = merged(cells)
    out = [f"### {robot}: {env_id.split('/')[-1]}, {_seed_span(seeds)}", "",
           "| # | controller | " + ("row | " if mixed else "") + "rel. aSSM | rel. zero | ISE ["
           + UNITS.get(u, u + "² s") + "] | "
           "path tube | time tube | max violation [" + u + "] | solve ms median | privileged | ok |",
           "|---|---|" + ("---|" if mixed else "") + "---|---|---|---|---|---|---|---|---|"]
    for rank, c in enumerate(cs, 1):
        out.append("| " + " | ".join([
            str(rank) if c["n_ok"] else "-", f"`{c['controller']}`"]
            + ([c.get(SOURCE, THIS_RUN)] if mixed else []) + [_spread(c, "relative_ise"),
            _spread(c, "relative_ise_zero"), _spread(c, "ise"), _spread(c, "tube_fraction"),
            _spread(c, "sync_tube_fraction"),
            _spread(c, "max_violation"), _spread(c, "solve_ms_median"),
            "yes" if c["privileged"] else "no", f"{c['n_ok']}/{c['n_seeds']}"]) + " |")
    out += [""] + [f"{line}  " if i == 0 else line for i, line in enumerate(TUBE_DEFINITIONS)]
    return out + _failures(cs)


def to_markdown(cells: list[dict], units: dict[str, str], figures: dict[str, list[tuple[str, str]]],
                header: str = "", generalisation=()) -> str:
    """``leaderboard.md``: per track and noise level, the controllers ranked by median ISE;
    then, for the envs of ``generalisation`` (the robots' random-target envs), a table
    per robot ranked by the median relative ISE (:func:`generalisation_order`).

    ``units``: env id -> workspace units; ``figures``: env id -> (label, relative PNG path).
    """
    out = ["# assm-gym leaderboard", ""]
    if header:
        out += [header, ""]
    generalisation = set(generalisation)
    envs = list(dict.fromkeys(c["env_id"] for c in cells))
    tracks = [e for e in envs if e not in generalisation]
    if tracks:
        out += [PREAMBLE, ""]
    for env_id in tracks:
        out += [f"## {env_id.split('/')[-1]}", ""]
        out += _track_tables(env_id, cells, units.get(env_id, ""))
        out += _figure_line(figures, env_id)
    randoms = [e for e in envs if e in generalisation]
    if randoms:
        out += ["## Generalisation", "", GENERALISATION, ""]
    for env_id in randoms:
        out += _generalisation_table(env_id, cells, units.get(env_id, ""))
        out += _figure_line(figures, env_id)
    return "\n".join(out).rstrip() + "\n"
