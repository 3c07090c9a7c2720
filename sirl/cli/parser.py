"""The command line's parser: every subcommand's arguments, their types and their checks (each bad value named with
what is allowed, exit code 2). The commands themselves are in :mod:`sirl.cli`."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable

from sirl import __version__, registry
from sirl.common import limits
from sirl.common.precision import PRECISIONS
from sirl.config import LOG_EVERY, TRAFFIC_DEFAULT, PriorConfig
from sirl.envs.config import TRAFFIC, WEATHERS
from sirl.envs.town import NAMED_ROUTES
from sirl.episode import MODES

DRIVERS = (*registry.experts(), "random")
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
        if too_big := limits.flag_error(name, value):  # upper bounds: sirl.common.limits.FLAG_MAX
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


def _device(text: str) -> str:
    """``--device``: ``cpu``, ``cuda`` or ``cuda:N``, the latter two only where torch sees that GPU."""
    import re

    if text == "cpu":
        return text
    if not re.fullmatch(r"cuda(:\d+)?", text):
        raise UsageError(f"argument --device: invalid value {text!r}; allowed: cpu, cuda, cuda:N")
    import torch

    index = int(text.split(":")[1]) if ":" in text else 0
    if not torch.cuda.is_available() or index >= torch.cuda.device_count():
        found = torch.cuda.device_count() if torch.cuda.is_available() else 0
        raise UsageError(f"argument --device: {text!r} is not here (torch sees {found} CUDA device(s)); allowed: cpu")
    return text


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


def _keys(text: str) -> list[str] | dict[str, list[int]]:
    """``--hazard-keys``: the prior's flags, comma-separated, e.g. ``hazard,swerve`` (each holds every action
    dimension), or each with the dimensions it holds, e.g. ``hazard:1,swerve:0+1`` (a mapping)."""
    allowed = "comma-separated keys, e.g. hazard,swerve, or keys with action dimensions, e.g. hazard:1,swerve:0+1"
    items = [[part.strip() for part in item.partition(":")[::2]] for item in text.split(",")]  # [key, dims]
    keys = [key for key, _ in items]
    if not all(keys) or len(set(keys)) < len(keys):
        raise argparse.ArgumentTypeError(f"invalid value {text!r}; allowed: {allowed}")
    if ":" not in text:
        return keys
    try:
        return {key: [int(d) for d in dims.split("+")] for key, dims in items}
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid value {text!r}; allowed: {allowed}") from None


def _driver(text: str) -> str:
    if text in DRIVERS:
        return text
    raise argparse.ArgumentTypeError(f"invalid driver {text!r}; allowed: {list(DRIVERS)}")


class _Help(argparse.HelpFormatter):
    """``--help`` shows an option's default where it has one: not for a required flag, a switch or an option that
    is off (or the method's own) unless given, nor where its text already says it."""

    def _get_help_string(self, action) -> str:
        text = action.help or ""
        off = action.default is None or action.default is False or action.default == []
        quiet = off or action.required or action.default is argparse.SUPPRESS or not action.option_strings
        if quiet or "%(default)" in text or "default:" in text:
            return text
        return f"{text} (default: %(default)s)".strip()


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="sirl", description="Sparse Imitation RL on a highway-env town.", formatter_class=_Help)
    p.add_argument("--version", action="version", version=f"sirl {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def scenario(q: argparse.ArgumentParser) -> None:
        q.add_argument("--route", type=_route, default="route00", help=f"one of {ROUTES} or comma-separated nodes")
        q.add_argument("--driver", type=_driver, default=registry.role("reference"),
                       help=f"who drives: one of {list(DRIVERS)}")  # fmt: skip
        q.add_argument("--seed", type=_seed, default=0, help="seed of the first episode (episode i uses seed + i)")
        q.add_argument("--traffic", choices=list(TRAFFIC), default=TRAFFIC_DEFAULT, help="traffic density")
        q.add_argument("--weather", choices=[*WEATHERS, "random"], default="clear", help="weather preset")
        q.add_argument("--interval-m", type=_positive_float("--interval-m"), default=PriorConfig.interval_m,
                       help="sparse expert")  # fmt: skip
        q.add_argument(
            "--mode", choices=["hold", "gap"], default=PriorConfig.mode, help="sparse expert between queries"
        )
        q.add_argument("--n-samples", type=_positive_int("--n-samples"), default=PriorConfig.n_samples,
                       help="sparse expert MC samples")  # fmt: skip

    d = sub.add_parser("drive", help="drive episodes and print their metrics", formatter_class=_Help)
    scenario(d)
    d.add_argument("--episodes", type=_positive_int("--episodes"), default=1, help="episodes to drive")
    d.add_argument("--json", action="store_true", help="one JSON object of metrics per episode, then their summary")

    r = sub.add_parser("render", help="drive one episode (an expert's, or a trained run's) and write it as a GIF",
                       formatter_class=_Help)  # fmt: skip
    scenario(r)
    r.set_defaults(route=None)  # None: route00, or a --run's own route
    r.add_argument(
        "--run",
        default=None,
        metavar="DIR",
        help="a directory written by sirl train: its model drives (on its own route unless --route)",
    )
    r.add_argument("--run-mode", choices=list(MODES), default="fused", help="with --run: how the model is deployed")
    r.add_argument("--beside", type=_driver, default=None, metavar="DRIVER",
                   help=f"also this driver ({list(DRIVERS)}) on the same episode, side by side")  # fmt: skip
    r.add_argument("--out", required=True, help="output file, .gif")
    r.add_argument("--seconds", type=_positive_int("--seconds"), default=30, help="at most this many seconds")
    r.add_argument("--view", choices=["ego", "town"], default="ego", help="follow the ego, or the whole town")
    r.add_argument("--fps", type=_positive_int("--fps"), default=10, help="frames per second of the GIF")
    r.add_argument("--every", type=_positive_int("--every"), default=1, help="keep every n-th frame")
    r.add_argument("--size", type=_positive_int("--size"), default=600, help="frame width and height [px]")
    r.add_argument("--zoom", type=_positive_float("--zoom"), default=1.0, help="ego view: x the default scale")
    _train_parser(sub)

    e = sub.add_parser("evaluate", help="drive episodes with a trained model", formatter_class=_Help)
    e.add_argument("run_dir", help="a directory written by sirl train")
    e.add_argument("--route", type=_route, default=None, help="None: the run's own")
    e.add_argument("--episodes", type=_positive_int("--episodes"), default=1, help="episodes to drive")
    e.add_argument("--seed", type=_seed, default=1000, help="seed of the first episode (episode i uses seed + i)")
    e.add_argument("--mode", choices=list(MODES), default="fused", help="fused: as trained; rl-only: the learned part")
    e.add_argument("--traffic", choices=list(TRAFFIC), default=None, help="None: the run's own")
    e.add_argument("--env-config", type=_env_config, default=None, help="JSON; None: the run's own (run.json)")
    e.add_argument("--json", action="store_true", help="one JSON object of metrics per episode, then their summary")
    x = sub.add_parser("export", help="write a run's policy alone (actor weights, run.json, episodes.csv): a small "
                       "run that evaluate and render --run can drive", formatter_class=_Help)  # fmt: skip
    x.add_argument("run_dir", help="a directory written by sirl train")
    x.add_argument("--out", required=True, help="the policy-only run directory to write")
    return p


def _train_parser(sub) -> None:
    """``sirl train``'s arguments in three groups: the paper's method, beyond the paper, run control."""
    t = sub.add_parser("train", help="train a method; writes DIR/run.json, DIR/episodes.csv and DIR/model.zip",
                       formatter_class=_Help, description="Train a method on the town. Flags left out take the "
                       "method's defaults (configs/methods.yaml, or its class's).")  # fmt: skip
    paper = t.add_argument_group("the paper's method")
    paper.add_argument("--method", choices=list(registry.learners()), default=registry.role("ours"),
                       help="the method")  # fmt: skip
    paper.add_argument("--route", type=_route, default="route00", help=f"one of {ROUTES} or comma-separated nodes")
    paper.add_argument("--traffic", choices=list(TRAFFIC), default=TRAFFIC_DEFAULT, help="traffic density")
    paper.add_argument("--sigma-psi", "--sigma-prior", dest="sigma_psi", type=_positive_float("--sigma-psi"),
                       metavar="STD", help="the prior's std in normalised action units (sirl, kl; default: SIRL "
                       "0.01, kl 0.1)")  # fmt: skip
    paper.add_argument("--n-agents", type=_positive_int("--n-agents"), metavar="N",
                       help="SIRL's ensemble size (default: 3)")  # fmt: skip
    paper.add_argument("--net-arch", type=_net_arch, metavar="W,W",
                       help="hidden layer widths of every network (default: 256,256)")  # fmt: skip
    paper.add_argument("--env-config", type=_env_config, metavar="JSON",
                       help='extra env config, JSON: {"time_limit_s": 8}')  # fmt: skip
    paper.add_argument("--hyper", action="append", default=[], metavar="KEY=VALUE",
                       help="a hyper-parameter of the agent section, e.g. gamma=0.98 or agent.batch_size=256 "
                       "(repeatable; docs/agents.md lists the keys)")  # fmt: skip
    paper.add_argument("--hyper-file", metavar="FILE.yaml", help="hyper-parameters as a YAML mapping; --hyper wins")
    beyond = t.add_argument_group("beyond the paper", "off, or the paper's choice, unless given")
    beyond.add_argument("--sigma-psi-space", choices=["pretanh", "action"],
                        help="sigma_psi's unit (sirl, kl): pre-tanh (default) or the action's std")  # fmt: skip
    beyond.add_argument("--sigma-psi-hazard", type=_positive_float("--sigma-psi-hazard"), metavar="STD",
                        help="SIRL: the prior's std where the sparse expert flags a hazard (a pedestrian, a light, "
                        "a leader, a crossing, an obstacle)")  # fmt: skip
    beyond.add_argument("--hazard-keys", type=_keys, metavar="KEYS",
                        help="SIRL, with --sigma-psi-hazard: the flags that count, e.g. hazard,swerve, or with the "
                        "action dimensions each holds, e.g. hazard:1,swerve:0+1 (default: hazard)")  # fmt: skip
    beyond.add_argument("--training-reward", choices=["tr", "infraction"],
                        help="the learner's reward: tr (the paper's) or less a penalty per collision and red "
                        "light")  # fmt: skip
    beyond.add_argument("--lane-reward", type=_positive_float("--lane-reward"), metavar="BOUND",
                        help="per-step bound of a dense lane-keeping term in the learner's reward")  # fmt: skip
    beyond.add_argument("--flagged-interval-m", type=_positive_float("--flagged-interval-m"), metavar="M",
                        help="the prior's query interval [m] while it flags a swerve or a pedestrian")  # fmt: skip
    for flag, text in (("--pose-features", "2 observation entries more: the pose error TR charges, at TR's scale"),
                       ("--requery-on-light-change", "the prior queried also where the next light changes (a held "
                        "go re-decided at amber)"),
                       ("--stop-line-hold", "the prior brakes at a stop line on amber or red, whatever its samples "
                        "say")):  # fmt: skip
        beyond.add_argument(flag, action="store_true", default=None, help=text)
    beyond.add_argument("--fusion-space", choices=["pretanh", "action"], help="SIRL: where policy and prior fuse")
    beyond.add_argument("--rl-uncertainty", choices=["total", "epistemic"], help="SIRL: the policy's std in fusion")
    beyond.add_argument("--bc-weight", type=_number("--bc-weight", float, 0, strict=False), metavar="W",
                        help="SIRL: weight of a TD3+BC cloning term in the actor loss (default: 0)")  # fmt: skip
    beyond.add_argument("--target-entropy", type=_number("--target-entropy", float, -1e6, strict=True), metavar="H",
                        help="SIRL: SAC's target entropy of each learner (default: -dim(A) = -2)")  # fmt: skip
    beyond.add_argument("--precision", choices=list(PRECISIONS),
                        help="SIRL: bf16 gradient steps only where the device multiplies bf16 natively")  # fmt: skip
    run = t.add_argument_group("run control", "where and how the run goes; none of these but --steps, --seed and "
                               "--device changes its numbers")  # fmt: skip
    run.add_argument("--out", required=True, metavar="DIR",
                     help="run directory: new, empty, or a run with --resume or --force")  # fmt: skip
    run.add_argument("--steps", type=_positive_int("--steps"), required=True, metavar="N", help="env steps")
    run.add_argument("--seed", type=_seed, default=0, metavar="N", help="seed of everything in the run")
    run.add_argument("--device", metavar="DEV", help="torch device of the learners: cpu (default), cuda, cuda:N")
    run.add_argument("--checkpoint-every", type=_positive_int("--checkpoint-every"), metavar="N",
                     help="a checkpoint every N env steps")  # fmt: skip
    run.add_argument("--resume", action="store_true", help="go on from the last checkpoint in DIR (same arguments)")
    run.add_argument("--force", action="store_true", help="replace the run in DIR (one holding run.json): its own "
                     "files go (model.zip, episodes.csv, checkpoints, ...), anything else stays")  # fmt: skip
    run.add_argument("--eval-every", type=_positive_int("--eval-every"), metavar="N",
                     help="evaluate every N env steps on held-out seeds: DIR/eval_periodic.csv and "
                     "TensorBoard")  # fmt: skip
    run.add_argument("--eval-episodes", type=_positive_int("--eval-episodes"), default=1, metavar="K",
                     help="with --eval-every: episodes per evaluation")  # fmt: skip
    run.add_argument("--log-every", type=_number("--log-every", int, 0, strict=False), default=LOG_EVERY,
                     metavar="N", help="training scalars to TensorBoard every N env steps (0: episode ends "
                     "only)")  # fmt: skip
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
