"""The one episode loop, over a small driver protocol.

A :class:`Driver` is told when an episode starts (after ``env.reset``) and then asked for an action per step,
from the observation and the last ``info``. The drivers here cover every caller: the experts
(:class:`ExpertDriver`), a trained model (:class:`ModelDriver`, acting as its method acts: SIRL's composite
policy, Residual RL's prior + residual, or the model's own action), the prior an env carries in
``info["prior"]`` (:class:`PriorDriver`) and uniform noise (:class:`RandomDriver`). :func:`run_episode` drives one
episode; ``sirl drive``, ``sirl render``, ``sirl evaluate``, the experts table and the notebooks all use it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from sirl import registry
from sirl.errors import InputError

MODES = ("fused", "rl-only")  # how a trained model is deployed: as trained (with its prior), or its learned part


class Driver(Protocol):
    def start(self, env, seed: int) -> None:
        """A new episode has begun on ``env`` (already reset with ``seed``)."""

    def act(self, obs: np.ndarray, info: dict) -> np.ndarray:
        """The action for the current state (``obs`` and the ``info`` of the last reset or step)."""


class ExpertDriver:
    """A hand-crafted expert of the registry (``dense-expert``, ``sparse-expert``), built afresh each episode
    (the sparse expert seeded with the episode's seed); ``options``: the expert's keyword arguments."""

    def __init__(self, name: str, **options) -> None:
        self.method = registry.get(name)
        if self.method.learns:
            raise InputError(f"driver: bad value {name!r}; allowed: an expert {list(registry.experts())}")
        self.options, self.expert = options, None

    def start(self, env, seed: int) -> None:
        self.expert = self.method.expert(env, seed=seed, **self.options)

    def act(self, obs, info) -> np.ndarray:
        return self.expert.act()


class RandomDriver:
    """Uniform actions in the env's action space, seeded with the episode's seed."""

    def start(self, env, seed: int) -> None:
        self.rng, self.space = np.random.default_rng(seed), env.action_space

    def act(self, obs, info) -> np.ndarray:
        return self.rng.uniform(self.space.low, self.space.high)


class PriorDriver:
    """The control prior's mean from ``info["prior"]`` (an env wrapped in :class:`sirl.wrappers.PriorInfoWrapper`)."""

    def start(self, env, seed: int) -> None:
        pass

    def act(self, obs, info) -> np.ndarray:
        return info["prior"]["mean"]


class ModelDriver:
    """A trained ``model`` of registry method ``method``, deployed in ``mode``.

    ``fused``: as trained (SIRL's composite policy phi; Residual RL's prior + residual); ``rl-only``: the learned
    part alone (SIRL's ensemble; Residual RL's residual on a neutral action). A method that acts without the prior
    (SAC, KL-SAC) acts the same in both. ``deterministic``: the policy's mean action (evaluation).
    """

    def __init__(self, model, method: str, mode: str = "fused", deterministic: bool = True) -> None:
        if mode not in MODES:
            raise InputError(f"mode: bad value {mode!r}; allowed: {list(MODES)}")
        self.model, self.method, self.mode, self.deterministic = model, registry.get(method), mode, deterministic
        if not self.method.learns:
            raise InputError(f"method: bad value {method!r}; allowed: a learning method {list(registry.learners())}")

    def start(self, env, seed: int) -> None:
        self.low, self.high = env.action_space.low, env.action_space.high

    @property
    def fusion_weight(self):
        """``(obs, info) -> w``, the RL policy's mean weight in SIRL's composite policy there (None for a method
        without one)."""
        if self.method.acts != "composite":
            return None

        def w(obs, info) -> float:
            prior = [info["prior"]] if self.mode == "fused" else None
            return float(self.model.composite(np.asarray(obs)[None], prior, deterministic=True)[1].mean())

        return w

    def act(self, obs, info) -> np.ndarray:
        acts, det = self.method.acts, self.deterministic
        if acts == "composite":
            return self.model.predict(obs, deterministic=det, prior=info.get("prior"), mode=self.mode)[0]
        action, _ = self.model.predict(obs, deterministic=det)
        if acts == "prior+residual":
            from sirl.wrappers import residual_action

            prior = info["prior"]["mean"] if self.mode == "fused" else (self.low + self.high) / 2
            return residual_action(prior, action, self.low, self.high)
        return action


@dataclass
class Episode:
    """How an episode ended: the last ``info`` (``info["metrics"]`` holds the episode's metrics)."""

    info: dict[str, Any]
    steps: int
    terminated: bool
    truncated: bool

    @property
    def metrics(self) -> dict[str, Any]:
        return self.info["metrics"]


def run_episode(env, driver: Driver, seed: int, on_step: Callable | None = None, max_steps: int | None = None,
                options: dict | None = None) -> Episode:  # fmt: skip
    """Reset ``env`` with ``seed`` (and ``options``), let ``driver`` drive until the episode ends (or after
    ``max_steps`` steps) and return how it ended.

    ``on_step(k, obs, info, done)`` is called after the reset (``k = 0``) and after each step ``k`` (for a
    recorder, a renderer or a probe).
    """
    obs, info = env.reset(seed=seed, options=options)
    driver.start(env, seed)
    if on_step is not None:
        on_step(0, obs, info, False)
    k, term, trunc = 0, False, False
    while not (term or trunc) and (max_steps is None or k < max_steps):
        obs, _, term, trunc, info = env.step(driver.act(obs, info))
        k += 1
        if on_step is not None:
            on_step(k, obs, info, term or trunc)
    return Episode(info, k, bool(term), bool(trunc))
