"""The paper's figures as PNGs, per track: the tip paths with the target, obstacles and
tube (3-D view and top view for the 3-D tracks), z(t) for the 3-D trunk tracks, bars of
the relative ISE, a Pareto plot of the median solve time against ISE (the tables'
statistics) and, per robot of the generalisation grid, boxes of the relative ISE over
the test seeds.

Each function returns PNG bytes (matplotlib's object API with the Agg canvas, no global
state), so the caller writes them atomically. Every controller has one colour in every
figure (:func:`colors`); legends sit outside the axes, points carry no text beside
them and the bars' value labels stand vertically, so no label overlaps another.
"""
from __future__ import annotations

import io
import math

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PatchCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from matplotlib.ticker import MaxNLocator

TUBE = "0.85"
OBSTACLE = "tab:red"


# distinct colours: matplotlib's ten, then five darker ones (none black: the target is)
PALETTE = ("C0", "C1", "C2", "C3", "C4", "C5", "C6", "C7", "C8", "C9",
           "#393b79", "#8c6d31", "#843c39", "#7b4173", "#637939")


def colors(names, known=()) -> dict[str, str]:
    """A fixed colour per controller name: a name of ``known`` (the entries' table order)
    gets the colour of its place there, in every figure of every run; other names get
    the colours after those, in sorted order."""
    known = list(dict.fromkeys(known))
    order = known + sorted(set(names) - set(known))
    return {n: PALETTE[i % len(PALETTE)] for i, n in enumerate(order)}


def _legend_right(ax, **kw) -> None:
    """The axes' legend outside, right of the axes (it never covers the data)."""
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0, **kw)


def _png(fig: Figure) -> bytes:
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    return buf.getvalue()


def _short(env_id: str) -> str:
    return env_id.split("/")[-1]


