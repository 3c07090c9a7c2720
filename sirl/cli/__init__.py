"""The ``sirl`` command line (also ``python -m sirl``): ``drive``, ``render``, ``train``, ``evaluate``.

Bad arguments exit with code 2 and a one-line message naming the argument and what is allowed
(:class:`sirl.errors.InputError`, checked before anything runs where possible); a run that fails exits with 1
(``SIRL_DEBUG=1``: the traceback); Ctrl-C exits with 130 and one line, never in the middle of a save. The methods
and the experts come from :mod:`sirl.registry`; every episode is driven by :func:`sirl.episode.run_episode`.
"""

from __future__ import annotations

import json
import os
import sys

from sirl import registry
from sirl.cli.parser import DRIVERS, ROUTES, UsageError, _device, _keys, build_parser  # noqa: F401 (the API)
from sirl.cli.summary import print_rows
from sirl.common import interrupts, limits
from sirl.common.atomic import atomic_path
from sirl.errors import InputError


def export_cmd(args) -> int:
    from sirl.training import export_policy

    path = export_policy(args.run_dir, args.out)
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB) with {args.out}/run.json")
    return 0


# options of SIRL alone
SIRL_FLAGS = (
    "n_agents",
    "sigma_psi_hazard",
    "hazard_keys",
    "fusion_space",
    "rl_uncertainty",
    "bc_weight",
    "target_entropy",
    "precision",
)


def _with_hyper_options(args, hyper: dict) -> float | None:
    """``--hyper-file`` and ``--hyper`` added to ``hyper`` (:mod:`sirl.cli.hyper`); a key that a flag of its own
    also gives (``--net-arch`` and ``--hyper net_arch=...``) is refused. Returns the run's sigma_psi."""
    from sirl.cli.hyper import changed, hyper_options

    given = hyper_options(args.method, args.hyper, args.hyper_file)
    flags = {"sigma_psi": args.sigma_psi, **hyper}
    for key in given:
        if flags.get(key) is not None:
            raise UsageError(f"argument --hyper: {key!r} is also given by --{key.replace('_', '-')}; allowed: "
                             "one of them")  # fmt: skip
    options = changed(args.method, given)
    sigma_psi = options.pop("sigma_psi", args.sigma_psi)
    hyper.update(options)
    return sigma_psi


def train_cmd(args) -> int:
    from pathlib import Path

    from sirl.common.rundir import check_train_out
    from sirl.common.runlock import check_free
    from sirl.common.spec import train_spec
    from sirl.training import train

    check_free(args.out)  # a directory another run is writing says so first
    check_train_out(args.out, args.resume, args.force, cli=True)  # what train() checks again, with the flags' names
    hyper = {}
    for name in SIRL_FLAGS:  # only when given: the method's defaults stay in configs/methods.yaml
        if getattr(args, name) is not None:
            if registry.get(args.method).acts != "composite":
                raise UsageError(f"argument --{name.replace('_', '-')}: only for --method sirl, got {args.method!r}")
            hyper[name] = getattr(args, name)
    if args.net_arch is not None:
        hyper["net_arch"] = args.net_arch
    if args.device is not None:
        hyper["device"] = _device(args.device)
    if args.sigma_psi is not None and not registry.get(args.method).takes_sigma_psi:
        raise UsageError(f"argument --sigma-psi: {args.method!r} takes no prior std; allowed: with sirl or kl")
    if args.sigma_psi_space is not None:
        if not registry.get(args.method).takes_sigma_psi:
            raise UsageError(f"argument --sigma-psi-space: {args.method!r} takes no prior std; allowed: sirl or kl")
        hyper["sigma_psi_space"] = args.sigma_psi_space
    env_config = dict(args.env_config or {})  # train_spec splits it: town, prior and shaping sections
    if args.training_reward is not None:
        env_config["training_reward"] = args.training_reward  # the shaping's
    if args.lane_reward is not None:
        env_config["lane_reward"] = args.lane_reward  # the shaping's
    if args.pose_features:
        env_config["pose_features"] = True  # the shaping's
    if args.flagged_interval_m is not None:
        env_config["flagged_interval_m"] = args.flagged_interval_m  # the prior's
    if args.requery_on_light_change:
        env_config["requery_on_light_change"] = True  # the prior's
    if args.stop_line_hold:
        env_config["stop_line_hold"] = True  # the prior's
    if args.eval_every is None and args.eval_episodes != 1:
        raise UsageError("argument --eval-episodes: only with --eval-every N")
    sigma_psi = _with_hyper_options(args, hyper)
    config = train_spec(args.method, args.route, args.seed, args.steps, sigma_psi, args.traffic, env_config,
                        hyper)  # fmt: skip
    finished = args.resume and (Path(args.out) / "model.zip").exists()  # train() checks run.json matches
    _, rows = train(config, args.out, progress_bar=not args.no_progress, checkpoint_every=args.checkpoint_every,
                    resume=args.resume, eval_every=args.eval_every, eval_episodes=args.eval_episodes,
                    log_every=args.log_every or None, force=args.force)  # fmt: skip
    n = f"{len(rows)} episode{'s' if len(rows) != 1 else ''}"
    what = (f"run.json, model.zip and episodes.csv ({n})" if (Path(args.out) / "episodes.csv").exists()
            else "run.json and model.zip; no episode ended, so no episodes.csv")  # fmt: skip
    print(f"{args.out} is already complete: {what}; nothing to do" if finished else f"wrote in {args.out}: {what}")
    return 0


