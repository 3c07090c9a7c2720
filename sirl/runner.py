"""The experiment runner: a grid of runs, each cached under a key of its config, on local processes or Ray.

A run (:class:`RunSpec`) is one method on one route with one seed: it trains (for the learning methods)
and then drives evaluation episodes; the experts only drive. Its results live in ``ROOT/<name>/``:
``episodes.csv`` (training), ``eval.csv`` (evaluation), ``model.zip``, ``first_episode_actions.csv`` and,
written last and atomically, ``result.json``. A run whose ``result.json`` exists is finished and is
skipped, so a rerun of a grid computes only what is missing, and an interrupted grid resumes.

The key is the run configuration's (:meth:`sirl.config.RunConfig.key`): a hash of its canonical form (every
default filled in) and of the version of the code that makes the numbers (:data:`sirl.common.runcode.RUN_CODE_VERSION`,
bumped by hand when a change to the env, the experts, the agents, the fusion, training, evaluation or
``configs/methods.yaml`` can change a run's numbers): bump it and every run is computed afresh. How the spec is
laid out in Python is not part of it.

Backends, behind one switch (``backend=``): ``"local"`` (one process per core, the default) and
``"ray"`` (``ray.init(address=...)`` for a cluster, a local Ray instance otherwise). Every run seeds
everything from its spec, so both backends give the same numbers.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from sirl import registry
from sirl.common import runcode, threads
from sirl.common.atomic import atomic_path, write_json_atomic
from sirl.common.pool import exit_with_parent, worker_pool  # noqa: F401 (tests import them from here)
from sirl.common.precision import cpu_model
from sirl.common.runlock import open_lock
from sirl.common.spec import TRAFFIC_DEFAULT, run_config
from sirl.config import EVAL_SEED, PRIOR_FIELDS, SCHEMA, RunConfig, freeze
from sirl.errors import InputError

BACKENDS = ("local", "ray")


@dataclass(frozen=True)
class RunSpec:
    """One run of a grid: its configuration (:class:`sirl.config.RunConfig`: ``method`` trained on ``route`` for
    ``steps`` env steps with ``seed``, then evaluated) and ``tags``, labels for tables that are not part of it.

    The evaluation section's routes are each driven for ``eval_episodes`` episodes with the deterministic policy
    (for SIRL: the composite policy). An expert has steps 0, no sigma_psi and no hyper-parameters. Build one with
    :func:`spec`; the properties read the configuration's fields.
    """

    config: RunConfig
    tags: tuple[tuple[str, Any], ...] = field(default=(), compare=False)  # labels for tables, not in the key

    method = property(lambda self: self.config.agent.method)
    route = property(lambda self: self.config.env.route)
    seed = property(lambda self: self.config.seed)
    steps = property(lambda self: self.config.agent.steps)
    sigma_psi = property(lambda self: self.config.agent.sigma_psi)
    traffic = property(lambda self: self.config.env.traffic)
    routes = property(lambda self: self.config.evaluation.routes or (self.route,))
    eval_episodes = property(lambda self: self.config.evaluation.episodes)

    @property
    def learns(self) -> bool:
        return registry.get(self.method).learns

    def train_spec(self) -> RunConfig:
        """What the run trains: its configuration less the evaluation section (:meth:`RunConfig.training`)."""
        return self.config.training()

    def key(self) -> str:
        return self.config.key()

    def name(self) -> str:
        """The run's directory name: readable, and unique by its key."""
        sigma = "" if self.sigma_psi is None else f"_sp{self.sigma_psi:g}"
        return f"{self.method}_{self.route}_s{self.seed}{sigma}_{self.key()}"

    def eval_seed(self) -> int:
        return self.config.evaluation.seed_base + 100 * self.seed

    def on_routes(self, routes: tuple[str, ...]) -> RunSpec:
        """This run evaluated on ``routes`` instead (empty: the training route)."""
        evaluation = replace(self.config.evaluation, routes=tuple(routes) or (self.route,))
        return RunSpec(replace(self.config, evaluation=evaluation), self.tags)

    @classmethod
    def from_config(cls, c: RunConfig, tags: dict | None = None) -> RunSpec:
        """The spec of a run configuration (``result.json``'s ``config``), with ``tags``."""
        return cls(c, freeze(tags or {}))


