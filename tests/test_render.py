"""Rendering: frame shape, readout, legend, zoom, visible pedestrians, the ego's ring, and no effect on the episode."""

import re
from pathlib import Path

import numpy as np
import pygame
import pytest
from helpers import QUIET, one_line, pursuit_action
from highway_env.road.graphics import WorldSurface

from sirl.cli import main
from sirl.envs import TownEnv
from sirl.envs.render import (
    EGO_COLOR,
    EGO_MARK_COLOR,
    EGO_RING_PX,
    GRASS,
    PED_COLORS,
    TEXT_COLOR,
    draw_pedestrian,
    readout_lines,
    to_px,
)
from sirl.envs.traffic import Pedestrians


def rgb_env(seed: int = 0, **config) -> TownEnv:
    env = TownEnv(config=config, render_mode="rgb_array")
    env.reset(seed=seed)
    return env


def has(frame: np.ndarray, color) -> np.ndarray:
    """Mask of the pixels of exactly ``color``."""
    return np.all(frame == np.array(color, dtype=np.uint8), axis=-1)


def extent(mask: np.ndarray) -> tuple[int, int]:
    """(height, width) of the bounding box of a mask's pixels."""
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    if not len(rows):
        return 0, 0
    return rows[-1] - rows[0] + 1, cols[-1] - cols[0] + 1


@pytest.mark.parametrize(
    ("view", "zoom", "width", "height"),
    [("ego", 1.0, 600, 600), ("town", 1.0, 600, 600), ("ego", 2.5, 320, 200), ("town", 3.0, 200, 320)],
)
def test_frame_shape_and_dtype(view, zoom, width, height):
    env = rgb_env(render_view=view, render_zoom=zoom, screen_width=width, screen_height=height, traffic="light")
    env.step(np.array([0.0, 0.5]))
    frame = env.render()
    assert frame.shape == (height, width, 3) and frame.dtype == np.uint8


def test_readout_is_drawn_and_can_be_turned_off():
    env = rgb_env(**QUIET)
    on = env.render()
    env.config["render_readout"] = False
    off = env.render()
    corner = (slice(0, 150), slice(0, 250))  # the readout's panel, top left
    assert (on[corner] != off[corner]).any()
    assert has(on[corner], TEXT_COLOR).sum() > 100
    assert not has(off[corner], TEXT_COLOR).any()


def test_legend_is_drawn_and_can_be_turned_off():
    env = rgb_env(**QUIET)
    on = env.render()
    env.config["render_legend"] = False
    off = env.render()
    corner = (slice(450, 600), slice(400, 600))  # the legend, bottom right
    assert has(on[corner], TEXT_COLOR).sum() > 100 and not has(off[corner], TEXT_COLOR).any()
    assert has(on, PED_COLORS[Pedestrians.WAITING]).any()  # its pedestrian symbol (no pedestrians here)


def test_overlay_line_changes_the_readout():
    env = rgb_env(**QUIET)
    plain = env.render()
    env.render_overlay = {"w": "1.2e-4"}
    with_w = env.render()
    diff = np.any(plain != with_w, axis=-1)
    rows = np.flatnonzero(diff.any(1))
    assert diff.any() and rows.max() < 300 and np.flatnonzero(diff.any(0)).max() < 300  # in the top-left panel
    assert readout_lines(env)[-1] == ("w", "1.2e-4")
    env.render_overlay = {"sigma": 0.123456}
    assert readout_lines(env)[-1] == ("sigma", "0.1235")


def test_overlay_must_be_a_dict():
    env = rgb_env(**QUIET)
    env.render_overlay = ["w", 1]
    with pytest.raises(ValueError, match="render_overlay"):
        env.render()


