"""The town map and its routes."""

import numpy as np
import pytest

from sirl.envs import NAMED_ROUTES, TownEnv
from sirl.envs.geometry import wrap_to_pi
from sirl.envs.town import CONNECTOR, LEFT, RIGHT, ROAD, TownLayout, TownMap, default_town

TOWN = default_town()
TRAINING = ["route00", "route01", "route02", "route03"]


def test_every_lane_connects_to_its_successors():
    n_links = 0
    for lane in TOWN.lanes:
        assert lane.successors, f"lane {lane.name} is a dead end"
        end, h_end = lane.polyline.points[-1], lane.polyline.heading[-1]
        for sid in lane.successors:
            succ = TOWN.lanes[sid]
            np.testing.assert_allclose(succ.polyline.points[0], end, atol=1e-6, err_msg=f"{lane.name}->{succ.name}")
            assert abs(wrap_to_pi(succ.polyline.heading[0] - h_end)) < 1e-6, f"{lane.name}->{succ.name}"
            # and the highway-env lane objects agree with the samples
            np.testing.assert_allclose(succ.lane.position(0.0, 0.0), end, atol=1e-6)
            n_links += 1
    # every road lane ends in a T-junction (2 ways on) or a corner (1 way on); connectors lead to one road
    for lane in TOWN.lanes:
        if lane.kind == ROAD:
            assert len(lane.successors) == (2 if lane.dst in TOWN.junctions else 1)
        else:
            assert lane.kind == CONNECTOR and len(lane.successors) == 1
    assert n_links > len(TOWN.lanes)


def test_nodes_are_t_junctions_or_right_angle_corners():
    n_t = n_corner = 0
    for n, (x, y) in TOWN.layout.nodes.items():
        dirs = []
        for m in TOWN.neighbours(n):
            d = np.subtract(TOWN.layout.nodes[m], (x, y))
            dirs.append(d / np.linalg.norm(d))
        dots = [float(np.dot(dirs[i], dirs[j])) for i in range(len(dirs)) for j in range(i)]
        if len(dirs) == 3:
            # exactly one straight-through pair, the third arm at 90 degrees to both
            assert sorted(np.round(dots, 9)) == [-1.0, 0.0, 0.0], n
            assert n in TOWN.junctions and len(TOWN.junctions[n]) == 3
            n_t += 1
        else:
            assert len(dirs) == 2 and abs(dots[0]) < 1e-9, f"{n}: {len(dirs)} arms, dots {dots}"
            assert n not in TOWN.junctions
            n_corner += 1
    assert (n_t, n_corner) == (8, 4)


def test_signals_only_at_junction_approaches():
    for lane in TOWN.lanes:
        if lane.kind == ROAD and lane.dst in TOWN.junctions:
            j, arm = lane.signal
            assert j == lane.dst and TOWN.junctions[j][arm] == lane.src
        else:
            assert lane.signal is None


def test_bad_layouts_are_refused():
    nodes = {"a": (0.0, 0.0), "b": (100.0, 0.0), "c": (100.0, 100.0), "d": (0.0, 100.0), "e": (50.0, 50.0)}
    with pytest.raises(ValueError, match="axis-aligned"):
        TownMap(TownLayout(nodes=nodes, roads=(("a", "b"), ("b", "c"), ("c", "d"), ("d", "a"), ("a", "e"))))
    with pytest.raises(ValueError, match=r"'zz'.*unknown node"):
        TownMap(TownLayout(nodes=nodes, roads=(("a", "zz"),)))


