"""Drawing the town with highway-env's graphics (lanes, vehicles) plus lights, pedestrians and the route."""

from __future__ import annotations

import os

import numpy as np

# pygame draws on plain surfaces here; it needs no screen unless render_mode="human"
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import pygame
from highway_env.road.graphics import LaneGraphics, WorldSurface
from highway_env.vehicle.graphics import VehicleGraphics

from sirl.envs.dynamics import AMBER, GREEN, RED
from sirl.envs.town import CONNECTOR
from sirl.envs.traffic import NPC_LENGTH, NPC_WIDTH, Pedestrians

GRASS = (96, 128, 86)
ASPHALT = (110, 110, 110)
LIGHT_COLORS = {GREEN: (40, 220, 60), AMBER: (255, 190, 0), RED: (235, 40, 40)}
ROUTE_COLOR = (60, 120, 255)
PED_COLORS = {0: (250, 150, 30), 1: (255, 110, 0), 2: (250, 150, 30), 3: (200, 0, 0)}
PARKED_COLOR = (150, 150, 150)
BLOCKING_COLOR = (230, 210, 60)
EGO_COLOR = (50, 200, 0)


class _Sprite:
    """The little a ``VehicleGraphics.display`` call reads from a vehicle."""

    crashed = False

    def __init__(self, position, heading, length, width, color) -> None:
        self.position, self.heading, self.LENGTH, self.WIDTH, self.color = position, heading, length, width, color


class TownRenderer:
    """Renders a :class:`~sirl.envs.town_env.TownEnv`, following the ego or showing the whole town."""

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

    def _view(self) -> None:
        c, s = self.env.config, self.surface
        if c["render_view"] == "town":
            xy = np.array(list(self.env.town.layout.nodes.values()))
            lo, hi = xy.min(0) - 25.0, xy.max(0) + 25.0
            s.scaling = min(self.size[0] / (hi[0] - lo[0]), self.size[1] / (hi[1] - lo[1]))
            s.move_display_window_to((lo + hi) / 2)
        else:
            s.scaling = c["scaling"]
            s.move_display_window_to(self.env.ego[:2])

    def render(self) -> np.ndarray | None:
        env, s = self.env, self.surface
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
        if env.config["show_route"]:
            pts = env.route.polyline.points[::4]
            pygame.draw.lines(s, ROUTE_COLOR, False, [s.vec2pix(p) for p in pts], max(1, s.pix(0.6)))
        self._draw_lights()
        o = env.obstacles
        for k in range(len(o)):
            color = BLOCKING_COLOR if o.blocking[k] else PARKED_COLOR
            VehicleGraphics.display(
                _Sprite(np.array([o.x[k], o.y[k]]), o.heading[k], o.length, o.width, color), s, offscreen=True
            )
        p = env.peds
        for k in range(len(p)):
            pygame.draw.circle(s, PED_COLORS[int(p.state[k])], s.vec2pix(p.pos[k]), max(2, s.pix(0.5)))
            if p.state[k] == Pedestrians.WAITING:
                pygame.draw.circle(s, (0, 0, 0), s.vec2pix(p.pos[k]), max(2, s.pix(0.5)), 1)
        t = env.traffic
        for k in range(t.n):
            VehicleGraphics.display(
                _Sprite(t.xy[k], t.heading[k], NPC_LENGTH, NPC_WIDTH, t.color[k]), s, offscreen=True
            )
        VehicleGraphics.display(
            _Sprite(env.ego[:2], env.ego[2], env.ego_params.length, env.ego_params.width, EGO_COLOR), s, offscreen=True
        )
        if self.human:
            self.screen.blit(s, (0, 0))
            pygame.display.flip()
            pygame.event.pump()
            return None
        return np.moveaxis(pygame.surfarray.array3d(s), 0, 1).copy()

    def _draw_lights(self) -> None:
        env, s = self.env, self.surface
        town = env.town
        for lane in town.lanes:
            if lane.signal is None:
                continue
            j, arm = lane.signal
            state = env.lights[town.junction_id[j], arm]
            end, h = lane.polyline.points[-1], lane.polyline.heading[-1]
            normal = np.array([-np.sin(h), np.cos(h)])
            bar = [end - normal * town.layout.lane_width / 2, end + normal * town.layout.lane_width / 2]
            pygame.draw.line(s, LIGHT_COLORS[int(state)], s.vec2pix(bar[0]), s.vec2pix(bar[1]), max(2, s.pix(0.8)))
            pygame.draw.circle(
                s,
                LIGHT_COLORS[int(state)],
                s.vec2pix(end + normal * (town.layout.lane_width / 2 + 1.2)),
                max(2, s.pix(1.0)),
            )

    def close(self) -> None:
        if self.human:
            pygame.display.quit()
