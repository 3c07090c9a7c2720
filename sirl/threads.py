"""Torch's threads for training: the one place that sets them.

Small networks on a CPU train fastest with one torch thread (a 256x256 SAC update is too small to split), and
runs side by side then do not fight over cores: on a busy 2-core machine 150 SIRL steps took 1.0 s with one
thread and 22 s with torch's default of two. So :func:`sirl.training.train` (and with it ``sirl train`` and the
experiment runner) and the ``learn`` of every agent of :mod:`sirl.agents` call :func:`set_training_threads`,
which sets ``torch.set_num_threads`` to ``$SIRL_TORCH_THREADS`` (default 1). ``SIRL_TORCH_THREADS=torch``
leaves torch's own setting alone (e.g. after your own ``torch.set_num_threads(n)``).
"""

from __future__ import annotations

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