@pytest.mark.parametrize("name", [*TRAINING, "test"])
def test_named_route_is_valid(name):
    r = TOWN.named_route(name)
    assert r.nodes == NAMED_ROUTES[name]
    assert 400.0 <= r.length <= 1000.0
    assert len(r.junctions) >= 3
    assert all(j in TOWN.junctions for j in r.junctions)
    # consecutive lanes of the route are connected
    for a, b in zip(r.lane_ids[:-1], r.lane_ids[1:], strict=True):
        assert b in TOWN.lanes[a].successors
    # the stop lines are in route order, on the route and at its junctions
    s_stop = [s for s, _, _ in r.stop_lines]
    assert s_stop == sorted(s_stop) and all(0 < s < r.length for s in s_stop)
    assert {j for _, j, _ in r.stop_lines} <= set(r.junctions) | {r.nodes[-1]}


def test_routes_turn_both_ways():
    turns = {t for name in NAMED_ROUTES for t in TOWN.named_route(name).turns}
    assert LEFT in turns and RIGHT in turns


def test_route_turn_direction_matches_geometry():
    # route00 turns at C1 from westbound-road B1->C1 (heading +x) north to C0 (heading -y): a left turn
    r = TOWN.named_route("route00")
    k = r.nodes.index("C1") - 1
    assert r.turns[k] == LEFT
    # and at C0 from northbound to eastbound: a right turn
    assert r.turns[r.nodes.index("C0") - 1] == RIGHT


def _shared_m(a, b):
    common = set(a.lane_ids) & set(b.lane_ids)
    return sum(TOWN.lanes[i].length for i in common)


@pytest.mark.parametrize("train", TRAINING)
def test_test_route_is_mostly_unseen(train):
    assert _shared_m(TOWN.named_route("test"), TOWN.named_route(train)) <= 150.0


def test_shared_length_helper_is_sensitive():
    r = TOWN.named_route("route00")
    assert _shared_m(r, r) == pytest.approx(sum(TOWN.lanes[i].length for i in set(r.lane_ids)))


@pytest.mark.parametrize("seed", range(20))
def test_random_routes_are_valid(seed):
    r = TOWN.random_route(np.random.default_rng(seed))
    assert 400.0 <= r.length <= 1000.0
    assert len(r.junctions) >= 3
    for a, b in zip(r.nodes[:-1], r.nodes[1:], strict=True):
        assert b in TOWN.neighbours(a)
    for a, c in zip(r.nodes[:-2], r.nodes[2:], strict=True):
        assert a != c  # no U-turn
    # seeded: the same seed draws the same route
    assert TOWN.random_route(np.random.default_rng(seed)).nodes == r.nodes


def test_random_routes_vary():
    assert len({TOWN.random_route(np.random.default_rng(s)).nodes for s in range(20)}) >= 10


@pytest.mark.parametrize(
    ("nodes", "bad"),
    [
        (("A1", "Z9", "B1"), "Z9"),  # unknown node
        (("A0", "E0"), "E0"),  # not adjacent
        (("A1", "B1", "A1", "A0"), "U-turn"),  # U-turn at B1
        (("A1",), "A1"),  # too short
    ],
)
def test_bad_routes_raise(nodes, bad):
    with pytest.raises(ValueError, match=bad):
        TOWN.route(nodes)


def test_non_adjacent_message_names_both_nodes():
    with pytest.raises(ValueError, match=r"'A0'.*'E0'"):
        TOWN.route(("A0", "E0"))


def test_u_turn_message_names_the_node():
    with pytest.raises(ValueError, match="U-turn at 'B1'"):
        TOWN.route(("A1", "B1", "A1"))


def test_bad_route_in_env_config_raises():
    with pytest.raises(ValueError, match="Q7"):  # highway-env's constructor already resets
        TownEnv(config={"route": ["A1", "Q7"]}).reset(seed=0)
    env = TownEnv(config={"traffic": "none"})
    with pytest.raises(ValueError, match=r"'B1'.*'E1'"):
        env.reset(seed=0, options={"config": {"route": ["A1", "B1", "E1"]}})


def test_custom_node_route_in_env():
    env = TownEnv(config={"route": ["A1", "B1", "C1"], "traffic": "none"})
    env.reset(seed=0)
    assert env.route.nodes == ("A1", "B1", "C1") and env.route.junctions == ("B1",)
