"""Torch's threads for training: the one place that sets them.

Small networks on a CPU train fastest with one torch thread (a 256x256 SAC update is too small to split), and
runs side by side then do not fight over cores: on a busy 2-core machine 150 SIRL steps took 1.0 s with one
thread and 22 s with torch's default of two. So :func:`sirl.training.train` (and with it ``sirl train`` and the
experiment runner) and the ``learn`` of every agent of :mod:`sirl.agents` call :func:`set_training_threads`,
which sets ``torch.set_num_threads`` to ``$SIRL_TORCH_THREADS`` (default 1); so does
:func:`sirl.training.load`, for every deployment of a saved run (``sirl evaluate``, ``sirl render``, the
experiments' probes), whose forward passes are as small. ``SIRL_TORCH_THREADS=torch``
leaves torch's own setting alone (e.g. after your own ``torch.set_num_threads(n)``).

The experiment runner shares the cores out (:func:`spare_threads`): a run that starts while fewer runs than
cores are left gets the spare cores as threads (the last runs of a grid, a grid of one run), unless
``$SIRL_TORCH_THREADS`` is set, which always wins. The thread count did not change a run's numbers where
measured (a 450-step SIRL run on an AMD EPYC: the same parameters, bit for bit, with 1 and 2 threads).
"""

from __future__ import annotations

import contextlib
import os

from sirl.errors import InputError

ENV = "SIRL_TORCH_THREADS"
DEFAULT = 1


def training_threads() -> int | None:
    """The threads training uses: ``$SIRL_TORCH_THREADS`` (an integer >= 1), None for ``torch`` (torch's own)."""
    value = os.environ.get(ENV, str(DEFAULT)).strip()
    if value == "torch":
        return None
    try:
        n = int(value)
    except ValueError:
        n = 0
    if n < 1:
        raise InputError(f"{ENV}: bad value {value!r}; allowed: an integer >= 1, or 'torch' (torch's own setting)")
    return n


def set_training_threads() -> int | None:
    """Set torch's intra-op threads to :func:`training_threads` (unless it is None); returns it."""
    n = training_threads()
    if n is not None:
        import torch

        if torch.get_num_threads() != n:
            torch.set_num_threads(n)
    return n


def spare_threads(concurrent: int, cores: int | None = None) -> int:
    """Threads for each of ``concurrent`` runs side by side on ``cores`` cores (default: this machine's):
    the cores shared out evenly, at least one each."""
    if isinstance(concurrent, bool) or not (isinstance(concurrent, int) and concurrent >= 1):
        raise InputError(f"concurrent: bad value {concurrent!r}; allowed: an integer >= 1")
    cores = cores or os.cpu_count() or 1
    return max(1, cores // concurrent)


@contextlib.contextmanager
def threads_env(n: int | None):
    """``$SIRL_TORCH_THREADS`` set to ``n`` inside the block (nothing if ``n`` is None), restored after it."""
    if n is None:
        yield
        return
    before = os.environ.get(ENV)
    os.environ[ENV] = str(n)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(ENV, None)
        else:
            os.environ[ENV] = before
