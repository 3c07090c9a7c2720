"""Probes: what trained models do beyond their evaluation episodes (the only part of the experiments that loads
models and drives the env)."""

from __future__ import annotations

from functools import partial

import numpy as np

from sirl import registry


def ensemble_spread(specs, runs, route: str = "route00", seed: int = 123, steps: int = 600, every: int = 10):
    """What sigma_pi is made of, for each trained SIRL run in ``specs``: on the states of one episode driven by
    the sparse expert's prior (``route``, env seed ``seed``, every ``every``-th of its first ``steps`` steps), the
    learners' own pre-tanh std (root-mean-square over learners, the aleatoric part of the mixture's std), the
    spread of their means (the epistemic part), the mean |mu| (how deep into tanh's saturation the means sit) and
    each learner's entropy coefficient alpha, per action dimension (steer, throttle). In action space: the
    delta-method std of the mixture (``*_action_std``), the median of the ensemble's mean action
    (``*_rl_action``), its mean distance to the prior's action (``*_rl_vs_prior``), and the fusion weight ``w``
    the model itself gives on those states (``*_w``, in its own fusion space)."""
    from pathlib import Path

    import pandas as pd
    import torch

    from sirl.episode import PriorDriver, run_episode
    from sirl.fusion import mixture, squash_moments
    from sirl.training import load, make_env

    env = make_env(route, "dense", seed)
    states, priors = [], []

    def record(k, obs, info, done):
        if k > 0:
            states.append(obs)
            priors.append(info["prior"])

    run_episode(env, PriorDriver(), seed, on_step=record, max_steps=steps)
    env.close()
    states, priors = np.array(states[::every]), priors[::every]
    x = torch.as_tensor(states, dtype=torch.float32)
    rows = []
    for s in specs:
        path = Path(runs) / s.name()
        if s.method != registry.role("ours") or not (path / "model.zip").exists():
            continue
        model, _ = load(path)
        with torch.no_grad():
            mu, sigma = model.policy.actor(x)  # (n_agents, B, A)
        within, between = sigma.pow(2).mean(0).sqrt().mean(0), mu.var(0, unbiased=False).sqrt().mean(0)
        action_mean, action_std = mixture(*squash_moments(mu, sigma))
        action_std = action_std.mean(0)
        prior = model.policy.scale_action(np.array([p["mean"] for p in priors], dtype=float))
        _, w, _ = model.composite(states, priors, deterministic=True)
        row = {**dict(s.tags), "train_seed": s.seed, "alpha": float(model.log_ent_coef.detach().exp().mean())}
        for k, name in enumerate(("steer", "throttle")):
            row.update({f"{name}_within_std": float(within[k]), f"{name}_between_std": float(between[k]),
                        f"{name}_abs_mu": float(mu[..., k].abs().mean()), f"{name}_action_std": float(action_std[k]),
                        f"{name}_rl_action": float(action_mean[:, k].median()),
                        f"{name}_rl_vs_prior": float(np.abs(action_mean[:, k].numpy() - prior[:, k]).mean()),
                        f"{name}_w": float(w[:, k].mean())})  # fmt: skip
        rows.append(row)
    return pd.DataFrame(rows)


RL_ONLY = " [rl-only]"  # the label suffix of a variant's ensemble-alone deployment


def deployments(evals, rl_only):
    """Both deployments in one table: ``evals`` (the composite policy phi, and the experts) and the rows of
    :func:`rl_only_evals`, whose variant labels get :data:`RL_ONLY` appended."""
    import pandas as pd

    return pd.concat([evals, rl_only.assign(variant=rl_only["variant"] + RL_ONLY)], ignore_index=True)


def rl_only_evals(specs, runs, episodes: int, workers: int | None = 1):
    """The learned part alone (``mode="rl-only"``: SIRL's ensemble, no prior) of each trained SIRL run in ``specs``,
    on the first ``episodes`` of the run's own evaluation episodes (same seeds). Cached per run in
    ``eval_rl_only_{episodes}.csv`` beside its ``eval.csv`` (and archived with it: a restored run without its
    model still has them). Rows as :func:`sirl.runner.eval_episodes`'s. ``workers``: processes that drive the runs
    not cached yet (:func:`_cached_per_run`)."""
    _check_episodes(episodes)
    ours = [s for s in specs if s.method == registry.role("ours")]
    return _cached_per_run(ours, runs, f"eval_rl_only_{episodes}.csv", partial(_drive_rl_only, episodes), workers)


