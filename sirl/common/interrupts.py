"""Ctrl-C that never lands in the middle of a save.

A ``KeyboardInterrupt`` raised while torch writes a zip (``model.save``) can surface inside C++ and abort
the process (``pybind11::error_already_set``, exit -6, or ``inline_container.cc`` enforce failures). Under
:func:`deferred` SIGINT is only noted; the save finishes (the checkpoint is complete, or the temporary one is
discarded by the next save), and then the ``KeyboardInterrupt`` is raised, between two steps, where the
command line turns it into exit 130 and one line. Outside the main thread (Ray workers, threads) signals
cannot be handled and :func:`deferred` does nothing.
"""

from __future__ import annotations

import contextlib
import functools
import signal
import threading
from collections.abc import Callable, Iterator


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Hold SIGINT back for the ``with`` body; raise ``KeyboardInterrupt`` after it if one came."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGINT)
    if previous in (signal.SIG_IGN, None):  # ignored anyway (or not set from Python): leave it alone
        yield
        return
    caught: list[int] = []
    signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt


def deferring(fn: Callable) -> Callable:
    """Decorator: run ``fn`` under :func:`deferred`."""

    @functools.wraps(fn)
    def run(*args, **kwargs):
        with deferred():
            return fn(*args, **kwargs)

    return run


def quiet_exit() -> None:
    """After an interrupt has been reported: ignore further Ctrl-C, so that a second one during the interpreter's
    shutdown (atexit handlers, joining threads) prints no traceback."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
