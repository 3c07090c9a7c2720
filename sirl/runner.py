"""The experiment runner: a grid of runs, each cached under a key of its config, on local processes or Ray.

A run (:class:`RunSpec`) is one method on one route with one seed: it trains (for the learning methods)
and then drives evaluation episodes; the experts only drive. Its results live in ``ROOT/<name>/``:
``episodes.csv`` (training), ``eval.csv`` (evaluation), ``model.zip``, ``first_episode_actions.csv`` and,
written last and atomically, ``result.json``. A run whose ``result.json`` exists is finished and is
skipped, so a rerun of a grid computes only what is missing, and an interrupted grid resumes.

The key hashes the spec and the source of the code that makes the numbers (the env, the experts, the
agents, the fusion and the training glue): change any of them and the run is computed afresh.

Backends, behind one switch (``backend=``): ``"local"`` (one process per core, the default) and
``"ray"`` (``ray.init(address=...)`` for a cluster, a local Ray instance otherwise). Every run seeds
everything from its spec, so both backends give the same numbers.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from sirl.atomic import write_json_atomic
from sirl.training import METHODS

EXPERTS = ("dense-expert", "sparse-expert")
ALL_METHODS = (*METHODS, *EXPERTS)
BACKENDS = ("local", "ray")
EVAL_SEED = 10_000  # evaluation episodes of a run with seed s use seeds EVAL_SEED + 100 s + episode


@dataclass(frozen=True)
class RunSpec:
    """One run: ``method`` trained on ``route`` for ``steps`` env steps with ``seed``, then evaluated.

    ``eval_routes`` (default: the training route) are each driven for ``eval_episodes`` episodes with the
    deterministic policy (for SIRL: the composite policy). ``hyper`` overrides stable-baselines3 keyword
    arguments (e.g. ``(("learning_starts", 50),)``); ``env_config`` adds env config keys. Both are tuples
    of ``(key, value)`` pairs, so that a spec is hashable; :func:`spec` builds one from plain dicts.
    """

    method: str
    route: str
    seed: int
    steps: int = 0
    sigma_prior: float | None = None
    traffic: str = "dense"
    eval_routes: tuple[str, ...] = ()
    eval_episodes: int = 1
    env_config: tuple[tuple[str, Any], ...] = ()
    hyper: tuple[tuple[str, Any], ...] = ()
    tags: tuple[tuple[str, Any], ...] = field(default=(), compare=False)  # labels for tables, not in the key

    def __post_init__(self) -> None:
        _check(self)

    @property
    def routes(self) -> tuple[str, ...]:
        return self.eval_routes or (self.route,)

    def key(self) -> str:
        d = asdict(self)
        d.pop("tags")
        blob = json.dumps(d, sort_keys=True, default=list) + code_version()
        return hashlib.sha1(blob.encode()).hexdigest()[:12]

    def name(self) -> str:
        """The run's directory name: readable, and unique by its key."""
        sigma = "" if self.sigma_prior is None else f"_sp{self.sigma_prior:g}"
        return f"{self.method}_{self.route}_s{self.seed}{sigma}_{self.key()}"

    def eval_seed(self) -> int:
        return EVAL_SEED + 100 * self.seed


def spec(method: str, route: str, seed: int, steps: int = 0, *, env_config: dict | None = None,
         hyper: dict | None = None, tags: dict | None = None, **kw) -> RunSpec:  # fmt: skip
    """A :class:`RunSpec` from plain dicts."""

    def items(d):
        return tuple(sorted((d or {}).items()))

    return RunSpec(method, route, seed, steps, env_config=items(env_config), hyper=items(hyper), tags=items(tags), **kw)