def _drive_rl_only(episodes: int, s, run_dir):
    from sirl.evaluation import evaluate

    rows = evaluate(run_dir, s.route, episodes, s.eval_seed(), mode="rl-only")
    return [{"eval_route": s.route, **r} for r in rows]


FRESH_OFFSET = 50  # fresh episodes start at a run's eval_seed() + 50: no study drives more than 20 from eval_seed()


def fresh_evals(specs, runs, episodes: int, offset: int = FRESH_OFFSET, workers: int | None = 1):
    """Each run of ``specs`` that was evaluated on its training route, driven there again on episodes no study's
    evaluation drives: ``episodes`` env seeds from ``eval_seed() + offset`` on. A trained run is deployed as its
    ``eval.csv`` was (fused, deterministic), an expert run drives as itself; runs of the same spec seed drive the
    same episodes, so a learner and the experts are paired as in ``eval.csv``. Cached per run in
    ``eval_fresh_{offset}_{episodes}.csv`` beside its ``eval.csv`` and archived with it. Rows as
    :func:`sirl.runner.eval_episodes`'s.

    ``offset``: an integer at least 20 (the evaluation episodes of every study are the first 20 from
    ``eval_seed()``) and, with ``episodes``, at most 100 (the next spec seed's evaluation starts there).
    ``workers``: processes that drive the runs not cached yet (:func:`_cached_per_run`)."""
    _check_episodes(episodes)
    if isinstance(offset, bool) or not isinstance(offset, int) or offset < 20 or offset + episodes > 100:
        raise ValueError(f"offset: bad value {offset!r} (with episodes {episodes}); allowed: an integer >= 20 "
                         f"with offset + episodes <= 100")  # fmt: skip
    own_route = [s for s in specs if s.route in s.routes]
    file = f"eval_fresh_{offset}_{episodes}.csv"
    return _cached_per_run(own_route, runs, file, partial(_drive_fresh, offset, episodes), workers)


def _drive_fresh(offset: int, episodes: int, s, run_dir):
    from sirl.evaluation import evaluate
    from sirl.runner import drive_expert

    first = s.eval_seed() + offset
    if not s.learns:
        return drive_expert(s.on_routes(()), first, episodes)
    return [{"eval_route": s.route, **r} for r in evaluate(run_dir, s.route, episodes, first)]


def _check_episodes(episodes) -> None:
    if isinstance(episodes, bool) or not (isinstance(episodes, int) and episodes >= 1):
        raise ValueError(f"episodes: bad value {episodes!r}; allowed: an integer >= 1")


def _cached_per_run(specs, runs, file: str, drive, workers: int | None = 1):
    """The CSV ``file`` of each run of ``specs`` (:func:`sirl.runner.run_table`), computed by ``drive(spec,
    run_dir)`` (its rows) where a finished run lacks it: a learning run only where its model is there (a run
    restored from the archive keeps the files computed before, :data:`sirl.experiments.archive.FILES`). The runs
    to compute go through the project's one cache and pool (:func:`sirl.evaluation.cached`: ``workers`` processes,
    None for one per core, so ``drive`` must pickle; each run's file written as soon as it is driven; a failed
    run's error raised once the others are done)."""
    from pathlib import Path

    from sirl.evaluation import cached
    from sirl.runner import run_table
    from sirl.training import POLICY_FILE

    jobs = []
    for s in specs:
        run_dir = Path(runs) / s.name()
        model = (run_dir / "model.zip").exists() or (run_dir / POLICY_FILE).exists()  # a full run, or its weights
        computable = (run_dir / "result.json").exists() and (model or not s.learns)
        if (run_dir / file).exists() or computable:  # else neither cached nor computable
            jobs.append((run_dir / file, partial(drive, s, run_dir)))
    cached(jobs, workers)
    return run_table([s for s in specs if (Path(runs) / s.name() / file).exists()], runs, file)


