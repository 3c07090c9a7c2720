"""SHA-256 sums of a checkpoint's files, written with it and checked before it is loaded.

A checkpoint whose files changed after it was saved (a flipped bit, a partial copy, four overwritten bytes) would
otherwise resume silently into another run; :func:`verify` refuses it, naming the file, and so it does a
``SHA256SUMS`` that does not list exactly the checkpoint's files (empty, partial, or with a file beside them).
``SHA256SUMS`` has ``sha256sum``'s format, so ``sha256sum -c SHA256SUMS`` checks it by hand too.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

SUMS = "SHA256SUMS"


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write(folder: str | Path, names: list[str]) -> None:
    """``folder/SHA256SUMS`` for the files ``names`` of ``folder`` (fsynced: it is part of the checkpoint)."""
    folder = Path(folder)
    text = "".join(f"{sha256(folder / n)}  {n}\n" for n in names)
    with (folder / SUMS).open("w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())


def verify(folder: str | Path, names: tuple[str, ...] | list[str]) -> None:
    """Raise ``ValueError`` naming the file when ``SHA256SUMS`` of ``folder`` does not list exactly the files
    ``names`` (one missing from it, one it lists that is no such file, a file beside them it does not list), or a
    file differs from its sum (or the sums are missing)."""
    folder = Path(folder)
    sums = folder / SUMS
    if not sums.exists():
        raise ValueError(f"{SUMS} is missing (the checkpoint cannot be checked)")
    listed = {}
    for line in sums.read_text().splitlines():
        digest, sep, name = line.partition("  ")
        if not sep or name in listed:
            raise ValueError(f"{SUMS}: bad line {line!r}; allowed: one 'SHA256  NAME' line per file")
        listed[name] = digest
    for name in names:
        if name not in listed:
            raise ValueError(f"{SUMS} does not list {name} (a partial or empty list)")
    for name in listed:
        if name not in names:
            raise ValueError(f"{SUMS} lists {name!r}, which is no file of a checkpoint; allowed: {list(names)}")
    extra = sorted(p.name for p in folder.iterdir() if p.name not in {*names, SUMS, "COMPLETE"})
    if extra:
        raise ValueError(f"{extra[0]} is not listed in {SUMS} (a file a checkpoint does not have)")
    for name in names:
        path = folder / name
        if not path.exists():
            raise ValueError(f"{name} is missing")
        if sha256(path) != listed[name]:
            raise ValueError(f"{name} does not match its sha256 in {SUMS} (changed or damaged since it was saved)")