def evaluate_cmd(args) -> int:
    from sirl.evaluation import differs_from_training, evaluation_rows

    changed = differs_from_training(args.run_dir, args.route, args.traffic, args.env_config)
    if changed:
        print(f"sirl: note: evaluating {args.run_dir} unlike it was trained: {'; '.join(changed)}", file=sys.stderr)
    rows = evaluation_rows(args.run_dir, args.route, args.episodes, args.seed, args.mode, args.traffic,
                           args.env_config)  # fmt: skip
    print_rows(rows, args.json)
    return 0


def _make_env(args, render_mode=None, extra=None):
    import gymnasium as gym

    import sirl  # noqa: F401  (registers the env)

    config = {"route": args.route, "traffic": args.traffic, "weather": args.weather, **(extra or {})}
    return gym.make("sirl/Town-v0", config=config, render_mode=render_mode)


def _driver_of(args, name: str | None = None):
    """The driver ``name`` (default ``--driver``) names (:mod:`sirl.episode`), the sparse expert with the
    ``--interval-m``, ``--mode`` and ``--n-samples`` given."""
    from sirl.episode import ExpertDriver, RandomDriver

    name = args.driver if name is None else name
    if name == "random":
        return RandomDriver()
    sparse = {"interval_m": args.interval_m, "mode": args.mode, "n_samples": args.n_samples}
    return ExpertDriver(name, **(sparse if name == registry.role("prior") else {}))


def drive(args) -> int:
    from sirl.episode import run_episode

    env, driver = _make_env(args), _driver_of(args)
    rows = []
    for ep in range(args.episodes):
        info = run_episode(env, driver, args.seed + ep).info
        rows.append({"episode": ep, "seed": args.seed + ep, "route": info["route"], "weather": info["weather"],
                     **info["metrics"]})  # fmt: skip
    env.close()
    print_rows(rows, args.json)
    return 0


def _run_env_and_driver(args, extra: dict):
    """``sirl render --run DIR``: the run's env (its route unless ``--route`` was given, its traffic and config)
    with its model as the driver."""
    from sirl.episode import ModelDriver
    from sirl.training import load, make_env

    model, config = load(args.run)
    env_args = {**config.env_args(), **extra, **({} if args.route is None else {"route": args.route})}
    env = make_env(seed=args.seed, render_mode="rgb_array", **env_args)
    return env, ModelDriver(model, config.agent.method, args.run_mode)


def _episode_frames(env, driver, args) -> tuple[list, dict]:
    """The frames of one episode of ``driver`` on ``env`` (seed ``--seed``, at most ``--seconds``, every
    ``--every``-th step), SIRL's fusion weight on the readout; the env is closed after. Returns (frames, info)."""
    from sirl.episode import run_episode

    frames = []
    weight = getattr(driver, "fusion_weight", None)  # SIRL's w on the readout

    def frame(k, obs, info, done):
        if k % args.every == 0 or done:
            if weight is not None and "prior" in info:
                env.unwrapped.render_overlay = {"w": f"{weight(obs, info):.2g}"}
            frames.append(env.render())

    steps = args.seconds * env.unwrapped.config["policy_frequency"]
    info = run_episode(env, driver, args.seed, on_step=frame, max_steps=steps).info
    env.close()
    return frames, info


def render(args) -> int:
    from pathlib import Path

    import gymnasium as gym
    import imageio.v2 as imageio

    if not args.out.lower().endswith(".gif"):
        raise UsageError(f"argument --out: expected a .gif file, got {args.out!r}")
    extra = {"render_view": args.view, "screen_width": args.size, "screen_height": args.size, "render_zoom": args.zoom}
    if args.run is not None:
        env, driver = _run_env_and_driver(args, extra)
        label = Path(args.run).name
    else:
        args.route = "route00" if args.route is None else args.route
        env, driver = _make_env(args, "rgb_array", extra), _driver_of(args)
        label = args.driver
    town = dict(env.unwrapped.config)  # the beside driver's town: the same, driven from the same seed
    frames, info = _episode_frames(env, driver, args)
    summary = f"metrics {json.dumps(info['metrics'])}"
    if args.beside is not None:
        from sirl.envs.render import side_by_side

        beside = gym.make("sirl/Town-v0", config=town, render_mode="rgb_array")
        other, other_info = _episode_frames(beside, _driver_of(args, args.beside), args)
        frames = side_by_side(frames, other, (label, args.beside))
        summary = (f"{label} metrics {json.dumps(info['metrics'])}; {args.beside} metrics "
                   f"{json.dumps(other_info['metrics'])}")  # fmt: skip
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    # atomic: a half-written GIF is never left under the final name, and a failed write leaves no temp file
    with atomic_path(args.out, ".gif") as tmp:
        imageio.mimsave(tmp, frames, duration=1000 * args.every / args.fps, loop=0)
    print(f"wrote {args.out}: {len(frames)} frames, {summary}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        limits.check_args(args)  # --out, seed ranges, the env config: before anything runs or is written
        commands = {
            "drive": drive,
            "render": render,
            "train": train_cmd,
            "evaluate": evaluate_cmd,
            "export": export_cmd,
        }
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