def test_readout_shows_the_running_metrics():
    env = rgb_env(seed=1, traffic="light")
    for _ in range(30):
        _, _, _, _, info = env.step(pursuit_action(env))
    m, lines = info["metrics"], dict(readout_lines(env))
    assert lines["t"] == f"{env.time:.1f} s" == "3.0 s"
    assert lines["speed"] == f"{3.6 * info['speed']:.1f} km/h" and info["speed"] > 1.0
    assert lines["TR"] == f"{m['total_reward']:+.2f}"
    assert lines["RC"] == f"{m['route_completion']:.1f} %" and m["route_completion"] > 0
    assert lines["collisions"] == str(m["collisions"])
    kinds = (m["collisions_vehicle"], m["collisions_pedestrian"], m["collisions_static"])
    assert lines["  veh/ped/static"] == "{}/{}/{}".format(*kinds)
    assert lines["red lights"] == str(m["red_lights"])


def test_pedestrian_helper_draws_at_least_a_minimum_size():
    surface = WorldSurface((100, 100), 0, pygame.Surface((100, 100)))
    for scaling in (1.0, 4.0):  # the town view's and the default ego view's px/m
        surface.scaling = scaling
        surface.move_display_window_to(np.array([0.0, 0.0]))
        surface.fill(GRASS)
        draw_pedestrian(surface, np.array([0.0, 0.0]), PED_COLORS[Pedestrians.WALKING])
        frame = np.moveaxis(pygame.surfarray.array3d(surface), 0, 1)
        drawn = ~has(frame, GRASS)
        assert min(extent(drawn)) >= 6
        assert min(extent(has(frame, PED_COLORS[Pedestrians.WALKING]))) >= 4  # its fill, inside the outline


def test_pedestrian_in_the_ego_view_is_visible():
    env = rgb_env(traffic="none", obstacles=False, pedestrians=2, show_route=False)
    ped = env.peds.pos[0].copy()
    env.ego[:2] = ped + np.array([10.0, 0.0])  # the pedestrian 40 px left of the frame's centre
    frame = env.render()
    x, y = to_px(env._renderer.surface, ped).round().astype(int)
    assert abs(x - 260) <= 1 and abs(y - 300) <= 1
    window = frame[y - 10 : y + 11, x - 10 : x + 11]
    assert min(extent(has(window, PED_COLORS[int(env.peds.state[0])]))) >= 5
    assert min(extent(~has(window, frame[y - 10, x - 10]))) >= 6  # fill and outline


def test_zoom_scales_the_ego_view_only():
    env = rgb_env(render_legend=False, **QUIET)  # the legend's ego symbol has the ego's colour
    base = has(env.render(), EGO_COLOR).sum()
    env.config["render_zoom"] = 2.0
    assert has(env.render(), EGO_COLOR).sum() > 3 * base
    env.config["render_view"] = "town"
    town_zoomed = env.render()
    env.config["render_zoom"] = 1.0
    assert np.array_equal(env.render(), town_zoomed)


def test_town_view_rings_the_ego():
    env = rgb_env(render_view="town", render_legend=False, traffic="light")
    frame = env.render()
    cx, cy = to_px(env._renderer.surface, env.ego[:2])
    ys, xs = np.nonzero(has(frame, EGO_MARK_COLOR))
    assert len(xs) > 50
    assert np.all(np.hypot(xs - cx, ys - cy) <= EGO_RING_PX + 12)


@pytest.mark.parametrize(
    ("config", "key", "value"),
    [
        ({"render_zoom": 0.1}, "render_zoom", "0.1"),
        ({"render_zoom": 9}, "render_zoom", "9"),
        ({"render_zoom": float("nan")}, "render_zoom", "nan"),
        ({"render_zoom": "2"}, "render_zoom", "'2'"),
        ({"render_zoom": True}, "render_zoom", "True"),
        ({"render_readout": "yes"}, "render_readout", "'yes'"),
        ({"render_readout": 1}, "render_readout", "1"),
        ({"render_legend": None}, "render_legend", "None"),
    ],
)
def test_bad_render_keys_name_key_value_and_what_is_allowed(config, key, value):
    with pytest.raises(ValueError, match=re.escape(repr(key))) as err:
        TownEnv(config=config)
    assert f"bad value {value}" in str(err.value) and "allowed" in str(err.value)


