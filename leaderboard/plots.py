"""The paper's figures as PNGs, per track: the tip paths with the target, obstacles and
tube (3-D view and top view for the 3-D tracks), z(t) for the 3-D trunk tracks, bars of
the relative ISE and a Pareto plot of mean solve time against ISE.

Each function returns PNG bytes (matplotlib's object API with the Agg canvas, no global
state), so the caller writes them atomically.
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


def colors(names) -> dict[str, str]:
    """A fixed colour per controller name (the same in every figure)."""
    palette = [f"C{i}" for i in range(10)] + ["tab:olive", "tab:cyan", "k", "navy", "maroon"]
    return {n: palette[i % len(palette)] for i, n in enumerate(sorted(set(names)))}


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
        ax.legend(fontsize=8, loc="best")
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
        ax.legend(fontsize=8, loc="best")
        ax = fig.add_subplot(1, 2, 2)
        top = 0.0
        for r in records:
            err = np.linalg.norm(r["tips"] - r["targets"], axis=1)
            top = max(top, float(err.max()))
            ax.semilogy(r["t"], np.maximum(err, 1e-12), color=palette[r["row"]["controller"]], lw=1.1)
        ax.set_ylim(bottom=1e-4 * max(top, tube))
        ax.axhline(tube, color="0.5", ls=":", label="tube radius")
        ax.set(xlabel="t [s]", ylabel=f"|z - Gamma| [{units}]", title="tracking error")
        ax.legend(fontsize=8)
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
    ax.legend(fontsize=8, ncol=2)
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
            ax.annotate(f"{med:.3g}", (i + (k - (len(noises) - 1) / 2) * width, med),
                        ha="center", va="bottom", fontsize=7)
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
    """Mean solve time of ``act()`` against ISE (medians over seeds), per controller."""
    fig = Figure(figsize=(6.5, 4.5))
    ax = fig.add_subplot()
    for c in cells:
        x, y = c["solve_ms_mean_median"], c["ise_median"]
        if not (_finite(x) and _finite(y)) or x <= 0 or y <= 0:
            continue
        marker = "o" if c["noise"] == "none" else "^"
        ax.scatter(x, y, color=palette[c["controller"]], marker=marker, s=45, zorder=3)
        noisy = c["noise"] != "none"  # labelled below its marker, the noise-free one above
        ax.annotate(c["controller"] + (" (noise)" if noisy else ""), (x, y),
                    xytext=(5, -11 if noisy else 4), textcoords="offset points", fontsize=8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.margins(0.15)
    ax.set(xlabel="mean solve time per step [ms]", ylabel=f"ISE [{units}² s]",
           title=f"{_short(env_id)}: accuracy against cost (lower left is better)")
    ax.grid(True, which="both", alpha=0.3)
    if any(c["noise"] != "none" for c in cells):
        ax.scatter([], [], color="0.4", marker="o", label="no noise")
        ax.scatter([], [], color="0.4", marker="^", label="the paper's feedback noise")
        ax.legend(fontsize=8, loc="best")
    return _png(fig)
