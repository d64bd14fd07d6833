"""The mismatch condition: every entry, its models learned on the nominal robot, on
drawn robots.

Each track runs :data:`DRAWS` robots per seed (default 3) drawn from :data:`RANGES`, the
robot's default ranges of its physical parameters (relative half-widths of uniform draws:
+-20% stiffness, +-10% mass or density, +-30% damping; docs/mismatch.md).
Draw k of seed s is the env's ``randomize=RANGES[robot]`` with ``options["robot_seed"] =
(s, k)``, so every entry meets the same K robots on a track; the track and its noise are
the nominal episode's. Without noise a fixed track gives the same episode for every seed,
so (like the nominal grid) the tracks run their first seed only: K episodes per entry and
track.

An episode's ``noise`` label is ``mismatch-k`` (``noise_bound`` 0); its drawn values are
the ``physical_<name>`` columns of ``episodes.csv``. The tables (:func:`markdown`): per
track, each entry's nominal ISE, its ISE under mismatch and the ratio of the two episode by
episode (same seed, draw over nominal), median [interquartile range] over the draws, ranked
by the median mismatched ISE; per robot, the median ratio of each family. The figure
(:func:`figure`): per track, each entry's nominal ISE against its mismatched ISE.
"""
from __future__ import annotations

import math

import numpy as np

from assm_gym.envs.registry import ENVS

from .reports import SOURCE, THIS_RUN, UNITS, merged

PREFIX = "mismatch-"
#: robot -> the default ranges (relative half-widths) of the mismatch condition; chosen as
#: documented in docs/mismatch.md on the training seeds of *-Random-v0
#: (benchmarks/mismatch_ranges.py), never on the evaluation tracks
RANGES: dict[str, dict[str, float]] = {
    "double_pendulum": {"m1": 0.1, "m2": 0.1, "damping": 0.3},
    "trunk": {"E": 0.2, "rho": 0.1, "damping": 0.3},
    "short_arm": {"E": 0.2, "rho": 0.1, "damping": 0.3},
    "long_arm": {"E": 0.2, "rho": 0.1, "damping": 0.3},
}
#: drawn robots per seed and track (docs/mismatch.md: 3 x 73 entry-track pairs = 219
#: episodes, about 10 min more of the full reference on 2 cores)
DRAWS = 3


def robot_of(env_id: str) -> str:
    return ENVS[env_id.split("/", 1)[1]][0]


def is_mismatch(noise: str) -> bool:
    return str(noise).startswith(PREFIX)


def jobs(entries, envs, seeds, draws: int = DRAWS, max_steps=None, step_limit_s=None) -> list:
    """The mismatch episodes: every entry on every env of ``envs`` it runs on (the tracks:
    random-target envs are left out), ``draws`` robots per seed; a fixed track runs its
    first seed only (every seed repeats its episode without noise)."""
    from .grid import Job, _randomized
    out = []
    for env_id in envs:
        if _randomized(env_id):
            continue
        spec = tuple(sorted(RANGES[robot_of(env_id)].items()))
        for entry in entries:
            if env_id not in entry.envs:
                continue
            for s in [int(s) for s in seeds][:1]:
                out += [Job(entry, env_id, s, f"{PREFIX}{k}", 0.0, max_steps, step_limit_s,
                            randomize=spec, robot_seed=(s, k)) for k in range(draws)]
    return out


def nominal_jobs(mismatch_jobs) -> list:
    """The nominal (noise-free) episodes the ratios need: each entry, track and seed of
    ``mismatch_jobs`` without the draws."""
    from .grid import Job
    return list(dict.fromkeys(Job(j.entry, j.env_id, j.seed, "none", 0.0, j.max_steps,
                                  j.step_limit_s) for j in mismatch_jobs))


def split(rows):
    """(nominal rows, mismatch rows) of a run's episode rows."""
    return ([r for r in rows if not is_mismatch(r["noise"])],
            [r for r in rows if is_mismatch(r["noise"])])


def _q(v):
    v = np.asarray([x for x in v if math.isfinite(x)], float)
    return tuple(np.percentile(v, [50, 25, 75])) if v.size else (math.nan,) * 3


