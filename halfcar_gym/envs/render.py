"""Side view of the half car on its road, drawn with Pillow (off screen, about 2 ms a frame).

The view moves with the car (travel to the right): the body, the two wheels with their
suspension springs and dampers, the road from the rear wheel to the end of the stored road
ahead, and the preview window with the previewed road points.  Vertical displacements of the
body, wheels and road are exaggerated by :data:`VERTICAL_SCALE`; the drawn sizes of the body and
wheels are illustrative only (the model has point masses).  The frame is drawn at twice its size
and reduced (anti-aliasing); "human" mode shows it in a matplotlib window.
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
_SKY = (244, 247, 251)
_GROUND = (181, 155, 124)
_GROUND_BEHIND = (214, 202, 187)      # the ground behind the stored road, paler
_ROAD = (74, 59, 42)
_BODY = (200, 56, 58)
_BODY_EDGE = (90, 18, 20)
_PREVIEW = (43, 108, 176)
_PREVIEW_BAND = (222, 232, 244)       # the preview colour at 10 % over the sky
_TYRE, _RIM, _DARK, _LIGHT = (34, 34, 34), (154, 163, 173), (45, 54, 64), (232, 237, 242)
_SS = 2                 # supersampling factor


class HalfCarRenderer:
    """Draws scenes from :meth:`halfcar_gym.envs.core.HalfCarCore.scene`.

    :param mode: "rgb_array" (return the frame) or "human" (show it in a pyplot window).
    :param fps: frames per second of "human" mode.
    :param size: frame size (width, height) [pixels].
    """

    def __init__(self, mode: str = "rgb_array", fps: float = 50.0, size: tuple[int, int] = (800, 320)):
        from PIL import ImageFont

        self.mode = mode
        self.fps = float(fps)
        self.size = (int(size[0]), int(size[1]))
        self._font = ImageFont.load_default(size=13)       # text is drawn on the reduced frame
        self._small = ImageFont.load_default(size=10)
        self._plt = self._shown = None
        if mode == "human":
            import matplotlib.pyplot as plt
            self._plt = plt
            self.fig = plt.figure(figsize=(self.size[0] / 100, self.size[1] / 100), dpi=100)
            self.ax = self.fig.add_axes((0.0, 0.0, 1.0, 1.0))
            self.ax.set_axis_off()

    def draw(self, scene: dict[str, Any]) -> np.ndarray | None:
        """Draw one scene; returns an (H, W, 3) uint8 array ("rgb_array") or None ("human")."""
        from PIL import Image, ImageDraw

        W, H = self.size[0] * _SS, self.size[1] * _SS
        img = Image.new("RGB", (W, H), _SKY)
        d = ImageDraw.Draw(img)
        k = VERTICAL_SCALE
        a, b = scene["a"], scene["b"]
        x = scene["state"]
        yc, th, yf, yr = x[0], x[2], x[4], x[6]
        prev_x, prev_h = scene["preview_x"], scene["preview_h"]
        road_x = a + np.asarray(scene["road_x"], dtype=float)
        road_h = k * np.asarray(scene["road_h"], dtype=float)
        x_lo = -b - _OVERHANG[0] - 0.5
        x_hi = max(road_x[-1], a + _OVERHANG[1] + 1.0)
        width = x_hi - x_lo
        height = width * H / W
        y_lo = -0.35 * height
        sx = W / width

        def px(xs, ys):            # drawing coordinates [m] -> pixels
            return (np.asarray(xs, float) - x_lo) * sx, H - (np.asarray(ys, float) - y_lo) * sx

        def pts(xs, ys):
            u, v = px(xs, ys)
            return list(zip(np.atleast_1d(u).tolist(), np.atleast_1d(v).tolist()))

        # preview window (behind the road), the road and the ground under it
        if len(prev_x):
            x0, x1 = a, a + prev_x[-1]
            u0, u1 = px([x0, x1], [0.0, 0.0])[0]
            d.rectangle((u0, 0, u1, H), fill=_PREVIEW_BAND)
        u_road0 = px(road_x[0], 0.0)[0]
        d.polygon(pts([x_lo, road_x[0], road_x[0], x_lo], [road_h[0], road_h[0], y_lo, y_lo]), fill=_GROUND_BEHIND)
        ground = pts(np.concatenate([road_x, [road_x[-1], road_x[0]]]), np.concatenate([road_h, [y_lo, y_lo]]))
        d.polygon(ground, fill=_GROUND)
        d.line(pts(road_x, road_h), fill=_ROAD, width=int(1.6 * _SS * 1.4), joint="curve")
        if len(prev_x):
            for u in (u0, u1):                           # edges of the window
                d.line((u, 0, u, H), fill=_PREVIEW, width=_SS)
            r = 5 * _SS * 0.7
            for u, v in pts(a + np.asarray(prev_x), k * np.asarray(prev_h)):
                d.ellipse((u - r, v - r, u + r, v + r), fill=_PREVIEW, outline=(255, 255, 255), width=_SS)
        del u_road0

        # wheels, suspensions, body
        body_floor = _WHEEL_R + _SUSP
        phi = k * th                                       # drawn pitch, nose up positive
        cphi, sphi = math.cos(phi), math.sin(phi)
        cg = np.array([0.0, body_floor + 0.5 * _BODY_H + k * yc])

        def body_point(bx, by):   # body-fixed point relative to the c.g. -> drawing coordinates
            return cg + np.array([bx * cphi - by * sphi, bx * sphi + by * cphi])

        def disc(c, r, color):
            (u,), (v,) = px([c[0]], [c[1]])
            rr = r * sx
            d.ellipse((u - rr, v - rr, u + rr, v + rr), fill=color)

        applied = scene["applied"]
        semi = scene["model"] == "semi-active"
        umax = scene["applied_max"]
        h = 0.5 * _BODY_H
        corners = [body_point(bx, by) for bx, by in (
            (-b - _OVERHANG[0], -h), (a + _OVERHANG[1], -h), (a + _OVERHANG[1], -0.1 * h),
            (a - 0.35, 0.0), (a - 0.95, h), (-b + 0.35, h), (-b - _OVERHANG[0], 0.05 * h))]
        for xw, yw, u, um in ((a, yf, applied[0], umax[0]), (-b, yr, applied[1], umax[1])):
            wc = np.array([xw, _WHEEL_R + k * yw])
            top = body_point(xw, -0.5 * _BODY_H)
            disc(wc, _WHEEL_R, _TYRE)
            disc(wc, 0.55 * _WHEEL_R, _RIM)
            self._spring(d, pts, wc + [-0.10, 0.0], top + [-0.10, 0.0])
            self._damper(d, pts, wc + [0.11, 0.0], top + [0.11, 0.0], abs(u) / um, sx)
            disc(wc, 0.16 * _WHEEL_R, _TYRE)
        c = np.array(corners)
        d.polygon(pts(c[:, 0], c[:, 1]), fill=_BODY, outline=_BODY_EDGE, width=int(1.5 * _SS))
        (gu,), (gv,) = px([cg[0]], [cg[1]])
        for du, dv in ((1, 0), (0, 1)):
            d.line((gu - 6 * du * _SS, gv - 6 * dv * _SS, gu + 6 * du * _SS, gv + 6 * dv * _SS),
                   fill=(255, 255, 255), width=2 * _SS)

        # annotations, on the reduced frame (the fonts are anti-aliased already)
        img = img.reduce(_SS)
        d = ImageDraw.Draw(img)
        W, H = self.size
        if len(prev_x):
            d.text((0.5 * (u0 + u1) / _SS, 0.07 * H), f"preview {prev_x[-1]:g} m", fill=_PREVIEW, font=self._font,
                   anchor="mt")
        if semi:
            act = f"I_f = {applied[0]:.2f} A   I_r = {applied[1]:.2f} A"
        else:
            act = f"u_f = {applied[0]:+.0f} N   u_r = {applied[1]:+.0f} N"
        status = "   DIVERGED" if scene["diverged"] else ""
        d.text((0.02 * W, 0.03 * H), f"V = {scene['speed']:.1f} m/s   t = {scene['time']:.2f} s   {act}{status}",
               fill=(34, 34, 34), font=self._font, anchor="lt")
        d.text((0.02 * W, 0.97 * H), f"vertical motion x{k:g}", fill=(244, 244, 244), font=self._small, anchor="lb")
        ya, xa0, xa1 = 0.20 * H, 0.88 * W, 0.97 * W            # travel direction
        d.line((xa0, ya, xa1, ya), fill=(85, 85, 85), width=2)
        d.polygon([(xa1, ya), (xa1 - 8, ya - 4), (xa1 - 8, ya + 4)], fill=(85, 85, 85))

        frame = np.asarray(img)
        if self.mode == "human":
            if self._shown is None:
                self._shown = self.ax.imshow(frame)
            else:
                self._shown.set_data(frame)
            self.fig.canvas.draw_idle()
            self._plt.pause(1.0 / self.fps)
            return None
        return frame

    def close(self) -> None:
        """Release the window of "human" mode."""
        if self._plt is not None:
            self._plt.close(self.fig)

    @staticmethod
    def _spring(d, pts, p0, p1, turns: int = 6, width: float = 0.07) -> None:
        """Zig-zag coil spring from p0 to p1."""
        p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
        v = p1 - p0
        length = float(np.hypot(*v)) or 1e-9
        t = v / length
        nrm = np.array([-t[1], t[0]])
        s = np.linspace(0.0, 1.0, 2 * turns + 3)
        off = np.zeros_like(s)
        off[1:-1] = width * np.where(np.arange(1, s.size - 1) % 2, 1.0, -1.0)
        off[1] = off[-2] = 0.0
        q = p0[None, :] + s[:, None] * v[None, :] + off[:, None] * nrm[None, :]
        d.line(pts(q[:, 0], q[:, 1]), fill=_LIGHT, width=int(3.2 * _SS * 1.3), joint="curve")
        d.line(pts(q[:, 0], q[:, 1]), fill=_DARK, width=int(1.6 * _SS * 1.3), joint="curve")

    @staticmethod
    def _damper(d, pts, p0, p1, level: float, sx: float) -> None:
        """Damper (cylinder on the wheel side, rod to the body); darker with ``level`` in [0, 1]."""
        p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
        mid = p0 + 0.55 * (p1 - p0)
        shade = min(1.0, max(0.0, level))
        color = tuple(int(255 * c) for c in (0.85 - 0.6 * shade, 0.6 - 0.4 * shade, 0.15 + 0.1 * shade))
        d.line(pts([mid[0], p1[0]], [mid[1], p1[1]]), fill=_DARK, width=int(2.2 * _SS * 1.3))
        d.line(pts([p0[0], mid[0]], [p0[1], mid[1]]), fill=color, width=int(8 * _SS * 1.3))
