"""The town: a road network of one-lane-each-way roads that meet only at T-junctions.

The map is described abstractly (junction and corner centres plus the roads
between them) and built into a highway-env :class:`RoadNetwork` of
:class:`StraightLane` and :class:`CircularLane` objects, with one lane per
direction, right-hand traffic, curved corners and turn connectors inside each
junction. Every lane is also sampled into a dense polyline; all the simulation
(NPC traffic, route projection, observations) runs on those arrays.

Node names in routes are the abstract node names (``"A1"``, ``"C0"``, ...).
Lane names in the highway-env network are ``"U-V:start" -> "U-V:end"`` for
the road lane from U to V and ``"U-N:end" -> "N-V:start"`` for the connector
inside node N from the arm towards U to the arm towards V.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from highway_env.road.lane import CircularLane, LineType, StraightLane
from highway_env.road.road import RoadNetwork

from sirl.envs.geometry import Polyline, wrap_to_pi
from sirl.errors import InputError

ROAD, CONNECTOR = 0, 1
STRAIGHT, LEFT, RIGHT = 0, 1, 2
TURN_NAMES = {STRAIGHT: "straight", LEFT: "left", RIGHT: "right"}


@dataclass(frozen=True)
class TownLayout:
    """Abstract town: node centres [m] and the two-way roads between them."""

    nodes: dict[str, tuple[float, float]]
    roads: tuple[tuple[str, str], ...]
    lane_width: float = 3.5  # [m]
    junction_radius: float = 10.0  # [m] from a T-junction's centre to its stop lines
    corner_radius: float = 16.0  # [m] from a corner's centre to where its curve starts
    route_end_margin: float = 15.0  # [m] routes end this far before the last node's stop line
    sample_step: float = 0.5  # [m] polyline resolution


def default_layout() -> TownLayout:
    """The default town: 8 T-junctions, 4 curved corners, 2.64 km of two-way road."""
    xs = {"A": 0.0, "B": 150.0, "C": 300.0, "D": 450.0, "E": 600.0}
    ys = {"0": 0.0, "1": 120.0, "2": 240.0}
    names = ["A0", "C0", "E0", "A1", "B1", "C1", "D1", "E1", "A2", "B2", "D2", "E2"]
    nodes = {n: (xs[n[0]], ys[n[1]]) for n in names}
    roads = (
        ("A0", "C0"), ("C0", "E0"),
        ("A0", "A1"), ("C0", "C1"), ("E0", "E1"),
        ("A1", "B1"), ("B1", "C1"), ("C1", "D1"), ("D1", "E1"),
        ("A1", "A2"), ("B1", "B2"), ("D1", "D2"), ("E1", "E2"),
        ("A2", "B2"), ("B2", "D2"), ("D2", "E2"),
    )  # fmt: skip
    return TownLayout(nodes=nodes, roads=roads)


#: The paper's four training routes and its unseen test route, as node lists.
NAMED_ROUTES: dict[str, tuple[str, ...]] = {
    "route00": ("A1", "B1", "C1", "C0", "E0", "E1"),
    "route01": ("E2", "D2", "D1", "C1", "B1", "B2"),
    "route02": ("A0", "A1", "B1", "B2", "D2", "E2"),
    "route03": ("E0", "E1", "D1", "D2", "B2", "A2"),
    "test": ("A2", "A1", "A0", "C0", "C1", "D1", "E1"),
}


def _right(t: np.ndarray) -> np.ndarray:
    """Unit normal to the right of direction ``t`` (y points down)."""
    return np.array([-t[1], t[0]])


@dataclass
class Lane:
    """One lane of the town, with its highway-env object and its sampled polyline."""

    id: int
    name: tuple[str, str, int]  # highway-env lane index
    kind: int  # ROAD or CONNECTOR
    lane: StraightLane | CircularLane
    polyline: Polyline
    node: str  # the node this lane ends at (ROAD) or lies in (CONNECTOR)
    src: str  # ROAD: start node; CONNECTOR: the node of the arm it comes from
    dst: str  # ROAD: end node; CONNECTOR: the node of the arm it goes to
    turn: int = STRAIGHT  # for connectors
    successors: list[int] = field(default_factory=list)
    signal: tuple[str, int] | None = None  # (junction, arm index) of the light at its end

    @property
    def length(self) -> float:
        return self.polyline.length


@dataclass
class Route:
    """A route: the lanes it uses and one polyline along their centre lines."""

    name: str
    nodes: tuple[str, ...]
    lane_ids: tuple[int, ...]
    polyline: Polyline
    lane_start_s: np.ndarray  # route arc length where each lane starts [m]
    stop_lines: list[tuple[float, str, int]]  # (route s [m], junction, arm)
    junctions: tuple[str, ...]  # the T-junctions it passes through
    turns: tuple[int, ...]  # the turn taken at each intermediate node

    @property
    def length(self) -> float:
        return self.polyline.length

    def lane_at(self, s: float) -> int:
        """Id of the route lane at route arc length ``s``."""
        k = int(np.searchsorted(self.lane_start_s, s, side="right")) - 1
        return self.lane_ids[max(0, min(k, len(self.lane_ids) - 1))]


class TownMap:
    """The built town: highway-env network, lanes, junction arms, routes."""

    def __init__(self, layout: TownLayout | None = None) -> None:
        self.layout = layout or default_layout()
        self.network = RoadNetwork()
        self.lanes: list[Lane] = []
        self._adjacency: dict[str, list[str]] = {n: [] for n in self.layout.nodes}
        for u, v in self.layout.roads:
            for a, b in ((u, v), (v, u)):
                if a not in self.layout.nodes or b not in self.layout.nodes:
                    raise ValueError(f"road ({u!r}, {v!r}) names an unknown node")
                self._adjacency[a].append(b)
        self.junctions: dict[str, list[str]] = {}  # T-junction -> its arms (neighbour nodes)
        self._check_nodes()
        self._road_lane: dict[tuple[str, str], int] = {}
        self._connector: dict[tuple[str, str, str], int] = {}
        self._build()
        self._pack()

    # -- construction -----------------------------------------------------------------
    def _dir(self, n: str, m: str) -> np.ndarray:
        d = np.subtract(self.layout.nodes[m], self.layout.nodes[n]).astype(float)
        return d / np.linalg.norm(d)

    def _check_nodes(self) -> None:
        for n, arms in self._adjacency.items():
            dirs = [self._dir(n, m) for m in arms]
            if any(abs(d[0]) > 1e-9 and abs(d[1]) > 1e-9 for d in dirs):
                raise ValueError(f"node {n!r}: roads must be axis-aligned")
            if len(arms) == 2 and abs(np.dot(*dirs)) < 1e-9:
                continue  # a curved corner
            if len(arms) == 3 and sum(np.dot(dirs[i], dirs[j]) < -0.99 for i in range(3) for j in range(i)) == 1:
                # the arms sorted clockwise on screen (by angle), for the light phases
                self.junctions[n] = sorted(arms, key=lambda m: np.arctan2(*self._dir(n, m)[::-1]))
                continue
            raise ValueError(f"node {n!r} with arms {arms}: only T-junctions and 90-degree corners are allowed")

    def _trim(self, n: str) -> float:
        return self.layout.junction_radius if n in self.junctions else self.layout.corner_radius

    def _add(self, name, kind, lane, node, src, dst, turn=STRAIGHT) -> int:
        self.network.add_lane(name[0], name[1], lane)
        length = lane.length
        n = max(2, int(np.ceil(length / self.layout.sample_step)) + 1)
        s = np.linspace(0.0, length, n)
        pts = np.array([lane.position(si, 0.0) for si in s])
        hdg = np.array([lane.heading_at(si) for si in s])
        lid = len(self.lanes)
        self.lanes.append(Lane(lid, name, kind, lane, Polyline(pts, hdg), node, src, dst, turn))
        return lid

    def _build(self) -> None:
        w = self.layout.lane_width
        nodes = {k: np.asarray(v, dtype=float) for k, v in self.layout.nodes.items()}
        n_lines, c_lines = LineType.CONTINUOUS_LINE, LineType.STRIPED
        for u, v in self.layout.roads:
            for a, b in ((u, v), (v, u)):
                t = self._dir(a, b)
                start = nodes[a] + self._trim(a) * t + w / 2 * _right(t)
                end = nodes[b] - self._trim(b) * t + w / 2 * _right(t)
                lane = StraightLane(start, end, width=w, line_types=(c_lines, n_lines), speed_limit=13.9)
                lid = self._add((f"{a}-{b}:start", f"{a}-{b}:end", 0), ROAD, lane, b, a, b)
                self._road_lane[(a, b)] = lid
                if b in self.junctions:
                    self.lanes[lid].signal = (b, self.junctions[b].index(a))
        for n, arms in self._adjacency.items():
            trim = self._trim(n)
            for a in arms:
                for b in arms:
                    if a == b:
                        continue
                    da, db = self._dir(n, a), self._dir(n, b)
                    t1, t2 = -da, db
                    e = nodes[n] + trim * da + w / 2 * _right(t1)
                    s = nodes[n] + trim * db + w / 2 * _right(t2)
                    name = (f"{a}-{n}:end", f"{n}-{b}:start", 0)
                    none = (LineType.NONE, LineType.NONE)
                    if np.dot(da, db) < -0.99:
                        lane, turn = StraightLane(e, s, width=w, line_types=none, speed_limit=13.9), STRAIGHT
                    else:
                        c = nodes[n] + trim * (da + db)
                        radius = float(np.linalg.norm(e - c))
                        p0 = float(np.arctan2(*(e - c)[::-1]))
                        delta = float(wrap_to_pi(np.arctan2(*(s - c)[::-1]) - p0))
                        cross = t1[0] * t2[1] - t1[1] * t2[0]
                        turn = RIGHT if cross > 0 else LEFT
                        lane = CircularLane(c, radius, p0, p0 + delta, clockwise=delta > 0, width=w, line_types=none)
                    self._connector[(a, n, b)] = self._add(name, CONNECTOR, lane, n, a, b, turn)
        for lane in self.lanes:
            if lane.kind == ROAD:
                a, b = lane.src, lane.dst
                lane.successors = [self._connector[(a, b, c)] for c in self._adjacency[b] if c != a]
            else:
                lane.successors = [self._road_lane[(lane.node, lane.dst)]]

    def _pack(self) -> None:
        """Concatenate every lane's samples into flat arrays for vectorised lookups."""
        polys = [lane.polyline for lane in self.lanes]
        self.lane_offset = np.cumsum([0] + [len(p.s) for p in polys[:-1]]).astype(np.int64)
        self.lane_count = np.array([len(p.s) for p in polys], dtype=np.int64)
        self.lane_length = np.array([p.length for p in polys])
        self.lane_step = self.lane_length / (self.lane_count - 1)
        self.lane_kind = np.array([lane.kind for lane in self.lanes])
        self.xy = np.concatenate([p.points for p in polys])
        self.heading = np.concatenate([p.heading for p in polys])
        # unwrapped per lane so that interpolation never crosses the +-pi seam
        self.heading_unwrapped = np.concatenate([np.unwrap(p.heading) for p in polys])
        self.n_succ = np.array([len(lane.successors) for lane in self.lanes])
        self.succ = np.full((len(self.lanes), 2), -1, dtype=np.int64)
        for lane in self.lanes:
            self.succ[lane.id, : len(lane.successors)] = lane.successors
        self.signal_junction = np.full(len(self.lanes), -1, dtype=np.int64)
        self.signal_arm = np.full(len(self.lanes), -1, dtype=np.int64)
        self.junction_names = list(self.junctions)
        self.junction_id = {j: k for k, j in enumerate(self.junction_names)}  # name -> row of the lights
        for lane in self.lanes:
            if lane.signal is not None:
                self.signal_junction[lane.id] = self.junction_names.index(lane.signal[0])
                self.signal_arm[lane.id] = lane.signal[1]
        self.junction_arms = np.array([len(self.junctions[j]) for j in self.junction_names])
        self.junction_xy = np.array([self.layout.nodes[j] for j in self.junction_names], dtype=float)

    # -- queries ----------------------------------------------------------------------
    def pose(self, lane: np.ndarray, s: np.ndarray, lateral: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """World positions ``(n, 2)`` and headings of points at ``s`` [m] on lanes ``lane``."""
        f = np.clip(s / self.lane_step[lane], 0.0, self.lane_count[lane] - 1.0)
        i0 = np.minimum(f.astype(np.int64), self.lane_count[lane] - 2)
        t = f - i0
        g = self.lane_offset[lane] + i0
        xy = self.xy[g] * (1 - t)[:, None] + self.xy[g + 1] * t[:, None]
        h = self.heading_unwrapped[g] * (1 - t) + self.heading_unwrapped[g + 1] * t
        if np.any(lateral):
            xy = xy + np.asarray(lateral)[..., None] * np.stack([-np.sin(h), np.cos(h)], axis=-1)
        return xy, h

    def road_lane(self, a: str, b: str) -> int:
        return self._road_lane[(a, b)]

    def neighbours(self, n: str) -> list[str]:
        return list(self._adjacency[n])

    def route(self, nodes: tuple[str, ...] | list[str], name: str = "custom") -> Route:
        """Build the route through ``nodes`` (consecutive nodes must share a road, no U-turns)."""
        nodes = tuple(nodes)
        if len(nodes) < 2:
            raise InputError(f"route {name!r}: needs at least two nodes, got {list(nodes)}")
        for n in nodes:
            if n not in self.layout.nodes:
                raise InputError(f"route {name!r}: unknown node {n!r}; allowed: {sorted(self.layout.nodes)}")
        lane_ids, turns, junctions = [], [], []
        for k, (a, b) in enumerate(itertools.pairwise(nodes)):
            if (a, b) not in self._road_lane:
                raise InputError(f"route {name!r}: no road between {a!r} and {b!r}")
            if k > 0:
                prev = nodes[k - 1]
                if prev == b:
                    raise InputError(f"route {name!r}: U-turn at {a!r} is not allowed")
                cid = self._connector[(prev, a, b)]
                lane_ids.append(cid)
                turns.append(self.lanes[cid].turn)
                if a in self.junctions:
                    junctions.append(a)
            lane_ids.append(self._road_lane[(a, b)])
        pts, hdg, starts = [], [], []
        total = 0.0
        for k, lid in enumerate(lane_ids):
            p = self.lanes[lid].polyline
            starts.append(total)
            sl = slice(0 if k == 0 else 1, None)
            pts.append(p.points[sl])
            hdg.append(p.heading[sl])
            total += p.length
        points, heading = np.concatenate(pts), np.concatenate(hdg)
        full = Polyline(points, heading)
        end = full.length - self.layout.route_end_margin
        keep = full.s <= end
        polyline = Polyline(points[keep], heading[keep])
        stop_lines = []
        for lid, s0 in zip(lane_ids, starts, strict=True):
            lane = self.lanes[lid]
            s_stop = s0 + lane.length
            if lane.signal is not None and s_stop < polyline.length:
                stop_lines.append((s_stop, lane.signal[0], lane.signal[1]))
        return Route(
            name, nodes, tuple(lane_ids), polyline, np.asarray(starts), stop_lines, tuple(junctions), tuple(turns)
        )

    def random_route(self, rng: np.random.Generator, min_length: float = 400.0, max_length: float = 1000.0) -> Route:
        """A seeded random route of ``min_length``..``max_length`` metres through at least 3 junctions."""
        names = sorted(self.layout.nodes)
        for _ in range(1000):
            path = [names[rng.integers(len(names))]]
            path.append(self._adjacency[path[0]][rng.integers(len(self._adjacency[path[0]]))])
            used = {frozenset(path)}
            while True:
                options = [
                    m for m in self._adjacency[path[-1]] if m != path[-2] and frozenset((path[-1], m)) not in used
                ]
                if not options:
                    break
                nxt = options[rng.integers(len(options))]
                used.add(frozenset((path[-1], nxt)))
                path.append(nxt)
                r = self.route(path, "random")
                if r.length > max_length:
                    break
                if r.length >= min_length and len(r.junctions) >= 3 and rng.random() < 0.5:
                    return r
        raise RuntimeError("could not draw a random route; is the town large enough?")

    def named_route(self, route: str | list[str] | tuple[str, ...], rng: np.random.Generator | None = None) -> Route:
        """Resolve a route config value: a name of :data:`NAMED_ROUTES`, ``"random"`` or a node list."""
        if isinstance(route, str):
            if route == "random":
                if rng is None:
                    raise ValueError("route 'random' needs a random generator")
                return self.random_route(rng)
            if route not in NAMED_ROUTES:
                allowed = [*NAMED_ROUTES, "random", "a list of node names"]
                raise InputError(f"config 'route': unknown route {route!r}; allowed: {allowed}")
            return self.route(NAMED_ROUTES[route], route)
        return self.route(route, "custom")


@lru_cache(maxsize=4)
def default_town() -> TownMap:
    """The default town, built once per process (it is immutable after construction)."""
    return TownMap()