def from_result(done: dict) -> RunSpec:
    """The spec a ``result.json`` records: its ``config`` (this schema's), or the flat ``spec`` written before the
    run configuration had sections (how :func:`sirl.experiments.archive.rekey` reads older runs)."""
    if "config" in done:
        return RunSpec.from_config(RunConfig.from_dict(done["config"], "result.json: config"), done.get("tags"))
    d = dict(done["spec"])
    tags = {k: v for k, v in d.pop("tags", [])}
    learns = registry.get(d["method"]).learns
    hyper = {k: v for k, v in d.pop("hyper", [])}
    env_config = {k: v for k, v in d.pop("env_config", [])}
    return spec(d["method"], d["route"], d["seed"], d.get("steps", 0), sigma_psi=d.get("sigma_psi"),
                traffic=d.get("traffic", TRAFFIC_DEFAULT), eval_routes=tuple(d.get("eval_routes") or ()),
                eval_episodes=d.get("eval_episodes", 1), env_config=_plain_pairs(env_config),
                hyper=_plain_pairs(hyper) if learns else None, tags=tags)  # fmt: skip


def _plain_pairs(d: dict) -> dict:
    """Values of an older ``result.json``'s spec, where dicts were lists of ``[key, value]`` pairs."""

    def value(v):
        if isinstance(v, list) and v and all(isinstance(x, list) and len(x) == 2 and isinstance(x[0], str) for x in v):
            return {k: value(x) for k, x in v}
        return v

    return {k: value(v) for k, v in d.items()}


def spec(method: str, route: str, seed: int, steps: int = 0, *, sigma_psi: float | None = None,
         traffic: str = TRAFFIC_DEFAULT, eval_routes: tuple[str, ...] = (), eval_episodes: int = 1,
         env_config: dict | None = None, hyper: dict | None = None, tags: dict | None = None,
         eval_seed_base: int = EVAL_SEED) -> RunSpec:  # fmt: skip
    """A checked :class:`RunSpec` from plain values, the method's defaults filled in
    (:func:`sirl.common.spec.run_config`); an :class:`~sirl.errors.InputError` naming a bad field."""
    c = run_config(method, route, seed, steps, sigma_psi=sigma_psi, traffic=traffic, env_config=env_config,
                   hyper=hyper, eval_routes=tuple(eval_routes), eval_episodes=eval_episodes,
                   eval_seed_base=eval_seed_base)  # fmt: skip
    return RunSpec(c, freeze(tags or {}))


def is_done(s: RunSpec, root: str | Path) -> bool:
    return (Path(root) / s.name() / "result.json").exists()


def execute(s: RunSpec, root: str | Path, position: int | None = None,
            checkpoint_every: int | None = None) -> dict[str, Any]:  # fmt: skip
    """Run ``s`` into ``root/<name>/`` unless it is finished; returns its ``result.json``.

    ``position``: where this run's progress bar goes (tqdm ``position``); ``None``: no bar.
    ``checkpoint_every``: checkpoint the training every this many env steps; a run that was interrupted goes
    on from its last checkpoint (or from its model, if only the evaluation was left), to the same numbers.
    A run whose training a finished run in ``root`` has already done (one that evaluates other routes or more
    episodes: :func:`trained_elsewhere`) takes that run's model and training episodes instead of training again;
    its ``result.json`` names that run (``trained_in``).
    """
    run_dir = Path(root) / s.name()
    done = run_dir / "result.json"
    if done.exists():
        return json.loads(done.read_text())
    run_dir.mkdir(parents=True, exist_ok=True)
    with open_lock(run_dir / ".lock", "the runner's lock of the run") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # two grids asking for the same run: one computes, the other waits
        if done.exists():
            return json.loads(done.read_text())
        return _execute(s, run_dir, position, checkpoint_every)


def _execute(s: RunSpec, run_dir: Path, position: int | None, checkpoint_every: int | None) -> dict[str, Any]:
    done = run_dir / "result.json"
    t0 = time.perf_counter()
    trained_in = None
    if not s.learns:
        eval_rows = drive_expert(s)
        n_train = 0
    else:
        from sirl.callbacks import RunBar
        from sirl.common import checkpoint
        from sirl.evaluation import evaluate
        from sirl.training import train

        bars = [] if position is None else [RunBar(s.steps, position, f"{s.method} {s.route} s{s.seed}")]
        resume = (run_dir / "model.zip").exists() or checkpoint.latest(run_dir) is not None
        if not resume and (donor := trained_elsewhere(s, run_dir.parent)) is not None:
            adopt_training(donor, run_dir)
            trained_in, resume = donor.name, True
        # its own run directory: a fresh start replaces what a killed try left (force)
        model, rows = train(s.config, run_dir, record_first_episode=True, callbacks=bars,
                            checkpoint_every=checkpoint_every, resume=resume, force=not resume)  # fmt: skip
        n_train = len(rows)
        eval_rows = []
        for route in s.routes:
            if s.eval_episodes:
                for row in evaluate(run_dir, route, s.eval_episodes, s.eval_seed(), model=model):
                    eval_rows.append({"eval_route": route, **row})
    from sirl.common.atomic import write_csv_atomic

    if eval_rows:
        write_csv_atomic(run_dir / "eval.csv", eval_rows)
    result = {"schema": SCHEMA, "run_code_version": runcode.code_version(), "config": s.config.to_dict(),
              "tags": dict(s.tags), "key": s.key(), "name": s.name(), "training_episodes": n_train,
              "eval_episodes": len(eval_rows), "wall_s": round(time.perf_counter() - t0, 2),
              "torch_threads": threads.training_threads(), "cpu": cpu_model(), "commit": runcode.source_commit(),
              "precision": s.config.agent.hyper.get("precision", "fp32") if s.learns else None}  # fmt: skip
    if trained_in is not None:
        result["trained_in"] = trained_in
    write_json_atomic(done, result)
    return result


