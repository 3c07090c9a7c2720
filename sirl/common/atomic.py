"""Files written atomically: to a fresh temp file next to the target, then renamed over it.

A reader (or a run killed mid-write) never sees half a file; on POSIX the rename is atomic. The temp file has a
unique name (:func:`tempfile.mkstemp`, created with ``O_EXCL``), so a link planted at a predictable name is
never written through, and the rename replaces whatever is at the target's name (a link too) instead of
writing into it.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_MODE = 0o666 & ~_umask()  # what open() would give a new file (mkstemp gives 0600)
DIR_MODE = 0o777 & ~_umask()  # what mkdir() would give a new folder (mkdtemp gives 0700)


@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str = ".tmp") -> Iterator[Path]:
    """A fresh, empty temp file next to ``path`` (parents created), for the body to write (by name: a model's
    ``save``, ``savefig``); renamed onto ``path`` when the body returns, removed when it fails. ``suffix``: the
    temp file's ending, for writers that pick a format by it (``".zip"``, ``".gif"``, ``".png"``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    tmp = Path(name)
    try:
        os.fchmod(fd, _MODE)
        os.close(fd)
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_json_atomic(path: str | Path, obj: Any) -> None:
    """``obj`` as JSON (indented; anything JSON lacks, such as a ``Path``, as its ``str``) to ``path``."""
    write_bytes_atomic(path, json.dumps(obj, indent=1, default=str).encode())


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """``data`` to ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_csv_atomic(path: str | Path, rows: list[dict]) -> None:
    """All ``rows`` to ``path`` as CSV, columns in the order they first appear."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with atomic_path(path) as tmp, tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
