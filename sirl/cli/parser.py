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
from sirl.config import TRAFFIC_DEFAULT, PriorConfig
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
    """``--help`` shows every option's default."""

    def _get_help_string(self, action) -> str:
        text = action.help or ""
        if action.default is argparse.SUPPRESS or not action.option_strings or "%(default)" in text:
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
    r.add_argument("--out", required=True, help="output file, .gif")
    r.add_argument("--seconds", type=_positive_int("--seconds"), default=30, help="at most this many seconds")
    r.add_argument("--view", choices=["ego", "town"], default="ego", help="follow the ego, or the whole town")
    r.add_argument("--fps", type=_positive_int("--fps"), default=10, help="frames per second of the GIF")
    r.add_argument("--every", type=_positive_int("--every"), default=1, help="keep every n-th frame")
    r.add_argument("--size", type=_positive_int("--size"), default=600, help="frame width and height [px]")
    r.add_argument("--zoom", type=_positive_float("--zoom"), default=1.0, help="ego view: x the default scale")
    t = sub.add_parser("train", help="train a method; writes DIR/run.json, DIR/episodes.csv and DIR/model.zip",
                       formatter_class=_Help)  # fmt: skip
    t.add_argument("--method", choices=list(registry.learners()), default=registry.role("ours"), help="the method")
    t.add_argument("--route", type=_route, default="route00", help=f"one of {ROUTES} or comma-separated nodes")
    t.add_argument("--steps", type=_positive_int("--steps"), required=True, help="env steps")
    t.add_argument("--seed", type=_seed, default=0, help="seed of everything in the run")
    t.add_argument("--out", required=True, help="run directory: new, empty, or a run with --resume or --force")
    t.add_argument("--sigma-psi", "--sigma-prior", dest="sigma_psi", type=_positive_float("--sigma-psi"),
                   default=None, help="the prior's std sigma_psi in normalised action units (methods that take one); "
                   "None: the method's default (SIRL 0.01, kl 0.1)")  # fmt: skip
    t.add_argument("--sigma-psi-space", choices=["pretanh", "action"], default=None,
                   help="the unit of sigma_psi (sirl, kl): pretanh (the prior's pre-tanh std) or action (its "
                   "action-space std, carried into pre-tanh space by tanh's derivative); None: pretanh")  # fmt: skip
    t.add_argument("--sigma-psi-hazard", type=_positive_float("--sigma-psi-hazard"), default=None,
                   help="SIRL, beyond the paper: the prior's std where the sparse expert flags a hazard "
                   "(a pedestrian, a light, a leader, a crossing, an obstacle), sigma_psi elsewhere "
                   "(None: off)")  # fmt: skip
    t.add_argument("--hazard-keys", type=_keys, default=None,
                   help="SIRL, with --sigma-psi-hazard: the prior's flags that count as a hazard, e.g. hazard,swerve "
                   "(swerve: where the sparse expert steers around an obstacle), or each with the action dimensions "
                   "it holds tight, e.g. hazard:1,swerve:0+1 (0 steer, 1 throttle) (None: hazard)")  # fmt: skip
    t.add_argument("--training-reward", choices=["tr", "infraction"], default=None,
                   help="beyond the paper: the learner's reward, tr (the paper's) or infraction (less a "
                   "penalty per collision and red light, as the driving score weighs them; metrics "
                   "unchanged) (None: tr)")  # fmt: skip
    t.add_argument("--lane-reward", type=_positive_float("--lane-reward"), default=None,
                   help="beyond the paper: the per-step bound of a dense lane-keeping term taken from the learner's "
                   "reward (TR's pose error made dense, and a penalty for leaving the road; metrics unchanged) "
                   "(None: off)")  # fmt: skip
    t.add_argument("--pose-features", action="store_true", default=None,
                   help="beyond the paper: 2 observation entries more, the pose error TR charges at TR's scale "
                   "(0.5 at its threshold; the observation's own entries are 0.06 and 0.03 there) "
                   "(default: off)")  # fmt: skip
    t.add_argument("--flagged-interval-m", type=_positive_float("--flagged-interval-m"), default=None,
                   help="beyond the paper: the prior's query interval [m] while its last query flagged a swerve "
                   "round an obstacle or a pedestrian (every 5 m elsewhere; None: off)")  # fmt: skip
    t.add_argument("--requery-on-light-change", action="store_true", default=None,
                   help="beyond the paper: the prior queried also where the next light changes its state, so that "
                   "a held go is re-decided at amber (default: off)")  # fmt: skip
    t.add_argument("--stop-line-hold", action="store_true", default=None,
                   help="beyond the paper: the prior brakes where the car stands at a stop line on amber or red, "
                   "whatever its noisy samples say (default: off)")  # fmt: skip
    t.add_argument("--n-agents", type=_positive_int("--n-agents"), default=None,
                   help="SIRL: learners in the ensemble (None: configs/methods.yaml, 3)")  # fmt: skip
    t.add_argument("--fusion-space", choices=["pretanh", "action"], default=None,
                   help="SIRL: where the policy and the prior are fused (None: pretanh)")  # fmt: skip
    t.add_argument("--rl-uncertainty", choices=["total", "epistemic"], default=None,
                   help="SIRL: the RL policy's std in the fusion (None: total)")  # fmt: skip
    t.add_argument("--bc-weight", type=_number("--bc-weight", float, 0, strict=False), default=None,
                   help="SIRL: weight of TD3+BC's cloning term in the actor loss (None: 0)")  # fmt: skip
    t.add_argument("--target-entropy", type=_number("--target-entropy", float, -1e6, strict=True), default=None,
                   help="SIRL: SAC's target entropy of each learner (None: -dim(A) = -2)")  # fmt: skip
    t.add_argument("--precision", choices=list(PRECISIONS), default=None,
                   help="SIRL: the gradient steps' arithmetic; bf16 (autocast, fp32 master weights) only where the "
                   "device multiplies bf16 natively (AMX, AVX512-BF16, CUDA) (None: fp32)")  # fmt: skip
    t.add_argument("--device", default=None, help="torch device of the learners: cpu, cuda, cuda:N "
                   "(None: configs/methods.yaml, cpu)")  # fmt: skip
    t.add_argument("--traffic", choices=list(TRAFFIC), default=TRAFFIC_DEFAULT, help="traffic density")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--env-config", type=_env_config, default=None, help='extra env config, JSON: {"time_limit_s": 8}')
    t.add_argument("--net-arch", type=_net_arch, default=None,
                   help="hidden layer widths of every network (None: configs/methods.yaml, 256,256)")  # fmt: skip
    every = _positive_int("--checkpoint-every")
    t.add_argument("--checkpoint-every", type=every, default=None, help="a checkpoint every N env steps")
    t.add_argument("--resume", action="store_true", help="go on from the last checkpoint in DIR (same arguments)")
    t.add_argument("--force", action="store_true", help="replace the run in DIR (one holding run.json): its own "
                   "files go (model.zip, episodes.csv, checkpoints, ...), anything else stays; DIR is otherwise a "
                   "new or empty directory")  # fmt: skip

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