def trained_elsewhere(s: RunSpec, root: str | Path) -> Path | None:
    """A finished run in ``root`` whose training is ``s``'s (the same :meth:`RunSpec.train_spec`, made with the same
    code version) and whose model is still there; None if there is none.

    A run differs from such a run only in what it evaluates (its evaluation section), so its training need not be
    computed again: :func:`adopt_training` copies it.
    """
    mine = s.train_spec()
    for result in sorted(Path(root).glob("*/result.json")):
        run = result.parent
        if run.name == s.name() or not (run / "model.zip").exists() or not (run / "run.json").exists():
            continue
        try:
            done = json.loads(result.read_text())
            theirs = from_result(done)
            same = theirs.train_spec() == mine and theirs.key() == done["key"]
        except (OSError, ValueError, KeyError, TypeError):
            continue  # not a run this code can read: never a donor
        if same:
            return run
    return None


def adopt_training(donor: str | Path, run_dir: str | Path) -> None:
    """Copy the training of the finished run in ``donor`` into ``run_dir`` (its spec, training episodes, first
    episode's actions and model, the model last), so that ``train(..., resume=True)`` there loads it."""
    donor, run_dir = Path(donor), Path(run_dir)
    for name in ("run.json", "episodes.csv", "first_episode_actions.csv", "model.zip"):
        if (donor / name).exists():
            with atomic_path(run_dir / name) as tmp:
                shutil.copyfile(donor / name, tmp)


def drive_expert(s: RunSpec, first_seed: int | None = None, episodes: int | None = None) -> list[dict]:
    """The expert run ``s``'s evaluation episodes on each of its routes: ``episodes`` (default the spec's) from env
    seed ``first_seed`` on (default :meth:`RunSpec.eval_seed`: the seeds of a learning method's run with the same
    spec seed), in the spec's traffic and env config. The prior's options (``flagged_interval_m``, ...: the fields of
    :class:`sirl.config.PriorConfig` not at their default) go to the sparse expert, as :func:`sirl.training.make_env`
    gives them to a learner's prior. A row per episode, as ``eval.csv``'s."""
    from sirl.evaluation import EpisodeSpec, expert_episode

    first = s.eval_seed() if first_seed is None else first_seed
    config = {k: v for k, v in s.config.env_args().items() if k != "route"}
    expert = {k: config.pop(k) for k in PRIOR_FIELDS if k in config}
    rows = []
    for route in s.routes:
        for ep in range(s.eval_episodes if episodes is None else episodes):
            out = expert_episode(EpisodeSpec(s.method, route, first + ep, config, expert))
            rows.append({"eval_route": route, "episode": ep, "seed": first + ep, "mode": "expert",
                         **{k: v for k, v in out.items() if not isinstance(v, list | dict)}})  # fmt: skip
    return rows


def _worker(args: tuple[RunSpec, str, int | None, int | None, str], n_threads: int | None = None) -> dict[str, Any]:
    *run, version = args
    runcode.use_version(version)  # the grid's code version, not this process's
    with threads.threads_env(n_threads):
        return execute(*run)


def _threads_for(concurrent: int) -> int | None:
    """Torch threads of a run started with ``concurrent`` runs going (itself included): the spare cores shared
    out (:func:`sirl.common.threads.spare_threads`), or None (leave it to ``$SIRL_TORCH_THREADS``) where that is set."""
    return None if os.environ.get(threads.ENV) is not None else threads.spare_threads(concurrent)


class GridError(RuntimeError):
    """Some runs of a grid failed (the others finished and are cached); names each failed run."""