def cells(rows) -> list[dict]:
    """One cell per (track, entry) with mismatch episodes: the nominal ISE (seed median),
    the mismatched ISE and the ratio (draw over nominal, same seed) as (median, q25,
    q75) over the draws, the draws run and finished, and the drawn values' spread. Ranked
    per track by the median mismatched ISE (failed entries last)."""
    nominal = {(r["controller"], r["env_id"], r["seed"], r["max_steps"]): r for r in rows
               if r["noise"] == "none" and r["status"] == "ok"}
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        if is_mismatch(r["noise"]):
            groups.setdefault((r["env_id"], r["controller"]), []).append(r)
    out = []
    for (env_id, name), rs in groups.items():
        ok = [r for r in rs if r["status"] == "ok"]
        nom = [nominal.get((name, env_id, r["seed"], r["max_steps"])) for r in rs]
        ratios = [r["ise"] / n["ise"] for r, n in zip(rs, nom)
                  if r["status"] == "ok" and n is not None and n["ise"] > 0]
        out.append({"env_id": env_id, "controller": name, "family": rs[0]["family"],
                    **({SOURCE: rs[0][SOURCE]} if SOURCE in rs[0] else {}),
                    "privileged": rs[0]["privileged"], "n_draws": len(rs), "n_ok": len(ok),
                    "nominal_ise": _q([n["ise"] for n in nom if n is not None])[0],
                    "ise": _q([r["ise"] for r in ok]), "ratio": _q(ratios),
                    "errors": "; ".join(sorted({r["error"] for r in rs if r["error"]}))[:300]})
    order = {e: i for i, e in enumerate(dict.fromkeys(r["env_id"] for r in rows))}
    out.sort(key=lambda c: (order[c["env_id"]], not math.isfinite(c["ise"][0]),
                            c["ise"][0] if math.isfinite(c["ise"][0]) else 0.0, c["controller"]))
    return out


def family_growth(cs) -> dict[str, dict[str, tuple]]:
    """robot -> family -> (median, q25, q75) of the family's cells' median ratios over the
    robot's tracks: each entry on each track counts once (on a robot with one track, the
    spread is over the family's entries)."""
    out: dict[str, dict[str, list]] = {}
    for c in cs:
        if math.isfinite(c["ratio"][0]):
            out.setdefault(robot_of(c["env_id"]), {}).setdefault(c["family"], []).append(c["ratio"][0])
    return {r: {f: _q(v) for f, v in fs.items()} for r, fs in out.items()}


def _num(v) -> str:
    return "-" if not math.isfinite(v) else f"{v:.3g}"


def _spread(q, n_ok) -> str:
    med, lo, hi = q
    if not math.isfinite(med):
        return "-"
    if n_ok < 2 or np.isclose(lo, hi, rtol=1e-9, atol=0):
        return _num(med)
    return f"{_num(med)} [{_num(lo)}, {_num(hi)}]"


def _ranges_text(robot: str) -> str:
    return ", ".join(f"{k} +-{100 * v:g}%" for k, v in RANGES[robot].items())


def markdown(cs, units: dict[str, str], figures: dict[str, str]) -> str:
    """The ``## Mismatch`` section of leaderboard.md (empty without mismatch cells)."""
    if not cs:
        return ""
    mixed = merged(cs)
    out = ["## Mismatch", "",
           "Every entry with its models learned on the nominal robot, on drawn robots: per "
           "track K robots drawn uniformly from the robot's default ranges (relative "
           "half-widths about the nominal values; `leaderboard/mismatch.py`, "
           "docs/mismatch.md), the same K for every entry, no feedback noise. ISE under "
           "mismatch and its ratio to the same entry's nominal ISE on the same seed: median "
           "[interquartile range] over the draws; ranked by the median mismatched ISE. "
           "Privileged controllers read the drawn simulator.", ""]
    for env_id in dict.fromkeys(c["env_id"] for c in cs):
        rows = [c for c in cs if c["env_id"] == env_id]
        u = UNITS.get(units.get(env_id, ""), units.get(env_id, "") + "² s")
        robot = robot_of(env_id)
        out += [f"### {env_id.split('/')[-1]} ({_ranges_text(robot)}; "
                f"{max(c['n_draws'] for c in rows)} draws)", "",
                f"| # | controller | " + ("row | " if mixed else "") + f"nominal ISE [{u}] | "
                f"ISE under mismatch [{u}] | ratio to nominal | family | privileged | ok |",
                "|---|---|" + ("---|" if mixed else "") + "---|---|---|---|---|---|"]
        for rank, c in enumerate(rows, 1):
            out.append("| " + " | ".join([
                str(rank) if c["n_ok"] else "-", f"`{c['controller']}`"]
                + ([c.get(SOURCE, THIS_RUN)] if mixed else []) + [_num(c["nominal_ise"]),
                _spread(c["ise"], c["n_ok"]), _spread(c["ratio"], c["n_ok"]), c["family"],
                "yes" if c["privileged"] else "no", f"{c['n_ok']}/{c['n_draws']}"]) + " |")
        failed = [f"- `{c['controller']}` failed: {c['errors']}" for c in rows if c["errors"]]
        out += ([""] + failed if failed else []) + [""]
        if env_id in figures:
            out += [f"Figure: [nominal against mismatched ISE]({figures[env_id]})", ""]
    growth = family_growth(cs)
    if growth:
        fams = list(dict.fromkeys(f for g in growth.values() for f in g))
        out += ["### Growth of the ISE under mismatch per robot and family", "",
                "Median [interquartile range] of each entry's median ratio of mismatched to "
                "nominal ISE, over the robot's tracks and the family's entries (each entry on "
                "each track once).", "",
                "| robot | " + " | ".join(fams) + " |", "|---|" + "---|" * len(fams)]
        for robot, g in growth.items():
            out.append(f"| {robot} | " + " | ".join(
                _spread(g[f], 2) if f in g else "-" for f in fams) + " |")
        out.append("")
    return "\n".join(out)


