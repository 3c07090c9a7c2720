"""Probes: what trained models do beyond their evaluation episodes (the only part of the experiments that loads
models and drives the env)."""

from __future__ import annotations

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


def rl_only_evals(specs, runs, episodes: int):
    """The learned part alone (``mode="rl-only"``: SIRL's ensemble, no prior) of each trained SIRL run in ``specs``,
    on the first ``episodes`` of the run's own evaluation episodes (same seeds). Cached per run in
    ``eval_rl_only_{episodes}.csv`` beside its ``eval.csv`` (and archived with it: a restored run without its
    model still has them). Rows as :func:`sirl.runner.eval_episodes`'s."""
    from pathlib import Path

    from sirl.atomic import write_csv_atomic
    from sirl.evaluation import evaluate
    from sirl.runner import run_table

    if isinstance(episodes, bool) or not (isinstance(episodes, int) and episodes >= 1):
        raise ValueError(f"episodes: bad value {episodes!r}; allowed: an integer >= 1")
    file, done = f"eval_rl_only_{episodes}.csv", []
    for s in specs:
        run_dir = Path(runs) / s.name()
        if s.method != registry.role("ours") or not ((run_dir / file).exists() or (run_dir / "model.zip").exists()):
            continue  # neither cached nor computable (a run restored from the archive keeps its cached file)
        if not (run_dir / file).exists():
            rows = evaluate(run_dir, s.route, episodes, s.eval_seed(), mode="rl-only")
            write_csv_atomic(run_dir / file, [{"eval_route": s.route, **r} for r in rows])
        done.append(s)
    return run_table(done, runs, file)
