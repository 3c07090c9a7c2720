"""SHA-256 sums of a checkpoint's files, written with it and checked before it is loaded.

A checkpoint whose ``model.zip`` or ``state.pkl`` changed after it was saved (a flipped bit, a partial copy,
four overwritten bytes) would otherwise resume silently into another run; :func:`verify` refuses it, naming
the file. ``SHA256SUMS`` has ``sha256sum``'s format, so ``sha256sum -c SHA256SUMS`` checks it by hand too.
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


def verify(folder: str | Path) -> None:
    """Raise ``ValueError`` naming the file when a file of ``folder`` differs from its sum (or the sums are
    missing)."""
    folder = Path(folder)
    sums = folder / SUMS
    if not sums.exists():
        raise ValueError(f"{SUMS} is missing (the checkpoint cannot be checked)")
    for line in sums.read_text().splitlines():
        digest, _, name = line.partition("  ")
        path = folder / name
        if not path.exists():
            raise ValueError(f"{name} is missing")
        if sha256(path) != digest:
            raise ValueError(f"{name} does not match its sha256 in {SUMS} (changed or damaged since it was saved)")