def test_rendering_leaves_the_episode_unchanged():
    config = {"traffic": "dense", "route": "route00"}
    drawn, plain = rgb_env(seed=3, **config), TownEnv(config=config)
    plain.reset(seed=3)
    drawn.render_overlay = {"w": 1e-4}
    for k in range(40):
        drawn.config["render_view"] = ("ego", "town")[k % 2]
        drawn.render()
        a = pursuit_action(plain)
        np.testing.assert_array_equal(pursuit_action(drawn), a)
        o1, r1, t1, u1, i1 = drawn.step(a)
        o2, r2, t2, u2, i2 = plain.step(a)
        assert o1.tobytes() == o2.tobytes() and (r1, t1, u1) == (r2, t2, u2) and i1["metrics"] == i2["metrics"]
    assert drawn.np_random.bit_generator.state == plain.np_random.bit_generator.state


def test_legend_gives_way_to_the_readout_in_a_small_frame():
    env = rgb_env(screen_width=120, screen_height=120, **QUIET)
    corner = (slice(80, 120), slice(70, 120))  # the legend's corner; the readout covers most of a 120 px frame
    both = env.render()[corner]
    env.config["render_readout"] = False
    legend_only = env.render()[corner]
    env.config["render_legend"] = False
    bare = env.render()[corner]
    assert np.array_equal(both, bare) and not np.array_equal(legend_only, bare)


# -- --out checked before rendering, no temporary GIF left ---------------------------------------------------------
def test_render_onto_a_directory_fails_before_rendering(tmp_path, monkeypatch, capsys):
    import sirl.cli

    def no_env(*a, **k):
        raise AssertionError("rendered before checking --out")

    monkeypatch.setattr(sirl.cli, "_make_env", no_env)
    (tmp_path / "X.gif").mkdir()
    assert main(["render", "--route", "route03", "--out", str(tmp_path / "X.gif")]) == 2
    assert "--out" in one_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["X.gif"], "no X.tmp.gif"


def test_a_failed_render_leaves_no_temporary_gif(tmp_path, monkeypatch, capsys):
    import imageio.v2 as imageio

    def broken(path, *a, **k):
        Path(path).write_bytes(b"GIF89a half")
        raise OSError("disk full")

    monkeypatch.setattr(imageio, "mimsave", broken)
    args = ["render", "--route", "route03", "--traffic", "none", "--seconds", "1", "--size", "64"]
    assert main([*args, "--out", str(tmp_path / "X.gif")]) == 1
    assert list(tmp_path.iterdir()) == []


def test_side_by_side_puts_two_episodes_under_their_labels_and_holds_the_shorter_ones_last_frame():
    from sirl.envs.render import side_by_side

    red, blue = np.zeros((40, 30, 3), np.uint8), np.zeros((40, 30, 3), np.uint8)
    red[..., 0], blue[..., 2] = 200, 200
    out = side_by_side([red, red, red], [blue], ("left", "right"))
    assert len(out) == 3 and out[0].shape[1] == 30 + 4 + 30 and out[0].shape[0] > 40, "a label bar above each"
    assert (out[2][-1, 34:] == blue[-1]).all() and (out[2][-1, :30] == red[-1]).all()
    bar = out[0][: out[0].shape[0] - 40, :30]
    assert len(np.unique(bar.reshape(-1, 3), axis=0)) > 1, "the label is written on its bar"
    with pytest.raises(ValueError, match="frames: bad value 0 and 1 frames"):
        side_by_side([], [blue], ("a", "b"))


def test_render_beside_drives_the_same_episode_with_the_other_driver(tmp_path, capsys):
    import imageio.v2 as imageio

    from sirl.cli import main

    out = tmp_path / "two.gif"
    args = ["render", "--route", "route03", "--traffic", "none", "--seconds", "2", "--size", "120"]
    assert main([*args, "--driver", "dense-expert", "--beside", "sparse-expert", "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "dense-expert metrics" in said and "sparse-expert metrics" in said
    frames = imageio.mimread(out)
    assert frames[0].shape[1] == 2 * 120 + 4
    assert main([*args, "--beside", "nobody", "--out", str(tmp_path / "x.gif")]) == 2
    assert "--beside: invalid driver 'nobody'" in capsys.readouterr().err and not (tmp_path / "x.gif").exists()
