"""The ``sirl`` command line (also ``python -m sirl``).

Bad arguments exit with code 2 and a one-line message naming the argument and
what is allowed (:class:`sirl.errors.InputError`, checked before anything runs
where possible); a run that fails exits with 1 (``SIRL_DEBUG=1``: the traceback);
Ctrl-C exits with 130 and one line, never in the middle of a save.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Callable

import numpy as np

from sirl import interrupts, limits
from sirl.envs.config import TRAFFIC, WEATHERS
from sirl.envs.town import NAMED_ROUTES
from sirl.errors import InputError

DRIVERS = ("dense-expert", "sparse-expert", "random")
ROUTES = [*NAMED_ROUTES, "random"]


class UsageError(Exception):
    """A bad command-line argument (exit code 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        raise UsageError(message)


def _number(name: str, cast: type, minimum: float, strict: bool) -> Callable[[str], float]:
    """An argparse type: ``cast(text)``, finite, above ``minimum`` (or at least it, when not ``strict``)."""
    allowed = f"{'an integer' if cast is int else 'a number'} {'>' if strict else '>='} {minimum:g}"

    def parse(text: str):
        try:
            value = cast(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be {allowed}, got {text!r}") from None
        if not (math.isfinite(value) and (value > minimum if strict else value >= minimum)):  # ints of any size
            raise argparse.ArgumentTypeError(f"{name} must be {allowed}, got {text!r}")
        if too_big := limits.flag_error(name, value):  # upper bounds: sirl.limits.FLAG_MAX
            raise argparse.ArgumentTypeError(too_big)
        return value

    return parse


def _positive_int(name: str) -> Callable[[str], int]:
    return _number(name, int, 1, strict=False)


def _positive_float(name: str) -> Callable[[str], float]:
    return _number(name, float, 0, strict=True)


_seed = _number("--seed", int, 0, strict=False)


def _route(text: str) -> str | list[str]:
    if text in ROUTES:
        return text
    if "," in text:  # a list of node names, checked by the env
        return [n.strip() for n in text.split(",")]
    raise argparse.ArgumentTypeError(f"invalid route {text!r}; allowed: {ROUTES} or comma-separated node names")


def _env_config(text: str) -> dict:
    """``--env-config``: a JSON object of extra env config keys (checked by the env itself)."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        raise argparse.ArgumentTypeError(f"invalid JSON {text!r} ({e}); allowed: a JSON object") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"invalid value {text!r}; allowed: a JSON object of env config keys")
    for key in ("route", "traffic"):
        if key in value:
            raise argparse.ArgumentTypeError(f"key {key!r} in {text!r}; allowed: other env config keys (use --{key})")
    return value


def _net_arch(text: str) -> list[int]:
    """``--net-arch``: hidden layer widths, e.g. ``64,64``."""
    try:
        widths = [int(w) for w in text.split(",")]
    except ValueError:
        widths = []
    if not widths or min(widths) < 1:
        raise argparse.ArgumentTypeError(f"invalid value {text!r}; allowed: comma-separated integers >= 1, e.g. 64,64")
    if too_big := limits.net_arch_error(widths, text):
        raise argparse.ArgumentTypeError(too_big)
    return widths


def _driver(text: str) -> str:
    if text in DRIVERS:
        return text
    raise argparse.ArgumentTypeError(f"invalid driver {text!r}; allowed: {list(DRIVERS)}")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="sirl", description="Sparse Imitation RL on a highway-env town.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def scenario(q: argparse.ArgumentParser) -> None:
        q.add_argument("--route", type=_route, default="route00", help=f"one of {ROUTES} or comma-separated nodes")
        q.add_argument("--driver", type=_driver, default="dense-expert", help=f"who drives: one of {list(DRIVERS)}")
        q.add_argument("--seed", type=_seed, default=0, help="seed of the first episode (episode i uses seed + i)")
        q.add_argument("--traffic", choices=list(TRAFFIC), default="light")
        q.add_argument("--weather", choices=[*WEATHERS, "random"], default="clear")
        q.add_argument("--interval-m", type=_positive_float("--interval-m"), default=5.0, help="sparse expert")
        q.add_argument("--mode", choices=["hold", "gap"], default="hold", help="sparse expert between queries")
        q.add_argument("--n-samples", type=_positive_int("--n-samples"), default=8, help="sparse expert MC samples")

    d = sub.add_parser("drive", help="drive episodes and print their metrics")
    scenario(d)
    d.add_argument("--episodes", type=_positive_int("--episodes"), default=1)
    d.add_argument("--json", action="store_true", help="one JSON object of metrics per episode")

    r = sub.add_parser("render", help="drive one episode and write it as a GIF")
    scenario(r)
    r.add_argument("--out", required=True, help="output file, .gif")
    r.add_argument("--seconds", type=_positive_int("--seconds"), default=30, help="at most this many seconds")
    r.add_argument("--view", choices=["ego", "town"], default="ego")
    r.add_argument("--fps", type=_positive_int("--fps"), default=10)
    r.add_argument("--every", type=_positive_int("--every"), default=1, help="keep every n-th frame")
    r.add_argument("--size", type=_positive_int("--size"), default=600, help="frame width and height [px]")
    t = sub.add_parser("train", help="train a method; writes DIR/episodes.csv and DIR/model.zip")
    t.add_argument("--method", choices=["sirl", "sac", "residual", "kl"], default="sirl")
    t.add_argument("--route", type=_route, default="route00")
    t.add_argument("--steps", type=_positive_int("--steps"), required=True, help="env steps")
    t.add_argument("--seed", type=_seed, default=0)
    t.add_argument("--out", required=True, help="run directory")
    t.add_argument(
        "--sigma-prior",
        type=_positive_float("--sigma-prior"),
        default=None,
        help="the prior's std in normalised units (SIRL, kl); default: SIRL 0.01, kl 0.1",
    )
    t.add_argument("--n-agents", type=_positive_int("--n-agents"), default=3, help="SIRL's ensemble size")
    t.add_argument("--fusion-space", choices=["pretanh", "action", "raw-prior"], default=None,
                   help="SIRL: where the policy and the prior are fused (default pretanh)")  # fmt: skip
    t.add_argument("--rl-uncertainty", choices=["total", "epistemic"], default=None,
                   help="SIRL: the RL policy's std in the fusion (default total)")  # fmt: skip
    t.add_argument("--bc-weight", type=_number("--bc-weight", float, 0, strict=False), default=None,
                   help="SIRL: weight of TD3+BC's cloning term in the actor loss (default 0)")  # fmt: skip
    t.add_argument("--traffic", choices=list(TRAFFIC), default="dense")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--env-config", type=_env_config, default=None, help='extra env config, JSON: {"time_limit_s": 8}')
    t.add_argument("--net-arch", type=_net_arch, default=None, help="hidden layer widths (default 256,256)")
    every = _positive_int("--checkpoint-every")
    t.add_argument("--checkpoint-every", type=every, default=None, help="a checkpoint every N env steps")
    t.add_argument("--resume", action="store_true", help="go on from the last checkpoint in DIR (same arguments)")

    e = sub.add_parser("evaluate", help="drive episodes with a trained model")
    e.add_argument("run_dir", help="a directory written by sirl train")
    e.add_argument("--route", type=_route, default="route00")
    e.add_argument("--episodes", type=_positive_int("--episodes"), default=1)
    e.add_argument("--seed", type=_seed, default=1000)
    e.add_argument("--mode", choices=["fused", "rl-only"], default="fused")
    e.add_argument("--traffic", choices=list(TRAFFIC), default=None)
    e.add_argument("--json", action="store_true")
    return p


def train_cmd(args) -> int:
    from pathlib import Path

    from sirl.training import train

    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise UsageError(f"argument --out: {args.out!r} is a file; allowed: a run directory")
    finished = args.resume and (Path(args.out) / "model.zip").exists()  # train() checks run.json matches
    kw = {"n_agents": args.n_agents} if args.method == "sirl" else {}
    for name in ("fusion_space", "rl_uncertainty", "bc_weight"):  # only when given: run.json stays as before
        if getattr(args, name) is not None:
            if args.method != "sirl":
                raise UsageError(f"argument --{name.replace('_', '-')}: only for --method sirl, got {args.method!r}")
            kw[name] = getattr(args, name)
    if args.net_arch is not None:
        kw["net_arch"] = args.net_arch
    _, rows = train(args.method, args.route, args.steps, args.seed, args.out, sigma_prior=args.sigma_prior,
                    traffic=args.traffic, progress_bar=not args.no_progress, env_config=args.env_config,
                    checkpoint_every=args.checkpoint_every, resume=args.resume, **kw)  # fmt: skip
    if finished:
        print(f"{args.out} is already complete: model.zip and episodes.csv ({len(rows)} episodes); nothing to do")
    else:
        print(f"wrote {args.out}/model.zip and {args.out}/episodes.csv ({len(rows)} episodes)")
    return 0


def evaluate_cmd(args) -> int:
    from sirl.training import evaluate

    rows = evaluate(args.run_dir, args.route, args.episodes, args.seed, args.mode, args.traffic)
    _print_rows(rows, args.json)
    return 0


def _print_rows(rows: list[dict], as_json: bool) -> None:
    if as_json:
        for row in rows:
            print(json.dumps(row), flush=True)
        return
    import pandas as pd

    with pd.option_context("display.width", 200, "display.max_columns", 30, "display.precision", 2):
        print(pd.DataFrame(rows).set_index("episode").to_string())


def _make_env(args, render_mode=None, extra=None):
    import gymnasium as gym

    import sirl  # noqa: F401  (registers the env)

    config = {"route": args.route, "traffic": args.traffic, "weather": args.weather, **(extra or {})}
    return gym.make("sirl/Town-v0", config=config, render_mode=render_mode)


def _policy(args, env, seed: int):
    """A fresh driver for one episode: ``obs -> action``."""
    if args.driver == "random":
        rng = np.random.default_rng(seed)
        low, high = env.action_space.low, env.action_space.high
        return lambda obs: rng.uniform(low, high)
    from sirl.experts import DenseExpert, SparseExpert

    if args.driver == "dense-expert":
        expert = DenseExpert(env)
    else:
        expert = SparseExpert(env, interval_m=args.interval_m, mode=args.mode, n_samples=args.n_samples, seed=seed)
    return lambda obs: expert.act()


def drive(args) -> int:
    env = _make_env(args)
    rows = []
    for ep in range(args.episodes):
        seed = args.seed + ep
        obs, info = env.reset(seed=seed)
        act = _policy(args, env, seed)
        done = False
        while not done:
            obs, _, term, trunc, info = env.step(act(obs))
            done = term or trunc
        row = {"episode": ep, "seed": seed, "route": info["route"], "weather": info["weather"], **info["metrics"]}
        rows.append(row)
    env.close()
    _print_rows(rows, args.json)
    return 0


def render(args) -> int:
    import imageio.v2 as imageio

    if not args.out.lower().endswith(".gif"):
        raise UsageError(f"argument --out: expected a .gif file, got {args.out!r}")
    extra = {"render_view": args.view, "screen_width": args.size, "screen_height": args.size}
    env = _make_env(args, "rgb_array", extra)
    obs, info = env.reset(seed=args.seed)
    act = _policy(args, env, args.seed)
    frames = [env.render()]
    steps = args.seconds * env.unwrapped.config["policy_frequency"]
    for k in range(1, steps + 1):
        obs, _, term, trunc, info = env.step(act(obs))
        if k % args.every == 0 or term or trunc:
            frames.append(env.render())
        if term or trunc:
            break
    env.close()
    from pathlib import Path

    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(args.out).with_suffix(".tmp.gif")
    try:
        imageio.mimsave(tmp, frames, duration=1000 * args.every / args.fps, loop=0)
        tmp.replace(args.out)  # atomic: a half-written GIF is never left under the final name
    finally:
        tmp.unlink(missing_ok=True)  # whatever failed, no X.tmp.gif left behind
    print(f"wrote {args.out}: {len(frames)} frames, metrics {json.dumps(info['metrics'])}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        limits.check_args(args)  # --out, seed ranges, the env config: before anything runs or is written
        commands = {"drive": drive, "render": render, "train": train_cmd, "evaluate": evaluate_cmd}
        return commands[args.command](args)
    except (UsageError, InputError) as e:  # bad input only: any other ValueError is a failed run (exit 1)
        print(f"sirl: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        interrupts.quiet_exit()  # a second Ctrl-C while the interpreter shuts down prints nothing
        print("sirl: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # a run that failed: one line; SIRL_DEBUG=1 shows the traceback
        if os.environ.get("SIRL_DEBUG") == "1":
            raise
        print(f"sirl: run failed: {type(e).__name__}: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
