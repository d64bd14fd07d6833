"""rgb_array frames of an episode: the workspace (track, tip path, obstacles) and the body.

Pure matplotlib (Agg canvas, no pyplot, no display). The static part (axes, ticks,
track, obstacles) is drawn once per task and cached; a frame restores it and draws
only the moving artists (blitting), so rendering stays well above 10 frames per second.
"""
from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PatchCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch


def _limits(points: np.ndarray, margin: float) -> tuple[np.ndarray, float]:
    c = (points.max(axis=0) + points.min(axis=0)) / 2
    return c, max(float(np.ptp(points, axis=0).max()), 1e-9) * margin


class Renderer:
    """Draws frames for a robot whose workspace has ``n_w`` coordinates in ``units``: a
    panel per workspace view (x-y and x-z for a 3-D tip, the two angles for the pendulum)
    and the body's side view, 3.2 x 3.2 inches each (``size`` overrides), with a legend
    of what each mark is below them."""

    def __init__(self, n_w: int, units: str, size=None, dpi: int = 80) -> None:
        self.views = [(0, 1), (0, 2)] if n_w == 3 else [(0, 1)]
        size = size or (3.2 * (len(self.views) + 1), 3.2)
        self.fig = Figure(figsize=size, dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        axes = self.fig.subplots(1, len(self.views) + 1)
        self.work_axes, self.body_ax = list(axes[:-1]), axes[-1]
        labels = "xyz" if n_w == 3 else [f"q{i + 1}" for i in range(n_w)]
        for ax, (i, j) in zip(self.work_axes, self.views):
            ax.set_xlabel(f"{labels[i]} [{units}]")
            ax.set_ylabel(f"{labels[j]} [{units}]")
        for ax in axes:
            ax.set_aspect("equal", adjustable="box")
        self.body_ax.set_title("body, side view (x-z)", fontsize=9)
        self._task = None
        self._moving = []

    def _setup(self, task, skeleton: list[np.ndarray], tube_radius: float) -> None:
        """Draw and cache the static background for ``task``: track, tube, obstacles."""
        for ax in self.work_axes + [self.body_ax]:
            for artist in list(ax.patches) + list(ax.lines) + list(ax.texts) + list(ax.collections):
                artist.remove()
        _, g = task.samples(2001)
        self._path, self._dot = [], []
        for ax, (i, j) in zip(self.work_axes, self.views):
            ax.add_collection(PatchCollection(  # the tube's projection: discs along the track
                [Circle((p[i], p[j]), tube_radius) for p in g[::10]],
                facecolor="0.6", edgecolor="none", alpha=0.04))
            ax.plot(g[:, i], g[:, j], "k--", lw=0.8)
            for s in task.obstacles:
                ax.add_patch(Circle((s.center[i], s.center[j]), s.radius, color="r", alpha=0.3))
            c, half = _limits(g[:, [i, j]], 0.7)
            ax.set_xlim(c[0] - half, c[0] + half)
            ax.set_ylim(c[1] - half, c[1] + half)
            self._path.append(ax.plot([], [], "C0-", lw=1.5, animated=True)[0])
            self._dot.append(ax.plot([], [], "C3o", ms=4, animated=True)[0])
        if skeleton:
            c, half = _limits(np.vstack(skeleton), 0.8)
            self.body_ax.set_xlim(c[0] - half, c[0] + half)
            self.body_ax.set_ylim(c[2] - half, c[2] + half)
        self._body = [self.body_ax.plot([], [], "C2-", lw=1.2, animated=True)[0] for _ in skeleton]
        self._clock = self.work_axes[0].text(0.02, 0.95, "", transform=self.work_axes[0].transAxes,
                                             fontsize=8, va="top", animated=True)
        for old in list(self.fig.legends):
            old.remove()
        marks = [(Line2D([], [], color="k", ls="--", lw=0.8), "target track"),
                 (Patch(facecolor="0.6", alpha=0.3), "tube"),
                 (Line2D([], [], color="C0", lw=1.5), "tip path"),
                 (Line2D([], [], color="C3", marker="o", ls="", ms=4), "target now")]
        if task.obstacles:
            marks.append((Patch(facecolor="r", alpha=0.3), "obstacle"))
        marks.append((Line2D([], [], color="C2", lw=1.2), "body"))
        self.fig.legend(*zip(*marks), loc="lower center", ncol=len(marks), fontsize=7,
                        frameon=False, handlelength=1.6, columnspacing=1.2)
        self.fig.tight_layout(rect=(0, 0.08, 1, 1))
        self.canvas.draw()
        self._background = self.canvas.copy_from_bbox(self.fig.bbox)
        self._task = task

    def draw(self, task, tips: np.ndarray, skeleton: list[np.ndarray], time: float,
             tube_radius: float) -> np.ndarray:
        """One frame as an ``H x W x 3`` uint8 array."""
        if task is not self._task or len(skeleton) != len(self._body):
            self._setup(task, skeleton, tube_radius)
        self.canvas.restore_region(self._background)
        target = task(time)
        for k, (i, j) in enumerate(self.views):
            self._path[k].set_data(tips[:, i], tips[:, j])
            self._dot[k].set_data([target[i]], [target[j]])
            self.work_axes[k].draw_artist(self._path[k])
            self.work_axes[k].draw_artist(self._dot[k])
        for line, p in zip(self._body, skeleton):
            line.set_data(p[:, 0], p[:, 2])
            self.body_ax.draw_artist(line)
        self._clock.set_text(f"t = {time:.2f} s")
        self.work_axes[0].draw_artist(self._clock)
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        self.fig.clear()