def figure(env_id: str, cs, palette: dict[str, str], units: str) -> bytes:
    """Each entry's nominal ISE (x) against its ISE under mismatch (y: median, bars the
    interquartile range over the draws), log-log, with the diagonal: above it the drawn
    robots cost the entry accuracy."""
    from matplotlib.figure import Figure

    from .plots import _legend_right, _png
    fig = Figure(figsize=(8.0, 4.8))
    ax = fig.add_subplot()
    lo, hi = math.inf, 0.0
    for c in cs:
        x, (y, q25, q75) = c["nominal_ise"], c["ise"]
        if not (math.isfinite(x) and math.isfinite(y)) or x <= 0 or y <= 0:
            continue
        ax.errorbar([x], [y], yerr=[[y - q25], [q75 - y]], fmt="o", color=palette[c["controller"]],
                    ms=7, capsize=3, zorder=3, label=c["controller"])
        lo, hi = min(lo, x, q25), max(hi, x, q75)
    if hi > 0:
        span = np.array([lo / 2, hi * 2])
        ax.plot(span, span, color="k", lw=0.8, ls=":", label="mismatched = nominal")
        ax.set_xscale("log")
        ax.set_yscale("log")
    ax.set(xlabel=f"nominal ISE [{units}² s]", ylabel=f"ISE under mismatch [{units}² s]",
           title=f"{env_id.split('/')[-1]}: drawn robots ({_ranges_text(robot_of(env_id))})")
    ax.grid(True, which="both", alpha=0.3)
    _legend_right(ax)
    return _png(fig)


def outputs(rows, units: dict[str, str], palette: dict[str, str]) -> tuple[dict[str, bytes], str]:
    """(files: ``mismatch.csv`` and ``figures/<track>-mismatch.png``, the markdown
    section) of a run's episode rows; nothing without mismatch episodes."""
    cs = cells(rows)
    if not cs:
        return {}, ""
    files, links = {}, {}
    for env_id in dict.fromkeys(c["env_id"] for c in cs):
        path = f"figures/{env_id.split('/')[-1]}-mismatch.png"
        files[path] = figure(env_id, [c for c in cs if c["env_id"] == env_id], palette,
                             units.get(env_id, ""))
        links[env_id] = path
    mixed = merged(cs)
    lines = ["env_id,controller," + ("source," if mixed else "") + "family,privileged,n_draws,"
             "n_ok,nominal_ise,ise_median,ise_q25,ise_q75,ratio_median,ratio_q25,ratio_q75"]
    for c in cs:
        lines.append(",".join([c["env_id"], c["controller"]]
                              + ([c.get(SOURCE, THIS_RUN)] if mixed else [])
                              + [c["family"], str(c["privileged"]),
                               str(c["n_draws"]), str(c["n_ok"]), repr(float(c["nominal_ise"])),
                               *(repr(float(v)) for v in c["ise"]),
                               *(repr(float(v)) for v in c["ratio"])]))
    files["mismatch.csv"] = ("\n".join(lines) + "\n").encode()
    return files, markdown(cs, units, links)