def penalised_where_runs(
    specs, runs, episodes: int, keys: tuple[str, ...] = ("hazard", "swerve"), workers: int | None = 1
):
    """:func:`penalised_where` on the first ``episodes`` (at most the run's own number) of each run's evaluation
    episodes on its training route (the same seeds, so its TR and penalised steps are those of the run's
    ``eval.csv``), for the trained SIRL runs of ``specs`` and the sparse expert's (its prior's held command, which
    drives as the expert does) that were evaluated on their training route. Cached per run in
    ``penalised_where_{episodes}.csv`` beside ``eval.csv`` and archived with it. Rows as :func:`penalised_where`'s,
    with ``eval_route``, the spec's columns in front. ``workers``: processes that drive the runs not cached yet
    (:func:`_cached_per_run`)."""
    _check_episodes(episodes)
    probed = [s for s in specs if s.method in (registry.role("ours"), registry.role("prior")) and s.route in s.routes]
    drive = partial(_drive_penalised_where, episodes, tuple(keys))
    return _cached_per_run(probed, runs, f"penalised_where_{episodes}.csv", drive, workers)


def _drive_penalised_where(episodes: int, keys: tuple[str, ...], s, run_dir):
    seeds = range(s.eval_seed(), s.eval_seed() + min(episodes, s.eval_episodes))
    if s.learns:
        rows = penalised_where(seeds, run_dir=run_dir, keys=keys)
    else:
        rows = penalised_where(seeds, env_args=s.config.env_args(), keys=keys)
    return [{"eval_route": s.route, **r} for r in rows.to_dict("records")]


def composite_driver(run_dir):
    """``(driver, config)``: the trained run in ``run_dir`` deployed as evaluated (its composite policy,
    deterministic), and its configuration; ``ValueError`` for a run of a method without a composite policy."""
    from pathlib import Path

    from sirl.episode import ModelDriver
    from sirl.training import load

    model, config = load(Path(run_dir))
    method = config.agent.method
    if registry.get(method).acts != "composite":
        raise ValueError(f"run_dir: bad value {str(run_dir)!r} ({method}); allowed: a run of a composite method")
    return ModelDriver(model, method, "fused", deterministic=True), config


def _probe_driver(run_dir, env_args: dict | None, route: str | None = None):
    """``(driver, env_args, weight)`` of a probe: the trained composite run in ``run_dir`` (deterministic, as
    evaluated) in its training env, on ``route`` if given (as its evaluation drives another route), with its
    fusion weight ``(obs, info) -> w``; or, ``run_dir`` None, the sparse expert's held command
    (:class:`sirl.episode.PriorDriver`) in the env of ``env_args`` (route00 by default), with no weight (None)."""
    from sirl.episode import PriorDriver

    if run_dir is None:
        if route is not None:
            raise ValueError(f"route: bad value {route!r} without a run_dir; allowed: None (give env_args)")
        return PriorDriver(), {"route": "route00"} if env_args is None else env_args, None
    driver, config = composite_driver(run_dir)
    return driver, {**config.env_args(), **({} if route is None else {"route": route})}, driver.fusion_weight


def collision_context(run_dir, seeds, kind: str = "static", before_s: float = 4.0, env_args: dict | None = None,
                      route: str | None = None):  # fmt: skip
    """Who was driving when a run collided: a trained SIRL run's composite policy (deterministic, as evaluated)
    drives the env episodes ``seeds`` (the seeds of its ``eval.csv``) on its training route, and each collision
    of ``kind`` (``static``, ``vehicle``, ``pedestrian``) is a row: the episode's seed, the hit (time, where on
    the ego, the ego's speed, whether a static object blocked the lane) and, over the ``before_s`` seconds
    before it, the RL policy's mean fusion weight ``w``, the share of steps the prior flagged a hazard, a swerve
    or a pedestrian (``info["prior"]["pedestrian"]``, a subset of the hazard flag), and the ego's lateral offset
    from the route's centre line (min, max).

    ``run_dir`` None: the sparse expert drives instead, by its prior's held command
    (:class:`sirl.episode.PriorDriver`, as :func:`penalised_where`), in the env of ``env_args``
    (:func:`sirl.training.make_env`'s arguments; route00 by default); its rows' ``w`` is NaN.

    ``route``: a trained run drives this route instead, in its own env config (the episodes of its evaluation
    there, e.g. ``test``, with those seeds)."""
    import pandas as pd

    from sirl.episode import run_episode
    from sirl.training import make_env

    driver, env_args, weight = _probe_driver(run_dir, env_args, route)
    env = make_env(seed=int(seeds[0]), **env_args)
    period = 1.0 / env.unwrapped.config["policy_frequency"]
    rows = []
    for seed in seeds:
        steps = []

        def record(k, obs, info, done, steps=steps):
            if k > 0:
                p, u = info["prior"], env.unwrapped
                w = weight(obs, info) if weight is not None else float("nan")
                flags = (bool(p.get(key)) for key in ("hazard", "swerve", "pedestrian"))
                steps.append((w, *flags, float(u.lateral)))

        run_episode(env, driver, int(seed), on_step=record)
        for hit in env.unwrapped.collision_log:
            if hit["kind"] == kind:
                rows.append({"seed": int(seed), **collision_window(hit, steps, period, before_s)})
    env.close()
    return pd.DataFrame(rows)