def _tube_disks(ax, track: np.ndarray, radius: float, i: int, j: int) -> None:
    """The tube's projection onto the (i, j) plane: the union of disks of its radius."""
    step = max(1, len(track) // 400)
    disks = [Circle((p[i], p[j]), radius) for p in track[::step]]
    ax.add_collection(PatchCollection(disks, facecolor=TUBE, edgecolor="none", zorder=0))


def _tube_surface(ax, track: np.ndarray, radius: float) -> None:
    """A tube of ``radius`` about a 3-D track, with parallel-transported normals."""
    pts = track[:: max(1, len(track) // 300)]
    tangent = np.gradient(pts, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    normal = np.cross(tangent[0], [0.0, 0.0, 1.0] if abs(tangent[0][2]) < 0.9 else [1.0, 0.0, 0.0])
    normals = []
    for t in tangent:
        normal = normal - np.dot(normal, t) * t
        normal /= max(np.linalg.norm(normal), 1e-12)
        normals.append(normal)
    n = np.array(normals)
    b = np.cross(tangent, n)
    phi = np.linspace(0, 2 * np.pi, 17)
    surf = (pts[:, None, :] + radius * (np.cos(phi)[None, :, None] * n[:, None, :]
                                        + np.sin(phi)[None, :, None] * b[:, None, :]))
    ax.plot_surface(surf[..., 0], surf[..., 1], surf[..., 2], color="0.6", alpha=0.12,
                    linewidth=0, shade=False)


def _sphere(ax, center, radius) -> None:
    u, v = np.mgrid[0:2 * np.pi:24j, 0:np.pi:12j]
    ax.plot_surface(center[0] + radius * np.cos(u) * np.sin(v),
                    center[1] + radius * np.sin(u) * np.sin(v),
                    center[2] + radius * np.cos(v), color=OBSTACLE, alpha=0.45, linewidth=0)


def paths(env_id: str, noise: str, records: list[dict], palette: dict[str, str]) -> bytes:
    """Target (dashed), tube (grey), obstacles (red) and each controller's tip path
    (its lowest seed). 3-D tracks: a 3-D view and the x-y view; 2-D: the path and the
    tracking error over time."""
    task, tube = records[0]["task"], records[0]["tube_radius"]
    units = task.units
    _, track = task.samples(4001)
    w = track.shape[1]
    fig = Figure(figsize=(13, 5.4))
    fig.subplots_adjust(wspace=0.35)
    title = f"{_short(env_id)}: tip paths" + ("" if noise == "none" else f" (feedback noise: {noise})")
    fig.suptitle(title)
    if w == 3:
        ax3 = fig.add_subplot(1, 2, 1, projection="3d")
        _tube_surface(ax3, track, tube)
        for s in task.obstacles:
            _sphere(ax3, s.center, s.radius)
        ax3.plot(*track.T, "k--", lw=1.2, label="target")
        for r in records:
            ax3.plot(*r["tips"].T, color=palette[r["row"]["controller"]], lw=1.3,
                     label=r["row"]["controller"])
            ax3.scatter(*r["tips"][-1], color=palette[r["row"]["controller"]], s=10)
        span = np.ptp(np.vstack([track] + [r["tips"] for r in records]), axis=0)
        ax3.set_box_aspect(np.maximum(span, 0.3 * span.max()))
        for k, set_label in enumerate((ax3.set_xlabel, ax3.set_ylabel, ax3.set_zlabel)):
            set_label(f"{'xyz'[k]} [{units}]", labelpad=8)
        ax3.set_title("3-D view")
        for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
            axis.set_major_locator(MaxNLocator(4))
        ax3.view_init(elev=28, azim=-60)
        ax = fig.add_subplot(1, 2, 2)
        _tube_disks(ax, track, tube, 0, 1)
        for s in task.obstacles:
            ax.add_patch(Circle(s.center[:2], s.radius, color=OBSTACLE, alpha=0.45, zorder=1))
        ax.plot(track[:, 0], track[:, 1], "k--", lw=1.2, label="target")
        for r in records:
            ax.plot(r["tips"][:, 0], r["tips"][:, 1], color=palette[r["row"]["controller"]], lw=1.3,
                    label=r["row"]["controller"])
            ax.plot(*r["tips"][-1, :2], "o", color=palette[r["row"]["controller"]], ms=3)
        ax.set(xlabel=f"x [{units}]", ylabel=f"y [{units}]", title="top view (x-y)")
        ax.set_aspect("equal", adjustable="datalim")
        _legend_right(ax)
    else:
        ax = fig.add_subplot(1, 2, 1)
        _tube_disks(ax, track, tube, 0, 1)
        ax.plot(track[:, 0], track[:, 1], "k--", lw=1.2, label="target")
        for r in records:
            ax.plot(r["tips"][:, 0], r["tips"][:, 1], color=palette[r["row"]["controller"]], lw=1.3,
                    label=r["row"]["controller"])
            ax.plot(*r["tips"][-1, :2], "o", color=palette[r["row"]["controller"]], ms=3)
        ax.set(xlabel=f"$w_1$ [{units}]", ylabel=f"$w_2$ [{units}]")
        ax.set_aspect("equal", adjustable="datalim")
        ax = fig.add_subplot(1, 2, 2)
        top = 0.0
        for r in records:
            err = np.linalg.norm(r["tips"] - r["targets"], axis=1)
            top = max(top, float(err.max()))
            ax.semilogy(r["t"], np.maximum(err, 1e-12), color=palette[r["row"]["controller"]], lw=1.1)
        ax.set_ylim(bottom=1e-4 * max(top, tube))
        ax.axhline(tube, color="0.5", ls=":", label="tube radius")
        ax.set(xlabel="t [s]", ylabel=f"|z - Gamma| [{units}]", title="tracking error")
        handles = fig.axes[0].get_legend_handles_labels()
        extra = ax.get_legend_handles_labels()
        ax.legend(handles[0] + extra[0], handles[1] + extra[1], fontsize=8, loc="upper left",
                  bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    return _png(fig)


def z_of_t(env_id: str, noise: str, records: list[dict], palette: dict[str, str]) -> bytes:
    """The tip height z(t) against the target's, per controller (its lowest seed)."""
    task = records[0]["task"]
    fig = Figure(figsize=(9, 3.6))
    ax = fig.add_subplot()
    t = np.linspace(0, task.duration, 2001)
    ax.plot(t, task(t)[:, 2], "k--", lw=1.4, label="target", zorder=5)
    for r in records:
        ax.plot(r["t"], r["tips"][:, 2], color=palette[r["row"]["controller"]], lw=1.2,
                label=r["row"]["controller"])
    ax.set(xlabel="t [s]", ylabel=f"z [{task.units}]",
           title=f"{_short(env_id)}: z(t)" + ("" if noise == "none" else f" (noise: {noise})"))
    _legend_right(ax)
    return _png(fig)


def _finite(v) -> bool:
    return v is not None and math.isfinite(v)


def relative_bars(env_id: str, cells: list[dict], palette: dict[str, str]) -> bytes:
    """Median relative ISE per controller (bars; whiskers: interquartile range), one bar
    per noise level, against the aSSM where it ran, else against zero input."""
    assm = any(_finite(c["relative_ise_median"]) for c in cells)
    column = "relative_ise" if assm else "relative_ise_zero"
    names = list(dict.fromkeys(c["controller"] for c in cells if c["noise"] == "none")
                 ) or list(dict.fromkeys(c["controller"] for c in cells))
    names += [c["controller"] for c in cells if c["controller"] not in names]
    noises = list(dict.fromkeys(c["noise"] for c in cells))
    fig = Figure(figsize=(max(5.0, 1.1 * len(names) + 2), 4))
    ax = fig.add_subplot()
    width = 0.8 / len(noises)
    for k, noise in enumerate(noises):
        for i, name in enumerate(names):
            c = next((c for c in cells if c["controller"] == name and c["noise"] == noise), None)
            if c is None or not _finite(c[f"{column}_median"]):
                continue
            med, lo, hi = (c[f"{column}_{q}"] for q in ("median", "q25", "q75"))
            ax.bar(i + (k - (len(noises) - 1) / 2) * width, med, width * 0.95,
                   yerr=[[med - lo], [hi - med]], capsize=3, color=palette[name],
                   hatch="//" if noise != "none" else None, edgecolor="k", lw=0.5)
            # vertical, above the bar's whisker: neighbouring labels cannot overlap
            ax.annotate(f"{med:.3g}", (i + (k - (len(noises) - 1) / 2) * width, hi),
                        xytext=(0, 3), textcoords="offset points", ha="center", va="bottom",
                        rotation=90, fontsize=7)
    ax.axhline(1.0, color="k", lw=0.8, ls=":")
    values = [c[f"{column}_median"] for c in cells if _finite(c[f"{column}_median"])]
    if values and min(values) > 0 and max(values) / min(values) > 20:
        ax.set_yscale("log")
    ax.set_xticks(range(len(names)), names, rotation=25, ha="right")
    ref = "aSSM MPC" if column == "relative_ise" else "zero input"
    ax.set_ylabel(f"ISE / ISE of {ref}")
    hatched = " (hatched: the paper's feedback noise)" if len(noises) > 1 else ""
    ax.set_title(f"{_short(env_id)}: relative ISE{hatched}", fontsize=10)
    return _png(fig)


def pareto(env_id: str, cells: list[dict], palette: dict[str, str], units: str) -> bytes:
    """Median solve time of ``act()`` against ISE per controller: per episode the median
    over its steps, then the median over seeds, as the tables give both. Each controller
    is one colour, named in the legend (no labels beside the points)."""
    fig = Figure(figsize=(8.0, 4.5))
    ax = fig.add_subplot()
    named = set()
    for c in cells:
        x, y = c["solve_ms_median_median"], c["ise_median"]
        if not (_finite(x) and _finite(y)) or x <= 0 or y <= 0:
            continue
        name = c["controller"]
        marker = "o" if c["noise"] == "none" else "^"
        ax.scatter(x, y, color=palette[name], marker=marker, s=45, zorder=3,
                   label=None if name in named else name)
        named.add(name)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.margins(0.15)
    ax.set(xlabel="median solve time per step [ms]", ylabel=f"ISE [{units}² s]",
           title=f"{_short(env_id)}: accuracy against cost (lower left is better)")
    ax.grid(True, which="both", alpha=0.3)
    if any(c["noise"] != "none" for c in cells):
        ax.scatter([], [], color="0.4", marker="o", label="(o) no noise")
        ax.scatter([], [], color="0.4", marker="^", label="(^) the paper's feedback noise")
    if named:
        _legend_right(ax)
    return _png(fig)


def generalisation_box(env_id: str, rows: list[dict], names: list[str],
                       palette: dict[str, str]) -> bytes:
    """Per controller (in the order of ``names``), a box of its ISE relative to the aSSM
    MPC's and to zero input's on the same seed over the test seeds (median line,
    interquartile box, whiskers to the extremes, every seed a dot); log scale."""
    fig = Figure(figsize=(max(7.0, 0.9 * len(names) + 3), 4.6))
    seeds = sorted({int(r["seed"]) for r in rows})
    span = (f"seeds {seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else f"seed {seeds[0]}") if seeds else ""
    n = f"{len(seeds)} test track" + ("s" if len(seeds) != 1 else "")
    fig.suptitle(f"{_short(env_id)}: generalisation over {n} ({span})")
    for k, (column, ref) in enumerate((("relative_ise", "aSSM MPC"),
                                       ("relative_ise_zero", "zero input"))):
        ax = fig.add_subplot(1, 2, k + 1)
        data, shown = [], []
        for name in names:
            v = np.array([r[column] for r in rows if r["controller"] == name], dtype=float)
            v = v[np.isfinite(v) & (v > 0)]
            if v.size:
                data.append(v)
                shown.append(name)
        if data:
            boxes = ax.boxplot(data, whis=(0, 100), patch_artist=True, widths=0.6,
                               medianprops={"color": "k"})
            for patch, name in zip(boxes["boxes"], shown):
                patch.set(facecolor=palette[name], alpha=0.6)
            for i, (v, name) in enumerate(zip(data, shown), 1):
                jitter = np.linspace(-0.12, 0.12, v.size) if v.size > 1 else np.zeros(1)
                ax.scatter(i + jitter, v, color=palette[name], edgecolor="k", lw=0.4, s=14,
                           zorder=3)
            ax.set_yscale("log")
            ax.set_xticks(range(1, len(shown) + 1), shown, rotation=35, ha="right", fontsize=8)
        ax.axhline(1.0, color="k", lw=0.8, ls=":")
        ax.set(ylabel=f"ISE / ISE of {ref} (same seed)", title=f"relative to {ref}")
        ax.grid(True, axis="y", which="both", alpha=0.3)
    fig.subplots_adjust(wspace=0.45)  # room for the right panel's y label
    return _png(fig)
