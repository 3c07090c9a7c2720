"""The local backend's process pool: spawned workers that end themselves once the process that started them is gone,
so that a grid killed by a signal leaves no run training on (the runs resume from their checkpoints, their locks
free). The runner's grids and the evaluations' cache (:func:`sirl.evaluation.cached`: the experts table, the
probes) share it."""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context


def worker_pool(workers: int, watch_every_s: float = 1.0) -> ProcessPoolExecutor:
    """The local backend's pool: ``workers`` spawned processes, each of which ends itself once this process is gone
    (:func:`exit_with_parent`), so that a grid killed by a signal (``kill``, ``pkill -f script.py``) leaves no run
    training on: the runs resume from their checkpoints and their locks are free."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"), initializer=exit_with_parent,
                               initargs=(os.getpid(), watch_every_s))  # fmt: skip


def exit_with_parent(parent: int, every_s: float = 1.0) -> None:
    """Worker initializer: a daemon thread that ends this process (exit status 1, no clean-up) once its parent
    ``parent`` is gone, checked every ``every_s`` seconds (a dead parent's children are handed to another process,
    so ``os.getppid()`` changes)."""
    import threading

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(every_s)
        os._exit(1)

    threading.Thread(target=watch, name="sirl-exit-with-parent", daemon=True).start()