def collision_window(hit: dict, steps: list[tuple], period: float, before_s: float) -> dict:
    """One collision of the env's ``collision_log`` with the ``before_s`` seconds of ``steps`` before it (one
    ``(w, hazard, swerve, pedestrian, lateral)`` per policy step of ``period`` seconds, the first after the
    reset): the window's mean w, shares of hazard, swerve and pedestrian steps, and min and max lateral offset."""
    end = min(len(steps), round(hit["time_s"] / period))
    window = np.array(steps[max(0, end - round(before_s / period)) : end], dtype=float).reshape(-1, 5)

    def of(f, j: int) -> float:
        return float(f(window[:, j])) if len(window) else float("nan")

    return {"time_s": hit["time_s"], "where": hit["where"], "ego_speed": hit["ego_speed"],
            "blocking": hit.get("blocking"), "w": of(np.mean, 0), "hazard_share": of(np.mean, 1),
            "swerve_share": of(np.mean, 2), "pedestrian_share": of(np.mean, 3), "lateral_min": of(np.min, 4),
            "lateral_max": of(np.max, 4)}  # fmt: skip


def red_light_context(run_dir, seeds, env_args: dict | None = None, route: str | None = None):
    """Why a run crossed a red light: a trained SIRL run's composite policy (deterministic, as evaluated) drives
    the env episodes ``seeds`` on its training route (or ``route``), and each red light it runs is a row
    (:func:`red_light_windows`): the episode's seed, the crossing, and what happened from the moment that light
    left green: its ego speed then, the prior's queries since, and the RL policy's mean fusion weight ``w``.
    ``run_dir`` None: the sparse expert's prior drives instead, in the env of ``env_args``, as in
    :func:`collision_context` (``w`` NaN)."""
    import pandas as pd

    from sirl.episode import run_episode
    from sirl.training import make_env

    driver, env_args, weight = _probe_driver(run_dir, env_args, route)
    env = make_env(seed=int(seeds[0]), **env_args)
    prior = env.get_wrapper_attr("prior")
    rows = []
    for seed in seeds:
        steps = []

        def record(k, obs, info, done, steps=steps):
            if k > 0:
                w = weight(obs, info) if weight is not None else float("nan")
                steps.append((env.unwrapped.time, float(env.unwrapped.ego[3]), w, bool(info["prior"]["fresh"]),
                              prior.next_light(), bool(info["events"].get("red_lights"))))  # fmt: skip

        run_episode(env, driver, int(seed), on_step=record)
        rows += [{"seed": int(seed), **r} for r in red_light_windows(steps)]
    env.close()
    return pd.DataFrame(rows)


