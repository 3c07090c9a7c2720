"""Test helpers: env factories and a privileged route-following controller."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sirl.envs import TownEnv
from sirl.envs.dynamics import RED

QUIET = {"traffic": "none", "pedestrians": False, "obstacles": False}
# with green = 1000 s a junction's cycle is 3 * 1005 s: arm k is green on [1005 k, 1005 k + 1000) s
LONG_GREEN = {"light_green_s": 1000.0, "light_amber_s": 3.0, "light_all_red_s": 2.0}
LONG_PERIOD = 1005.0


def make_env(seed: int = 0, **config) -> TownEnv:
    env = TownEnv(config=config)
    env.reset(seed=seed)
    return env


def force_light(env: TownEnv, junction: str, arm: int, green: bool) -> None:
    """With :data:`LONG_GREEN` timings, hold ``arm`` of ``junction`` green (or red) for ~1000 s."""
    jid = env.town.junction_names.index(junction)
    n_arms = int(env.town.junction_arms[jid])
    active = arm if green else (arm + 1) % n_arms  # another arm's green phase keeps this arm red
    env.light_offsets[jid] = (active * LONG_PERIOD - env.time) % (LONG_PERIOD * n_arms)
    env.lights = env._lights()
    assert (env.lights[jid, arm] == RED) != green


def place_ego(env: TownEnv, s: float, speed: float = 0.0) -> None:
    """Put the ego on its route's centre line at route position ``s`` [m], heading along it, at ``speed``."""
    poly = env.route.polyline
    (p,), (h,) = poly.at(np.array([s]))
    env.ego[:] = [p[0], p[1], h, speed]
    env._hint = int(np.searchsorted(poly.s, s))
    env._track_route()


def pursuit_action(env: TownEnv, target_speed: float = 10.0, offset: float = 0.0, curve_speed: float = 6.0):
    """Pure pursuit along the route centre line shifted ``offset`` m to the right, plus a speed controller.

    Slows to ``curve_speed`` where the route turns within the next 20 m. Returns ``(steer, throttle)``.
    """
    x, y, h, v = env.ego
    route = env.route
    look = max(4.0, 0.9 * v)
    (p,), (hp,) = route.polyline.at(np.array([env.route_s + look]))
    p = p + offset * np.array([-np.sin(hp), np.cos(hp)])
    dx, dy = p[0] - x, p[1] - y
    alpha = np.arctan2(dy, dx) - h
    alpha = (alpha + np.pi) % (2 * np.pi) - np.pi
    ld = max(np.hypot(dx, dy), 1e-3)
    wb = env.ego_params.wheelbase
    delta = np.arctan2(2.0 * wb * np.sin(alpha), ld)
    steer = float(np.clip(delta / env.ego_params.max_steer, -1.0, 1.0))
    _, hs = route.polyline.at(env.route_s + np.array([0.0, 10.0, 20.0]))
    turning = np.max(np.abs((hs - hs[0] + np.pi) % (2 * np.pi) - np.pi)) > 0.2
    vt = min(target_speed, curve_speed) if turning else target_speed
    if v > vt + 1.0:
        throttle = 0.0
    else:
        throttle = float(np.clip(vt / 15.0 + 0.3 * (vt - v), 0.01, 1.0))
    return np.array([steer, throttle])


def drive(env: TownEnv, until, max_steps: int = 2000, **kw):
    """Step with :func:`pursuit_action` until ``until(env, info)`` or the episode ends.

    Returns the list of ``(reward, terminated, truncated, info)`` of every step.
    """
    out = []
    for _ in range(max_steps):
        _, r, term, trunc, info = env.step(pursuit_action(env, **kw))
        out.append((r, term, trunc, info))
        if term or trunc or until(env, info):
            break
    return out


RUN_ARGS = (
    "progress_bar",
    "record_first_episode",
    "callbacks",
    "checkpoint_every",
    "resume",
    "eval_every",
    "eval_episodes",
    "log_every",
    "force",
)


def train(method, route, steps, seed, out, sigma_psi=None, traffic="dense", env_config=None, **kw):
    """:func:`sirl.training.train` of the spec these arguments name (the rest of ``kw``: hyper-parameters)."""
    from sirl.common.spec import train_spec
    from sirl.training import train as train_run

    run = {k: kw.pop(k) for k in RUN_ARGS if k in kw}
    return train_run(train_spec(method, route, seed, steps, sigma_psi, traffic, env_config, kw), out, **run)


