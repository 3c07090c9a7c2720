"""Drawing the town with highway-env's lane graphics, plus cars, lights, pedestrians, the route and a readout.

:class:`TownRenderer` draws a frame of a :class:`~sirl.envs.town_env.TownEnv`. It only reads the env (it never
calls ``np_random`` and changes no simulation state), so rendering or not leaves an episode unchanged.

Config keys it reads at every frame (see :func:`sirl.envs.config.default_config`):

- ``render_view``: ``"ego"`` follows the ego at ``scaling * render_zoom`` px/m; ``"town"`` fits the whole
  map in the frame (``render_zoom`` is ignored there) and marks the ego with a ring of fixed pixel size.
- ``render_zoom``: multiplier of ``scaling`` in the ego view, in [0.25, 8].
- ``render_readout``: the panel at the top left: simulated time [s], ego speed [km/h], TR (total reward),
  RC (route completion, %), collisions (total, and by kind: vehicle / pedestrian / static), red lights run,
  then one line per item of ``env.render_overlay`` (a dict str -> str or number set by the caller, e.g.
  ``{"w": "1.2e-4"}``; no such attribute or an empty dict: no extra lines).
- ``render_legend``: the key to the symbols, at the bottom right; left out where the frame is too small to
  hold it beside the readout (e.g. 120 px).
- ``show_route``: the route as a blue line.

Pedestrians, obstacles and cars have a minimum size in pixels whatever the zoom, so that they stay visible in
the town view. The readout shows the env's running metrics (``env.m``, what ``info["metrics"]`` copies).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from numbers import Real

import numpy as np

# pygame draws on plain surfaces here; it needs no screen unless render_mode="human"
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import pygame
from highway_env.road.graphics import LaneGraphics, WorldSurface

from sirl.envs.dynamics import AMBER, GREEN, RED
from sirl.envs.town import CONNECTOR
from sirl.envs.traffic import NPC_LENGTH, NPC_WIDTH, PED_SIZE, Pedestrians

GRASS = (96, 128, 86)
ASPHALT = (110, 110, 110)
OUTLINE = (20, 20, 20)
LIGHT_COLORS = {GREEN: (40, 220, 60), AMBER: (255, 190, 0), RED: (235, 40, 40)}
ROUTE_COLOR = (60, 120, 255)
PED_COLORS = {
    Pedestrians.WAITING: (255, 150, 30),
    Pedestrians.WALKING: (255, 90, 0),
    Pedestrians.ARRIVED: (255, 150, 30),
    Pedestrians.HIT: (190, 0, 0),
}
PED_COLOR = PED_COLORS[Pedestrians.WAITING]
PARKED_COLOR = (165, 165, 165)
BLOCKING_COLOR = (240, 220, 40)
EGO_COLOR = (50, 200, 0)
NPC_COLOR = (100, 200, 255)  # as highway-env's; each NPC keeps its own shade (Traffic.color)
RUNNER_COLOR = (200, 0, 150)  # sirl.envs.traffic.RUNNER_COLOR
EGO_MARK_COLOR = (255, 0, 255)  # the ring around the ego in the town view
TEXT_COLOR = (255, 250, 205)  # drawn nowhere else, so a frame's text can be found by colour
PANEL_COLOR = (15, 15, 25, 185)  # RGBA: semi-opaque

PED_MIN_PX = 8  # a pedestrian's smallest diameter on screen [px]
CAR_MIN_PX = (9, 5)  # a car's or obstacle's smallest (length, width) on screen [px]
EGO_RING_PX = 13  # radius of the ego's ring in the town view [px]


# -- drawing helpers (world coordinates through a WorldSurface's scaling and origin) ----------------------
def to_px(surface: WorldSurface, xy) -> np.ndarray:
    """World ``(..., 2)`` [m] to pixel coordinates (floats) on ``surface``."""
    return (np.asarray(xy, dtype=float) - surface.origin) * surface.scaling


def draw_box(surface: WorldSurface, xy, heading: float, length: float, width: float, color, outline=OUTLINE) -> None:
    """A car-like box of ``length`` x ``width`` [m] at ``xy``, at least :data:`CAR_MIN_PX` pixels, outlined.

    Its front is marked by a darker windscreen band when the box is big enough to show one.
    """
    c = to_px(surface, xy)
    lp = max(length * surface.scaling, CAR_MIN_PX[0])
    wp = max(width * surface.scaling, CAR_MIN_PX[1])
    if not (-lp <= c[0] <= surface.get_width() + lp and -lp <= c[1] <= surface.get_height() + lp):
        return
    u = np.array([np.cos(heading), np.sin(heading)])
    n = np.array([-u[1], u[0]])

    def quad(a: float, b: float, half_w: float) -> list[tuple[float, float]]:
        return [tuple(c + u * lon + n * lat) for lon, lat in ((a, -half_w), (b, -half_w), (b, half_w), (a, half_w))]

    body = quad(-lp / 2, lp / 2, wp / 2)
    pygame.draw.polygon(surface, color, body)
    if lp >= 14:  # windscreen, so the heading can be read
        dark = tuple(int(0.45 * v) for v in color)
        pygame.draw.polygon(surface, dark, quad(0.12 * lp, 0.3 * lp, 0.38 * wp))
    pygame.draw.polygon(surface, outline, body, 2 if lp >= 24 else 1)


def draw_pedestrian(surface: WorldSurface, xy, color, hit: bool = False) -> None:
    """A pedestrian: a filled circle of at least :data:`PED_MIN_PX` pixels across, with a dark outline.

    A pedestrian hit by the ego gets a cross on top.
    """
    c = to_px(surface, xy)
    r = max(PED_SIZE * surface.scaling, PED_MIN_PX) / 2
    if not (-r <= c[0] <= surface.get_width() + r and -r <= c[1] <= surface.get_height() + r):
        return
    pygame.draw.circle(surface, color, c, r)
    pygame.draw.circle(surface, OUTLINE, c, r, 2 if r >= 6 else 1)
    if hit:
        d = r * 0.7 * np.array([1.0, -1.0])
        pygame.draw.line(surface, OUTLINE, c - d[0], c + d[0], 2)
        pygame.draw.line(surface, OUTLINE, c + d, c - d, 2)


def format_value(v) -> str:
    """An overlay value as text: strings as they are, numbers with 4 significant digits."""
    if isinstance(v, Real) and not isinstance(v, bool):
        return f"{v:.4g}"
    return str(v)


def readout_lines(env) -> list[tuple[str, str]]:
    """The readout's ``(label, value)`` lines for ``env`` (a :class:`~sirl.envs.town_env.TownEnv`).

    The metrics are the env's running ones, ``env.m`` (what ``info["metrics"]`` copies at every step), then
    come the items of ``env.render_overlay``.
    """
    m = getattr(env, "m", None) or {}
    lines = [
        ("t", f"{env.time:.1f} s"),
        ("speed", f"{3.6 * float(env.ego[3]):.1f} km/h"),
        ("TR", f"{m.get('total_reward', 0.0):+.2f}"),
        ("RC", f"{m.get('route_completion', 0.0):.1f} %"),
        ("collisions", f"{m.get('collisions', 0)}"),
        (
            "  veh/ped/static",
            f"{m.get('collisions_vehicle', 0)}/{m.get('collisions_pedestrian', 0)}/{m.get('collisions_static', 0)}",
        ),
        ("red lights", f"{m.get('red_lights', 0)}"),
    ]
    overlay = getattr(env, "render_overlay", None) or {}
    if not isinstance(overlay, Mapping):
        raise ValueError(f"render_overlay: expected a dict str -> str or number, got {type(overlay).__name__}")
    lines += [(str(k), format_value(v)) for k, v in overlay.items()]
    return lines


class TownRenderer:
    """Renders a :class:`~sirl.envs.town_env.TownEnv`, following the ego or showing the whole town.

    ``render_zoom`` scales the ego view only; the town view always fits the whole map and ignores it.
    See the module's docstring for the readout, the legend and their config keys.
    """

    def __init__(self, env) -> None:
        self.env = env
        c = env.config
        self.size = (c["screen_width"], c["screen_height"])
        self.human = env.render_mode == "human"
        self.screen = None
        if self.human:
            pygame.display.init()
            self.screen = pygame.display.set_mode(self.size)
        self.surface = WorldSurface(self.size, 0, pygame.Surface(self.size))
        self.surface.scaling = c["scaling"]
        self.surface.centering_position = [0.5, 0.5]
        self._fonts: dict[int, pygame.font.Font] = {}
        # text scales with the frame: 24 px font at 600 px, readable from 120 px up
        self.font_px = int(np.clip(round(min(self.size) * 0.04), 10, 32))

    def _font(self, size: int) -> pygame.font.Font:
        if size not in self._fonts:
            if not pygame.font.get_init():
                pygame.font.init()
            self._fonts[size] = pygame.font.Font(None, size)
        return self._fonts[size]

    def _view(self) -> None:
        c, s = self.env.config, self.surface
        if c["render_view"] == "town":
            xy = np.array(list(self.env.town.layout.nodes.values()))
            lo, hi = xy.min(0) - 25.0, xy.max(0) + 25.0
            s.scaling = min(self.size[0] / (hi[0] - lo[0]), self.size[1] / (hi[1] - lo[1]))
            s.move_display_window_to((lo + hi) / 2)
        else:
            s.scaling = c["scaling"] * c["render_zoom"]
            s.move_display_window_to(self.env.ego[:2])

    def render(self) -> np.ndarray | None:
        env, s, c = self.env, self.surface, self.env.config
        self._view()
        s.fill(GRASS)
        w = env.town.layout.lane_width
        for lane in env.town.lanes:  # asphalt first, markings on top
            pts = lane.polyline.points[:: max(1, len(lane.polyline.points) // 40)]
            pts = np.vstack([pts, lane.polyline.points[-1:]])
            pygame.draw.lines(s, ASPHALT, False, [s.vec2pix(p) for p in pts], max(1, s.pix(w + 0.4)))
        for lane in env.town.lanes:
            if lane.kind != CONNECTOR:
                LaneGraphics.display(lane.lane, s)
        if c["show_route"]:
            pts = env.route.polyline.points[::4]
            pygame.draw.lines(s, ROUTE_COLOR, False, [s.vec2pix(p) for p in pts], max(2, s.pix(0.6)))
        self._draw_lights()
        o = env.obstacles
        for k in range(len(o)):
            color = BLOCKING_COLOR if o.blocking[k] else PARKED_COLOR
            draw_box(s, (o.x[k], o.y[k]), o.heading[k], o.length, o.width, color)
        p = env.peds
        for k in range(len(p)):
            state = int(p.state[k])
            draw_pedestrian(s, p.pos[k], PED_COLORS[state], hit=state == Pedestrians.HIT)
        t = env.traffic
        for k in range(t.n):
            draw_box(s, t.xy[k], t.heading[k], NPC_LENGTH, NPC_WIDTH, t.color[k])
        ep = env.ego_params
        draw_box(s, env.ego[:2], env.ego[2], ep.length, ep.width, EGO_COLOR)
        if c["render_view"] == "town":
            self._mark_ego()
        readout = self._draw_readout() if c["render_readout"] else None
        if c["render_legend"]:
            self._draw_legend(avoid=readout)
        if self.human:
            self.screen.blit(s, (0, 0))
            pygame.display.flip()
            pygame.event.pump()
            return None
        return np.moveaxis(pygame.surfarray.array3d(s), 0, 1).copy()

    def _draw_lights(self) -> None:
        env, s = self.env, self.surface
        town = env.town
        r = max(3.5, 1.0 * s.scaling)
        for lane in town.lanes:
            if lane.signal is None:
                continue
            j, arm = lane.signal
            color = LIGHT_COLORS[int(env.lights[town.junction_id[j], arm])]
            end, h = lane.polyline.points[-1], lane.polyline.heading[-1]
            normal = np.array([-np.sin(h), np.cos(h)])
            bar = [end - normal * town.layout.lane_width / 2, end + normal * town.layout.lane_width / 2]
            pygame.draw.line(s, color, s.vec2pix(bar[0]), s.vec2pix(bar[1]), max(2, s.pix(0.8)))
            head = to_px(s, end + normal * (town.layout.lane_width / 2 + 1.2))
            pygame.draw.circle(s, color, head, r)
            pygame.draw.circle(s, OUTLINE, head, r, 1)

    def _mark_ego(self) -> None:
        """A ring of fixed pixel size with a heading tick around the ego, so it can be found in the town view."""
        s, ego = self.surface, self.env.ego
        c = to_px(s, ego[:2])
        u = np.array([np.cos(ego[2]), np.sin(ego[2])])
        pygame.draw.circle(s, OUTLINE, c, EGO_RING_PX + 2, 7)
        pygame.draw.circle(s, EGO_MARK_COLOR, c, EGO_RING_PX, 3)
        a, b = c + u * (EGO_RING_PX + 1), c + u * (EGO_RING_PX + 10)
        pygame.draw.line(s, OUTLINE, a, b, 6)
        pygame.draw.line(s, EGO_MARK_COLOR, a, b, 3)

    def _panel(self, rect: pygame.Rect) -> None:
        panel = pygame.Surface(rect.size, pygame.SRCALPHA)
        panel.fill(PANEL_COLOR)
        self.surface.blit(panel, rect.topleft)

    def _draw_readout(self) -> pygame.Rect:
        """The panel at the top left: labels on the left, values right-aligned."""
        font = self._font(self.font_px)
        lines = [
            (font.render(k, True, TEXT_COLOR), font.render(v, True, TEXT_COLOR)) for k, v in readout_lines(self.env)
        ]
        pad, step, h = max(3, self.font_px // 3), font.get_linesize(), font.get_height()
        left = max(k.get_width() for k, _ in lines)
        right = max(v.get_width() for _, v in lines)
        gap = self.font_px
        rect = pygame.Rect(pad, pad, left + gap + right + 2 * pad, step * len(lines) + 2 * pad - (step - h))
        self._panel(rect)
        for i, (k, v) in enumerate(lines):
            y = rect.top + pad + i * step
            self.surface.blit(k, (rect.left + pad, y))
            self.surface.blit(v, (rect.right - pad - v.get_width(), y))
        return rect

    LEGEND = (
        ("ego", "box", EGO_COLOR),
        ("NPC car", "box", NPC_COLOR),
        ("red-light runner", "box", RUNNER_COLOR),
        ("pedestrian", "ped", PED_COLOR),
        ("parked car", "box", PARKED_COLOR),
        ("blocking obstacle", "box", BLOCKING_COLOR),
        ("route", "line", ROUTE_COLOR),
        ("lights G/A/R", "lights", None),
    )

    def _draw_legend(self, avoid: pygame.Rect | None = None) -> None:
        """The key to the symbols, in the bottom right corner; left out where it would cover ``avoid`` (the
        readout) or not fit in the frame (small frames)."""
        s = self.surface
        font = self._font(max(9, round(self.font_px * 0.8)))
        texts = [font.render(label, True, TEXT_COLOR) for label, _, _ in self.LEGEND]
        step, h = font.get_linesize(), font.get_height()
        pad, sym = max(3, h // 3), max(12, 3 * h)  # symbol column width (three lights side by side)
        width = sym + pad + max(t.get_width() for t in texts) + 2 * pad
        height = step * len(texts) + 2 * pad - (step - h)
        rect = pygame.Rect(s.get_width() - width - pad, s.get_height() - height - pad, width, height)
        if rect.left < 0 or rect.top < 0 or (avoid is not None and rect.colliderect(avoid)):
            return
        self._panel(rect)
        x0, town = rect.left + pad, self.env.config["render_view"] == "town"
        for k, ((label, kind, color), text) in enumerate(zip(self.LEGEND, texts, strict=True)):
            cx, cy = x0 + sym / 2, rect.top + pad + k * step + h / 2
            if kind == "box":
                box = pygame.Rect(0, 0, round(0.6 * sym), max(5, round(h * 0.6)))
                box.center = (round(cx), round(cy))
                pygame.draw.rect(s, color, box)
                pygame.draw.rect(s, OUTLINE, box, 1)
                if label == "ego" and town:  # the ego's ring in the town view
                    pygame.draw.circle(s, EGO_MARK_COLOR, (cx, cy), 0.42 * sym, 2)
            elif kind == "ped":
                r = max(PED_MIN_PX / 2, 0.4 * h)
                pygame.draw.circle(s, color, (cx, cy), r)
                pygame.draw.circle(s, OUTLINE, (cx, cy), r, 2 if r >= 6 else 1)
            elif kind == "line":
                pygame.draw.line(s, color, (x0, cy), (x0 + sym, cy), 3)
            else:  # the three light colours
                for i, state in enumerate((GREEN, AMBER, RED)):
                    centre = (x0 + sym * (i + 0.5) / 3, cy)
                    pygame.draw.circle(s, LIGHT_COLORS[state], centre, 0.4 * h)
                    pygame.draw.circle(s, OUTLINE, centre, 0.4 * h, 1)
            s.blit(text, (x0 + sym + pad, rect.top + pad + k * step))

    def close(self) -> None:
        if self.human:
            pygame.display.quit()


def side_by_side(left: list[np.ndarray], right: list[np.ndarray], labels: tuple[str, str]) -> list[np.ndarray]:
    """Two episodes' frames (RGB arrays of one height) as one, each under a label bar; the shorter episode holds
    its last frame while the other goes on."""
    if not left or not right:
        raise ValueError(f"frames: bad value {len(left)} and {len(right)} frames; allowed: at least one each")
    if not pygame.font.get_init():
        pygame.font.init()
    height = left[0].shape[0]
    font = pygame.font.Font(None, max(14, height // 20))
    bars = []
    for label, frames in zip(labels, (left, right), strict=True):
        bar = pygame.Surface((frames[0].shape[1], font.get_height() + 8))
        bar.fill(PANEL_COLOR[:3])
        bar.blit(font.render(label, True, TEXT_COLOR), (6, 4))
        bars.append(np.transpose(pygame.surfarray.array3d(bar), (1, 0, 2)))
    out = []
    for k in range(max(len(left), len(right))):
        panes = [np.vstack([bar, f[min(k, len(f) - 1)]]) for bar, f in zip(bars, (left, right), strict=True)]
        out.append(np.hstack([panes[0], np.zeros((panes[0].shape[0], 4, 3), np.uint8), panes[1]]))
    return out