def _check(s: RunSpec) -> None:
    def bad(name, value, allowed):
        raise ValueError(f"{name}: bad value {value!r}; allowed: {allowed}")

    if s.method not in ALL_METHODS:
        bad("method", s.method, list(ALL_METHODS))
    if not (isinstance(s.seed, int) and s.seed >= 0):
        bad("seed", s.seed, "an integer >= 0")
    if not isinstance(s.steps, int) or s.steps < 0 or (s.method in METHODS) != (s.steps >= 1):
        bad("steps", s.steps, "an integer >= 1 for a learning method, 0 for an expert")
    if s.method in EXPERTS and (s.sigma_prior is not None or s.hyper):
        bad("sigma_prior" if s.sigma_prior is not None else "hyper", s.sigma_prior if s.sigma_prior is not None
            else dict(s.hyper), f"None and no hyper-parameters for {s.method} (it does not learn)")  # fmt: skip
    if not (isinstance(s.eval_episodes, int) and s.eval_episodes >= 0):
        bad("eval_episodes", s.eval_episodes, "an integer >= 0")
    clash = sorted({"route", "traffic"} & {k for k, _ in s.env_config})
    if clash:
        bad("env_config", clash, "env config keys other than 'route' and 'traffic' (they are the spec's own fields)")
    if s.sigma_prior is not None and not (isinstance(s.sigma_prior, int | float) and s.sigma_prior > 0):
        bad("sigma_prior", s.sigma_prior, "None or a number > 0")


_CODE_FILES = ("envs/*.py", "agents/*.py", "experts.py", "fusion.py", "training.py", "recording.py", "checkpoint.py",
               "evaluation.py", "runner.py")  # fmt: skip
_VERSION: str | None = None


def code_version() -> str:
    """A hash of the source that determines a run's numbers (the env, the experts and their evaluation, the
    agents, training, checkpoints and this runner), computed once per process: a grid's workers get the grid's
    own (so a file edited while a grid runs cannot change the names of its runs)."""
    global _VERSION
    if _VERSION is None:
        root = Path(__file__).parent
        files = sorted(f for pattern in _CODE_FILES for f in root.glob(pattern))
        _VERSION = hashlib.sha1(b"".join(f.read_bytes() for f in files)).hexdigest()[:12]
    return _VERSION


def is_done(s: RunSpec, root: str | Path) -> bool:
    return (Path(root) / s.name() / "result.json").exists()


