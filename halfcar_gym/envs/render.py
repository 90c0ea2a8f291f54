"""Side view of the half car on its road, drawn with matplotlib (Agg off screen).

The view moves with the car (travel to the right): the body, the two wheels with their
suspension springs and dampers, the road from the rear wheel to the end of the stored road
ahead, and the preview window with the previewed road points.  Vertical displacements of the
body, wheels and road are exaggerated by :data:`VERTICAL_SCALE`; the drawn sizes of the body and
wheels are illustrative only (the model has point masses).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["HalfCarRenderer", "VERTICAL_SCALE"]

#: Exaggeration of the vertical displacements in the drawing.
VERTICAL_SCALE = 5.0

_WHEEL_R = 0.32         # drawn wheel radius [m]
_SUSP = 0.75            # drawn static distance wheel centre -> body floor [m]
_BODY_H = 0.75          # drawn body height [m]
_OVERHANG = (0.55, 0.65)   # body beyond the rear / front axle [m]
_SKY = "#f4f7fb"
_GROUND = "#b59b7c"
_ROAD = "#4a3b2a"
_BODY = "#c8383a"
_PREVIEW = "#2b6cb0"


class HalfCarRenderer:
    """Draws scenes from :meth:`halfcar_gym.envs.core.HalfCarCore.scene`.

    :param mode: "rgb_array" (return the frame) or "human" (show it in a pyplot window).
    :param fps: frames per second of "human" mode.
    :param size: frame size (width, height) [pixels].
    """

    def __init__(self, mode: str = "rgb_array", fps: float = 50.0, size: tuple[int, int] = (800, 320)):
        try:
            from matplotlib.figure import Figure
        except ImportError as exc:    # pragma: no cover - matplotlib is a dependency
            from gymnasium.error import DependencyNotInstalled
            raise DependencyNotInstalled('matplotlib is not installed, run `pip install matplotlib`') from exc
        self.mode = mode
        self.fps = float(fps)
        dpi = 100
        figsize = (size[0] / dpi, size[1] / dpi)
        if mode == "human":
            import matplotlib.pyplot as plt
            self._plt = plt
            self.fig = plt.figure(figsize=figsize, dpi=dpi)
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            self._plt = None
            self.fig = Figure(figsize=figsize, dpi=dpi)
            FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes((0.0, 0.0, 1.0, 1.0))

    def draw(self, scene: dict[str, Any]) -> np.ndarray | None:
        """Draw one scene; returns an (H, W, 3) uint8 array ("rgb_array") or None ("human")."""
        ax = self.ax
        ax.clear()
        ax.set_axis_off()
        k = VERTICAL_SCALE
        a, b = scene["a"], scene["b"]
        x = scene["state"]
        yc, th, yf, yr = x[0], x[2], x[4], x[6]
        prev_x, prev_h = scene["preview_x"], scene["preview_h"]
        road_x = a + scene["road_x"]
        road_h = k * scene["road_h"]
        x_lo = -b - _OVERHANG[0] - 0.5
        x_hi = max(road_x[-1], a + _OVERHANG[1] + 1.0)
        width = x_hi - x_lo
        height = width * self.fig.get_figheight() / self.fig.get_figwidth()
        y_lo = -0.35 * height
        ax.set_xlim(x_lo, x_hi)
        ax.set_ylim(y_lo, y_lo + height)
        ax.set_aspect("equal")
        ax.add_patch(_rect(x_lo, y_lo, width, height, _SKY, z=0))

        # road: the stored profile; left of it (behind the stored history) a plain ground band
        ax.fill_between(road_x, road_h, y_lo, color=_GROUND, zorder=1, lw=0)
        ax.plot(road_x, road_h, color=_ROAD, lw=1.6, zorder=2)
        ax.fill_between([x_lo, road_x[0]], [road_h[0], road_h[0]], y_lo, color=_GROUND, alpha=0.45,
                        zorder=1, lw=0)

        # preview window and previewed points
        if len(prev_x):
            x0, x1 = a, a + prev_x[-1]
            ax.axvspan(x0, x1, color=_PREVIEW, alpha=0.10, zorder=1, lw=0)
            ax.plot([x0, x0], [y_lo, y_lo + height], color=_PREVIEW, lw=0.8, ls="--", zorder=1)
            ax.plot([x1, x1], [y_lo, y_lo + height], color=_PREVIEW, lw=0.8, ls="--", zorder=1)
            ax.plot(a + prev_x, k * prev_h, "o", ms=5, color=_PREVIEW, mec="white", mew=0.8, zorder=6)
            ax.text(0.5 * (x0 + x1), y_lo + 0.93 * height, f"preview {prev_x[-1]:g} m",
                    color=_PREVIEW, ha="center", va="top", fontsize=10, zorder=7)

        # wheels, suspensions, body
        body_floor = _WHEEL_R + _SUSP
        phi = k * th                                       # drawn pitch, nose up positive
        cphi, sphi = math.cos(phi), math.sin(phi)
        cg = np.array([0.0, body_floor + 0.5 * _BODY_H + k * yc])

        def body_point(px, py):   # body-fixed point relative to the c.g. -> drawing coordinates
            return cg + np.array([px * cphi - py * sphi, px * sphi + py * cphi])

        applied = scene["applied"]
        semi = scene["model"] == "semi-active"
        umax = scene["applied_max"]
        for xw, yw, u, um in ((a, yf, applied[0], umax[0]), (-b, yr, applied[1], umax[1])):
            wc = np.array([xw, _WHEEL_R + k * yw])
            top = body_point(xw, -0.5 * _BODY_H)
            ax.add_patch(_circle(wc, _WHEEL_R, "#222222", z=3))
            ax.add_patch(_circle(wc, 0.55 * _WHEEL_R, "#9aa3ad", z=3))
            _spring(ax, wc + [-0.10, 0.0], top + [-0.10, 0.0])
            _damper(ax, wc + [0.11, 0.0], top + [0.11, 0.0], abs(u) / um)
            ax.add_patch(_circle(wc, 0.16 * _WHEEL_R, "#222222", z=5))
        h = 0.5 * _BODY_H
        corners = [body_point(px, py) for px, py in (
            (-b - _OVERHANG[0], -h), (a + _OVERHANG[1], -h), (a + _OVERHANG[1], -0.1 * h),
            (a - 0.35, 0.0), (a - 0.95, h), (-b + 0.35, h), (-b - _OVERHANG[0], 0.05 * h))]
        from matplotlib.patches import Polygon
        ax.add_patch(Polygon(corners, closed=True, fc=_BODY, ec="#5a1214", lw=1.5, zorder=4))
        ax.plot(*cg, marker="+", color="white", ms=9, mew=1.8, zorder=6)

        # annotations
        if semi:
            act = f"I_f = {applied[0]:.2f} A   I_r = {applied[1]:.2f} A"
        else:
            act = f"u_f = {applied[0]:+.0f} N   u_r = {applied[1]:+.0f} N"
        status = "   DIVERGED" if scene["diverged"] else ""
        ax.text(x_lo + 0.02 * width, y_lo + 0.97 * height,
                f"V = {scene['speed']:.1f} m/s   t = {scene['time']:.2f} s   {act}{status}",
                ha="left", va="top", fontsize=10, color="#222222", zorder=7)
        ax.text(x_lo + 0.02 * width, y_lo + 0.03 * height, f"vertical motion x{k:g}",
                ha="left", va="bottom", fontsize=8, color="#f4f4f4", zorder=7)
        ax.annotate("", xy=(x_hi - 0.03 * width, y_lo + 0.80 * height),
                    xytext=(x_hi - 0.12 * width, y_lo + 0.80 * height),
                    arrowprops={"arrowstyle": "->", "color": "#555555", "lw": 1.5}, zorder=7)

        if self.mode == "human":
            self.fig.canvas.draw_idle()
            self._plt.pause(1.0 / self.fps)
            return None
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        """Release the figure."""
        if self._plt is not None:
            self._plt.close(self.fig)


def _rect(x, y, w, h, color, z):
    from matplotlib.patches import Rectangle
    return Rectangle((x, y), w, h, color=color, zorder=z, lw=0)


def _circle(c, r, color, z):
    from matplotlib.patches import Circle
    return Circle(tuple(c), r, color=color, zorder=z)


def _spring(ax, p0, p1, turns: int = 6, width: float = 0.07) -> None:
    """Zig-zag coil spring from p0 to p1."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    length = float(np.hypot(*d)) or 1e-9
    t = d / length
    nrm = np.array([-t[1], t[0]])
    s = np.linspace(0.0, 1.0, 2 * turns + 3)
    off = np.zeros_like(s)
    off[1:-1] = width * np.where(np.arange(1, s.size - 1) % 2, 1.0, -1.0)
    off[1] = off[-2] = 0.0
    pts = p0[None, :] + s[:, None] * d[None, :] + off[:, None] * nrm[None, :]
    ax.plot(pts[:, 0], pts[:, 1], color="#e8edf2", lw=3.2, zorder=4.4)
    ax.plot(pts[:, 0], pts[:, 1], color="#2d3640", lw=1.6, zorder=4.5)


def _damper(ax, p0, p1, level: float) -> None:
    """Damper (cylinder on the wheel side, rod to the body); darker with ``level`` in [0, 1]."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    mid = p0 + 0.55 * (p1 - p0)
    shade = min(1.0, max(0.0, level))
    color = (0.85 - 0.6 * shade, 0.6 - 0.4 * shade, 0.15 + 0.1 * shade)
    ax.plot([mid[0], p1[0]], [mid[1], p1[1]], color="#2d3640", lw=2.2, zorder=4.4)
    ax.plot([p0[0], mid[0]], [p0[1], mid[1]], color=color, lw=8, solid_capstyle="butt", zorder=4.5)
