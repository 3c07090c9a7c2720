"""One writer per run directory: an ``flock`` on ``DIR/.writer.lock``, with the holder's pid written inside.

Two ``sirl train`` (or :func:`sirl.training.train`) calls into the same directory would mix their files (the
run.json of one beside the model of the other); the second gets :class:`RunDirBusy`, naming the directory and
the holder's pid, before it writes anything. The kernel drops an ``flock`` when its holder dies, however it
dies, so a lock left by a killed process is stale by construction: the next writer takes it (and says so).
The experiment runner's own per-run lock (``DIR/.lock``, waited for) is another file, taken around this one.

Both are opened by :func:`open_lock`: never through a link (``O_NOFOLLOW``), and only when the name is a plain
file of one link (or nothing yet, then created): a lock name planted as a link to another file would
otherwise have that file truncated.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import inspect
import os
import stat
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

from sirl.errors import InputError

LOCK_NAME = ".writer.lock"


class RunDirBusy(InputError):
    """Another live process is writing into the run directory."""


def open_lock(path: str | Path, why: str = "a lock file"):
    """``path`` opened for reading and writing (created if missing, never truncated), as a text file; an
    :class:`InputError` naming it when it is a link, not a plain file, or a file with other names (a hard link)."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except OSError as e:
        raise InputError(f"{str(path)!r} ({why}): cannot be opened ({e.strerror}); allowed: a plain file, not a "
                         "link; remove it") from None  # fmt: skip
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1:
        os.close(fd)
        raise InputError(f"{str(path)!r} ({why}): not a plain file of its own (a hard link or a special file); "
                         "remove it")  # fmt: skip
    return os.fdopen(fd, "r+")


@contextlib.contextmanager
def hold(out: str | Path) -> Iterator[Path]:
    """Hold the writer lock of the run directory ``out`` (created, parents too, if missing).

    Raises :class:`RunDirBusy` at once if another process holds it. If this call created ``out`` and the body
    fails leaving nothing in it but the lock, ``out`` (and the parents it created) is removed again: a run
    refused for a bad argument leaves no empty directory behind.
    """
    out = Path(out)
    created = [p for p in [out, *out.parents] if not p.exists()]
    out.mkdir(parents=True, exist_ok=True)
    path = out / LOCK_NAME
    f = open_lock(path, "the run's writer lock")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.seek(0)
        holder = f.read().strip() or "unknown"
        f.close()
        raise _busy(out, path, holder) from None
    f.seek(0)
    stale = f.read().strip()
    if stale and stale != str(os.getpid()):
        print(f"sirl: {str(out)!r}: stale lock of pid {stale} (no longer running) taken over", file=sys.stderr)
    f.seek(0)
    f.truncate()
    f.write(f"{os.getpid()}\n")
    f.flush()
    ok = False
    try:
        yield path
        ok = True
    finally:
        if not ok and created and {p.name for p in out.iterdir()} <= {LOCK_NAME}:
            path.unlink(missing_ok=True)
            for p in created:  # out first, then the parents it needed
                with contextlib.suppress(OSError):
                    p.rmdir()
        f.seek(0)
        f.truncate()  # an unlocked, empty lock file: nothing stale to report
        f.close()


def _busy(out: Path, path: Path, holder: str) -> RunDirBusy:
    return RunDirBusy(f"run directory {str(out)!r} is in use by another process (pid {holder}, lock {str(path)!r}); "
                      "wait for it to finish or choose another --out")  # fmt: skip


def check_free(out: str | Path) -> None:
    """Raise :class:`RunDirBusy` if another process holds the writer lock of ``out``; creates nothing (a
    directory refused for another reason gets no lock file)."""
    path = Path(out) / LOCK_NAME
    try:
        f = path.open()
    except OSError:  # no lock file (or none readable): nobody holds it
        return
    with f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise _busy(Path(out), path, f.read().strip() or "unknown") from None
        fcntl.flock(f, fcntl.LOCK_UN)


def locked(arg: str = "out") -> Callable:
    """Decorator: run the function holding the writer lock of its argument ``arg`` (see :func:`hold`)."""

    def wrap(fn: Callable) -> Callable:
        sig = inspect.signature(fn)

        @functools.wraps(fn)
        def run(*args, **kwargs):
            out = sig.bind(*args, **kwargs).arguments[arg]
            with hold(out):
                return fn(*args, **kwargs)

        return run

    return wrap