def run_grid(specs: Iterable[RunSpec], root: str | Path, backend: str = "local", workers: int | None = None,
             address: str | None = None, progress: bool = True,
             checkpoint_every: int | None = None) -> list[dict[str, Any]]:  # fmt: skip
    """Run every spec not yet finished under ``root``; returns all results, in the order of ``specs``.

    ``backend``: ``"local"`` (``workers`` processes, default one per core) or ``"ray"`` (``address`` of a
    cluster, or a local Ray instance with ``workers`` CPUs; on a cluster ``root`` must be a folder every node
    sees). ``progress``: a bar for the grid and one per running run. ``checkpoint_every``: see :func:`execute`.
    Torch threads (local backend): a run that starts while fewer runs than ``workers`` are left gets the spare
    cores (:func:`sirl.common.threads.spare_threads`; ``$SIRL_TORCH_THREADS``, where set, wins); on Ray every run is a
    task of one CPU with one thread. ``result.json`` records the threads and the CPU model of each run.

    The local backend spawns its worker processes, which import the calling script: in a script, call
    ``run_grid`` under ``if __name__ == "__main__":`` (notebooks need nothing).
    """
    from tqdm import tqdm

    if backend not in BACKENDS:
        raise InputError(f"backend: bad value {backend!r}; allowed: {list(BACKENDS)}")
    if workers is not None and not (isinstance(workers, int) and workers >= 1):
        raise InputError(f"workers: bad value {workers!r}; allowed: None or an integer >= 1")
    specs = list(dict.fromkeys(specs))  # the same run asked twice runs once
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    todo = [s for s in specs if not is_done(s, root)]
    workers = workers or os.cpu_count() or 1
    bar = tqdm(total=len(specs), initial=len(specs) - len(todo), desc="runs", unit="run", disable=not progress)
    args = [(s, str(root.resolve()), None, checkpoint_every, runcode.code_version()) for s in todo]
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


def _fail(failed: list[str], s: RunSpec, e: BaseException) -> None:
    """Note a failed run, and say so on stderr at once: a grid of hours that is cut short before its end (where
    :class:`GridError` lists the failures) would otherwise never say why a run did not finish."""
    import sys

    failed.append(f"{s.name()}: {type(e).__name__}: {e}")
    print(f"sirl: run failed, the grid goes on: {failed[-1]}", file=sys.stderr, flush=True)


def _run_local(args: Sequence[tuple], workers: int, progress: bool, bar, failed: list[str]) -> None:
    """``workers`` spawned processes (in this one if 1); each run's bar takes a free line under the grid's bar.
    A failed run is noted and the grid goes on."""
    if workers == 1:
        for s, root, _, every, version in args:
            try:
                _worker((s, root, 1 if progress else None, every, version), _threads_for(1))
            except Exception as e:
                _fail(failed, s, e)
            bar.update()
        return
    free = list(range(1, workers + 1))
    pending = list(args)
    with worker_pool(workers) as pool:
        running = {}
        while pending or running:
            while pending and free:
                (s, root, _, every, version), pos = pending.pop(0), free.pop(0)
                job = (s, root, pos if progress else None, every, version)
                # fewer runs left than workers: this one gets the spare cores as threads
                n_threads = _threads_for(min(workers, len(running) + 1 + len(pending)))
                running[pool.submit(_worker, job, n_threads)] = (pos, s)
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for f in finished:
                pos, s = running.pop(f)
                free.append(pos)
                if f.exception() is not None:
                    _fail(failed, s, f.exception())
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
                    _fail(failed, spec_of[ref], e)
            bar.update(len(finished))
    finally:
        if started:
            ray.shutdown()


def _spec_columns(s: RunSpec) -> dict[str, Any]:
    """The spec's columns in tables: ``train_route``, ``train_seed`` and ``budget`` (steps), beside the episode's own
    ``seed`` and ``steps``."""
    return {"method": s.method, "train_route": s.route, "train_seed": s.seed, "budget": s.steps,
            "sigma_psi": s.sigma_psi, "run": s.name(), **dict(s.tags)}  # fmt: skip


def run_table(specs: Iterable[RunSpec], root: str | Path, file: str):
    """The CSV ``file`` of every run in ``specs`` that has one, concatenated, with the spec's columns in front."""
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
    return run_table(specs, root, "episodes.csv")


def eval_episodes(specs: Iterable[RunSpec], root: str | Path):
    """Every evaluation episode of the runs (``eval.csv``), with the spec's columns in front."""
    return run_table(specs, root, "eval.csv")


def first_episode_actions(specs: Iterable[RunSpec], root: str | Path):
    """The executed actions and the prior of each run's first training episode."""
    return run_table(specs, root, "first_episode_actions.csv")