class Crash(BaseCallback):
    """A stable-baselines3 callback that raises at env step ``at``: an interrupted run, in-process."""

    def __init__(self, at: int) -> None:
        super().__init__()
        self.at = at

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.at:
            raise RuntimeError(f"crash at step {self.num_timesteps}")
        return True


# -- small runs for the tests of run directories, checkpoints and resuming --------------------------------------
ENV = {"time_limit_s": 8.0}  # 80 steps per episode at most: several episodes per run
STEPS = 400  # env steps of a :func:`train_args` run (learning starts at step 100)


def train_args(out, method: str, seed: int = 0, steps: int = STEPS, *extra: str) -> list[str]:
    """``sirl train`` arguments of a small run (light traffic, short episodes, 32x32 networks)."""
    import json

    return ["train", "--method", method, "--route", "route03", "--steps", str(steps), "--seed", str(seed),
            "--out", str(out), "--traffic", "light", "--env-config", json.dumps(ENV), "--net-arch", "32,32",
            "--no-progress", *(["--n-agents", "2"] if method == "sirl" else []), *extra]  # fmt: skip


def train_kwargs(method: str) -> dict:
    """The same run as :func:`train_args`, for :func:`sirl.training.train`."""
    kw = {"traffic": "light", "env_config": dict(ENV), "net_arch": [32, 32]}
    return {**kw, "n_agents": 2} if method == "sirl" else kw


def assert_same_run(a, b) -> None:
    """Byte-equal ``episodes.csv`` and exactly equal network parameters (every tensor of the policy)."""
    import filecmp

    import torch

    from sirl.training import load

    assert filecmp.cmp(a / "episodes.csv", b / "episodes.csv", shallow=False), "episodes.csv differ"
    sa, sb = load(a)[0].policy.state_dict(), load(b)[0].policy.state_dict()
    assert sa.keys() == sb.keys()
    for k in sa:
        assert torch.equal(sa[k], sb[k]), f"policy parameter {k} differs"


# The quick run: 30 steps of SAC on route03 without traffic, 2-second episodes, 16x16 networks (tests/conftest.py's
# ``runs`` holds finished ones). QUICK_ARGS and QUICK_KW are its arguments on the command line and for :func:`train`.
QUICK_ARGS = ["--route", "route03", "--steps", "30", "--seed", "1", "--traffic", "none", "--env-config",
              '{"time_limit_s": 2}', "--net-arch", "16,16", "--no-progress"]  # fmt: skip
QUICK_KW = {"traffic": "none", "env_config": {"time_limit_s": 2}, "net_arch": [16, 16]}
QUICK_DIR = ["--method", "sac", *QUICK_ARGS, "--out", "{dir}"]  # the quick SAC run into "{dir}"


def quick_run(out, method: str = "sac", *extra: str) -> list[str]:
    """``sirl train`` of a 30-step run of ``method`` into ``out``, ``extra`` options appended (later ones win)."""
    return ["train", "--method", method, *QUICK_ARGS, "--out", str(out), *extra]


def quick_args(*changes: str, resume: bool = False) -> list[str]:
    """``train`` with :data:`QUICK_DIR` arguments, ``changes`` (option, value, ...) replacing or adding options."""
    args = list(QUICK_DIR)
    for opt, value in zip(changes[::2], changes[1::2], strict=True):
        if opt in args:
            args[args.index(opt) + 1] = value
        else:
            args += [opt, value]
    return ["train", *args, *(["--resume"] if resume else [])]


def copy_run(runs, name: str, to):
    """A copy at ``to`` of the run ``name`` of tests/conftest.py's ``runs`` (to change it)."""
    import shutil

    shutil.copytree(runs / name, to)
    return to


def one_line(capsys) -> str:
    """What the command wrote to stderr: exactly one line, no traceback."""
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def tree(d) -> dict[str, bytes]:
    """Every file under ``d`` (lock files aside) with its bytes."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file() and
            p.name != ".writer.lock"}  # fmt: skip


def thesis(d):
    """A directory that is no run but has the names of a run's files in it."""
    (d / "checkpoints" / "thesis").mkdir(parents=True)
    (d / "checkpoints" / "thesis" / "chapter1.tex").write_text("\\chapter{One}")
    (d / "model.zip").write_bytes(b"my own zip")
    (d / "episodes.csv").write_text("mine\n")
    return d