def execute(s: RunSpec, root: str | Path, position: int | None = None,
            checkpoint_every: int | None = None) -> dict[str, Any]:  # fmt: skip
    """Run ``s`` into ``root/<name>/`` unless it is finished; returns its ``result.json``.

    ``position``: where this run's progress bar goes (tqdm ``position``); ``None``: no bar.
    ``checkpoint_every``: checkpoint the training every this many env steps; a run that was interrupted goes
    on from its last checkpoint (or from its model, if only the evaluation was left), to the same numbers.
    """
    run_dir = Path(root) / s.name()
    done = run_dir / "result.json"
    if done.exists():
        return json.loads(done.read_text())
    run_dir.mkdir(parents=True, exist_ok=True)
    with (run_dir / ".lock").open("w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # two grids asking for the same run: one computes, the other waits
        if done.exists():
            return json.loads(done.read_text())
        return _execute(s, run_dir, position, checkpoint_every)


def _execute(s: RunSpec, run_dir: Path, position: int | None, checkpoint_every: int | None) -> dict[str, Any]:
    done = run_dir / "result.json"
    t0 = time.perf_counter()
    config = {"traffic": s.traffic, **dict(s.env_config)}
    if s.method in EXPERTS:
        eval_rows = _drive_expert(s, config)
        n_train = 0
    else:
        from sirl import checkpoint
        from sirl.training import evaluate, train

        bars = [] if position is None else [RunBar(s.steps, position, f"{s.method} {s.route} s{s.seed}")]
        resume = (run_dir / "model.zip").exists() or checkpoint.latest(run_dir) is not None
        _, rows = train(s.method, s.route, s.steps, s.seed, run_dir, sigma_prior=s.sigma_prior, traffic=s.traffic,
                        env_config=dict(s.env_config), record_first_episode=True, callbacks=bars,
                        checkpoint_every=checkpoint_every, resume=resume, **dict(s.hyper))  # fmt: skip
        n_train = len(rows)
        eval_rows = []
        for route in s.routes:
            if s.eval_episodes:
                for row in evaluate(run_dir, route, s.eval_episodes, s.eval_seed(), traffic=s.traffic):
                    eval_rows.append({"eval_route": route, **row})
    from sirl.atomic import write_csv_atomic

    if eval_rows:
        write_csv_atomic(run_dir / "eval.csv", eval_rows)
    result = {"spec": asdict(s), "key": s.key(), "name": s.name(), "training_episodes": n_train,
              "eval_episodes": len(eval_rows), "wall_s": round(time.perf_counter() - t0, 2)}  # fmt: skip
    write_json_atomic(done, result)
    return result


def _drive_expert(s: RunSpec, config: dict) -> list[dict]:
    """The expert's evaluation episodes, on the same seeds as a learning method's with the same spec seed."""
    from sirl.evaluation import EpisodeSpec, run_episode

    rows = []
    for route in s.routes:
        for ep in range(s.eval_episodes):
            seed = s.eval_seed() + ep
            out = run_episode(EpisodeSpec(s.method, route, seed, config))
            rows.append({"eval_route": route, "episode": ep, "seed": seed, "mode": "expert",
                         **{k: v for k, v in out.items() if not isinstance(v, list | dict)}})  # fmt: skip
    return rows


class RunBar(BaseCallback):
    """A tqdm bar of one run's env steps at line ``position``, as a stable-baselines3 callback."""

    def __init__(self, total: int, position: int, desc: str) -> None:
        super().__init__()
        self.total, self.position, self.desc = total, position, desc

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        self.bar = tqdm(total=self.total, initial=self.num_timesteps, position=self.position, leave=False,
                        desc=self.desc, unit="step", mininterval=2.0)  # fmt: skip

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


def _worker(args: tuple[RunSpec, str, int | None, int | None, str]) -> dict[str, Any]:
    global _VERSION
    *run, _VERSION = args  # the grid's code version, not this process's
    return execute(*run)


class GridError(RuntimeError):
    """Some runs of a grid failed (the others finished and are cached); names each failed run."""


def run_grid(specs: Iterable[RunSpec], root: str | Path, backend: str = "local", workers: int | None = None,
             address: str | None = None, progress: bool = True,
             checkpoint_every: int | None = None) -> list[dict[str, Any]]:  # fmt: skip
    """Run every spec not yet finished under ``root``; returns all results, in the order of ``specs``.

    ``backend``: ``"local"`` (``workers`` processes, default one per core) or ``"ray"`` (``address`` of a
    cluster, or a local Ray instance with ``workers`` CPUs; on a cluster ``root`` must be a folder every node
    sees). ``progress``: a bar for the grid and one per running run. ``checkpoint_every``: see :func:`execute`.

    The local backend spawns its worker processes, which import the calling script: in a script, call
    ``run_grid`` under ``if __name__ == "__main__":`` (notebooks need nothing).
    """
    from tqdm.auto import tqdm

    if backend not in BACKENDS:
        raise ValueError(f"backend: bad value {backend!r}; allowed: {list(BACKENDS)}")
    if workers is not None and not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers: bad value {workers!r}; allowed: None or an integer >= 1")
    specs = list(dict.fromkeys(specs))  # the same run asked twice runs once
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    todo = [s for s in specs if not is_done(s, root)]
    workers = workers or os.cpu_count() or 1
    bar = tqdm(total=len(specs), initial=len(specs) - len(todo), desc="runs", unit="run", disable=not progress)
    args = [(s, str(root.resolve()), None, checkpoint_every, code_version()) for s in todo]
    failed: list[str] = []
    if todo:
        if backend == "ray":
            _run_ray(args, workers, address, bar, failed)
        else:
            _run_local(args, workers, progress, bar, failed)
    bar.close()
    if failed:
        raise GridError(f"{len(failed)} of {len(specs)} runs failed (the others are cached): " + "; ".join(failed))
    return [json.loads((root / s.name() / "result.json").read_text()) for s in specs]


def _failure(s: RunSpec, e: BaseException) -> str:
    return f"{s.name()}: {type(e).__name__}: {e}"


def _run_local(args: Sequence[tuple], workers: int, progress: bool, bar, failed: list[str]) -> None:
    """``workers`` spawned processes (in this one if 1); each run's bar takes a free line under the grid's bar.
    A failed run is noted and the grid goes on."""
    if workers == 1:
        for s, root, _, every, version in args:
            try:
                _worker((s, root, 1 if progress else None, every, version))
            except Exception as e:
                failed.append(_failure(s, e))
            bar.update()
        return
    free = list(range(1, workers + 1))
    pending = list(args)
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        running = {}
        while pending or running:
            while pending and free:
                (s, root, _, every, version), pos = pending.pop(0), free.pop(0)
                job = (s, root, pos if progress else None, every, version)
                running[pool.submit(_worker, job)] = (pos, s)
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for f in finished:
                pos, s = running.pop(f)
                free.append(pos)
                if f.exception() is not None:
                    failed.append(_failure(s, f.exception()))
                bar.update()


def _run_ray(args: Sequence[tuple], workers: int, address: str | None, bar, failed: list[str]) -> None:
    """Each run a Ray task of one CPU; a failed run is noted and the grid goes on. On a cluster the runs' folder
    must be one that every node sees (the per-run lock is an ``flock``, which some network file systems ignore)."""
    import ray

    started = not ray.is_initialized()
    address = address or os.environ.get("RAY_ADDRESS")  # a cluster named the Ray way: no num_cpus then
    if started:
        kw = {"address": address} if address else {"num_cpus": workers}
        ray.init(include_dashboard=False, log_to_driver=False, **kw)
    try:
        remote = ray.remote(num_cpus=1)(_worker)
        spec_of = {remote.remote(a): a[0] for a in args}
        refs = list(spec_of)
        while refs:
            finished, refs = ray.wait(refs, num_returns=1)
            for ref in finished:
                try:
                    ray.get(ref)
                except Exception as e:
                    failed.append(_failure(spec_of[ref], e))
            bar.update(len(finished))
    finally:
        if started:
            ray.shutdown()


def _spec_columns(s: RunSpec) -> dict[str, Any]:
    """The spec's columns in tables: ``train_route``, ``train_seed`` and ``budget`` (steps), beside the episode's own
    ``seed`` and ``steps``."""
    return {"method": s.method, "train_route": s.route, "train_seed": s.seed, "budget": s.steps,
            "sigma_prior": s.sigma_prior, "run": s.name(), **dict(s.tags)}  # fmt: skip


def _table(specs: Iterable[RunSpec], root: str | Path, file: str):
    import pandas as pd

    frames = []
    for s in specs:
        path = Path(root) / s.name() / file
        if path.exists() and path.stat().st_size:
            df = pd.read_csv(path)
            for k, v in reversed(_spec_columns(s).items()):
                df.insert(0, k, v)
            frames.append(df)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def training_episodes(specs: Iterable[RunSpec], root: str | Path):
    """Every training episode of the runs (``episodes.csv``), with the spec's columns in front."""
    return _table(specs, root, "episodes.csv")


def eval_episodes(specs: Iterable[RunSpec], root: str | Path):
    """Every evaluation episode of the runs (``eval.csv``), with the spec's columns in front."""
    return _table(specs, root, "eval.csv")


def first_episode_actions(specs: Iterable[RunSpec], root: str | Path):
    """The executed actions and the prior of each run's first training episode."""
    return _table(specs, root, "first_episode_actions.csv")