def red_light_windows(steps: list[tuple]) -> list[dict]:
    """The red lights of an episode's ``steps`` (one ``(time, speed, w, fresh, light, red)`` per policy step: the
    prior's query at that step, the next stop line and its light's state ``(line, state)`` or None,
    :meth:`sirl.experts.SparseExpert.next_light`, and whether the step crossed a line on red), each a dict: the
    crossing's ``time_s`` and ``ego_speed``; ``not_green_s``, how long before it that line's light left green,
    and ``speed_then``, the ego's speed at that step; ``queries_since``, the prior's queries from then up to the
    crossing; ``last_query_s``, the time from the last query to the crossing; and ``w_since``, the mean w from
    then on (all NaN where the light was never seen green)."""
    from sirl.envs.dynamics import GREEN

    def of(light, line) -> bool:  # a step's light is that stop line's
        return light is not None and light[0] == line

    nan, out = float("nan"), []
    for i, (t, v, _, _, _, red) in enumerate(steps):
        if not red:
            continue
        line = steps[i - 1][4][0] if i > 0 and steps[i - 1][4] is not None else None  # the line it crossed
        j = i - 1
        while j >= 0 and of(steps[j][4], line) and steps[j][4][1] != GREEN:
            j -= 1
        seen = j >= 0 and of(steps[j][4], line)  # that line's light green at step j, not green from j + 1 on
        since = steps[j + 1 : i] if seen else []
        queries = [k for k in range(i) if steps[k][3]]
        out.append({"time_s": t, "ego_speed": v, "not_green_s": t - since[0][0] if since else nan,
                    "speed_then": since[0][1] if since else nan,
                    "queries_since": sum(s[3] for s in since) if since else nan,
                    "last_query_s": t - steps[queries[-1]][0] if queries else nan,
                    "w_since": float(np.mean([s[2] for s in since])) if since else nan})  # fmt: skip
    return out


def penalised_where(seeds, run_dir=None, env_args: dict | None = None, keys: tuple[str, ...] = ("hazard", "swerve"),
                    stopped_mps: float = 0.5):  # fmt: skip
    """Where the penalised steps of an episode fall (the steps off the desired pose, 0.01 of TR each): on the steps
    where the prior flags a hazard (any of ``keys`` of ``info["prior"]`` at the step's decision), where a SIRL
    with ``sigma_psi_hazard`` holds phi at the prior, or elsewhere, where the learners have a say. One row per env
    episode seed of ``seeds``: :func:`penalised_split`'s counts and the episode's TR, RC and steps.

    ``run_dir`` None: the sparse expert's prior drives the env of ``env_args`` (:func:`sirl.training.make_env`'s
    arguments; route00 by default) by its held command (:class:`sirl.episode.PriorDriver`); else the trained
    composite run in ``run_dir`` drives its training env deterministically, as evaluated, and each row also has
    the mean fusion weight ``w`` on the unflagged steps (``w_unflagged``)."""
    import pandas as pd

    from sirl.episode import run_episode
    from sirl.training import make_env

    driver, env_args, weight = _probe_driver(run_dir, env_args)
    env = make_env(seed=int(seeds[0]), **env_args)
    rows = []
    for seed in seeds:
        steps, decision = [], {}

        def record(k, obs, info, done, steps=steps, decision=decision):
            if k > 0:  # the flag (and w) the policy saw when it chose this step's action; the pose it led to
                steps.append((decision["flag"], bool(info["deviates"]), float(env.unwrapped.ego[3]), decision["w"]))
            p = info["prior"]
            decision["flag"] = any(bool(p.get(key)) for key in keys)
            decision["w"] = weight(obs, info) if weight is not None and not decision["flag"] else float("nan")

        ep = run_episode(env, driver, int(seed), on_step=record)
        m = ep.metrics
        rows.append({"seed": int(seed), "total_reward": m["total_reward"], "route_completion": m["route_completion"],
                     **penalised_split(steps, stopped_mps)})  # fmt: skip
    env.close()
    return pd.DataFrame(rows)


def penalised_split(steps: list[tuple], stopped_mps: float = 0.5) -> dict:
    """An episode's steps ``(flagged, deviates, speed, w)``, one per policy step, counted: ``steps``, ``flagged``,
    ``penalised``, ``penalised_flagged`` (off the desired pose on a flagged step), ``penalised_stopped`` (off it
    at a speed below ``stopped_mps``, e.g. waiting at a light where it began off the line) and ``w_unflagged``
    (the mean of w over the unflagged steps; NaN without one)."""
    a = np.array(steps, dtype=float).reshape(-1, 4)
    flag, dev, speed, w = a[:, 0] > 0, a[:, 1] > 0, a[:, 2], a[:, 3]
    free = w[~flag & ~np.isnan(w)]
    return {"steps": len(a), "flagged": int(flag.sum()), "penalised": int(dev.sum()),
            "penalised_flagged": int((dev & flag).sum()),
            "penalised_stopped": int((dev & (speed < stopped_mps)).sum()),
            "w_unflagged": float(free.mean()) if len(free) else float("nan")}  # fmt: skip
