"""Files written atomically: to a temp file next to the target, then renamed over it.

A reader (or a run killed mid-write) never sees half a file; on POSIX the rename is atomic.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any


def _tmp(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


def write_json_atomic(path: str | Path, obj: Any) -> None:
    """``obj`` as JSON (indented; anything JSON lacks, such as a ``Path``, as its ``str``) to ``path``."""
    path = Path(path)
    tmp = _tmp(path)
    tmp.write_text(json.dumps(obj, indent=1, default=str))
    tmp.replace(path)


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """``data`` to ``path``."""
    path = Path(path)
    tmp = _tmp(path)
    tmp.write_bytes(data)
    tmp.replace(path)


def write_csv_atomic(path: str | Path, rows: list[dict]) -> None:
    """All ``rows`` to ``path`` as CSV, columns in the order they first appear."""
    path = Path(path)
    tmp = _tmp(path)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)
