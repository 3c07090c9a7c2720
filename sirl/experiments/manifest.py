"""The archive's manifest: ``data/PROFILE/runs/SHA256SUMS``, the SHA-256 of every archived file, one line each.

:mod:`sirl.experiments.archive` writes a line for each file it archives (:func:`sirl.experiments.archive.save`)
and moves them with the runs it renames (``rekey``); every read of the archive (restoring runs into ``runs/``,
so every table made from the archive, ``make tables`` included) first checks the whole archive against it
(:func:`verify`). A file changed since it was archived (a rewritten ``eval.csv.gz``, a truncated gzip), one
listed but missing, or one in a run's folder that is not listed is an :class:`~sirl.errors.InputError` naming the
run and the file: never tabulated silently, never dropped. The format is ``sha256sum``'s, paths relative to the
archive (``RUN/FILE.gz``), so ``cd data/quick/runs && sha256sum -c SHA256SUMS`` checks it by hand too.

What is not a run's file is not listed: the archive's own tables beside its runs (``RENAMED.csv``,
``COVERAGE_*.csv``) and the folders of a save under way (``*.partial``).
"""

from __future__ import annotations

import re
from pathlib import Path

from sirl.common.atomic import write_bytes_atomic
from sirl.common.checksums import sha256
from sirl.errors import InputError

SUMS = "SHA256SUMS"
PARTIAL = ".partial"  # the ending of a folder that a save is filling (not a run yet)
_LINE = re.compile(r"([0-9a-f]{64})  (\S+/\S+)")


def read(archive: str | Path) -> dict[str, str]:
    """The manifest of ``archive``: ``RUN/FILE`` -> its sha256 (empty when there is none)."""
    path = Path(archive) / SUMS
    if not path.is_file():
        return {}
    sums = {}
    for i, line in enumerate(path.read_text().splitlines(), 1):
        m = _LINE.fullmatch(line)
        if m is None:
            raise InputError(f"{str(path)!r}: line {i}: bad value {line[:80]!r}; allowed: '<sha256>  RUN/FILE'")
        sums[m.group(2)] = m.group(1)
    return sums


def write(archive: str | Path, sums: dict[str, str]) -> None:
    """``archive/SHA256SUMS`` holding ``sums`` (sorted by path), atomically."""
    write_bytes_atomic(Path(archive) / SUMS, "".join(f"{sums[k]}  {k}\n" for k in sorted(sums)).encode())


def update(archive: str | Path, run: str, names: list[str], fresh: bool = False) -> None:
    """List the files ``names`` of ``archive/RUN/`` as they are now (other lines kept; ``fresh``: the run's other
    lines dropped, for a run folder written anew)."""
    sums = {k: v for k, v in read(archive).items() if not (fresh and k.startswith(f"{run}/"))}
    sums.update({f"{run}/{n}": sha256(Path(archive) / run / n) for n in names})
    write(archive, sums)


def rename(archive: str | Path, old: str, new: str, changed: list[str]) -> None:
    """The lines of run ``old`` as run ``new``'s, those of its files ``changed`` (rewritten) hashed again."""
    sums = {(f"{new}/{k.partition('/')[2]}" if k.startswith(f"{old}/") else k): v for k, v in read(archive).items()}
    write(archive, {**sums, **{f"{new}/{n}": sha256(Path(archive) / new / n) for n in changed}})


def run_files(archive: str | Path) -> list[str]:
    """Every file in the runs' folders of ``archive``, as ``RUN/FILE`` (a save's ``*.partial`` folders left out)."""
    archive = Path(archive)
    if not archive.is_dir():
        return []
    runs = sorted(p for p in archive.iterdir() if p.is_dir() and not p.name.endswith(PARTIAL))
    return [f.relative_to(archive).as_posix() for run in runs for f in sorted(run.rglob("*")) if not f.is_dir()]


def _where(archive: Path, rel: str) -> str:
    run, _, name = rel.partition("/")
    return f"archive {str(archive)!r}: run {run!r}: file {name!r}"


def problems(archive: str | Path) -> list[str]:
    """What in ``archive`` differs from its manifest: a line per file changed, missing or not listed."""
    archive = Path(archive)
    sums, present = read(archive), run_files(archive)
    out = []
    for rel, digest in sorted(sums.items()):
        if not (archive / rel).is_file():
            out.append(f"{_where(archive, rel)} is listed in {SUMS} but missing")
        elif sha256(archive / rel) != digest:
            out.append(f"{_where(archive, rel)} does not match its sha256 in {SUMS} (changed, truncated or damaged "
                       "since it was archived)")  # fmt: skip
    hint = "" if sums else f" (there is no {SUMS}: `python -m sirl.experiments.archive manifest DIR` lists the files)"
    out += [f"{_where(archive, rel)} is not listed in {SUMS}{hint}" for rel in present if rel not in sums]
    return out


def verify(archive: str | Path) -> None:
    """Raise :class:`InputError` naming the run and the file when ``archive`` differs from its manifest (the first
    difference, and how many there are)."""
    found = problems(archive)
    if found:
        more = f" (and {len(found) - 1} more)" if len(found) > 1 else ""
        raise InputError(f"{found[0]}{more}; restore it (git checkout) or archive the run again")


def bless(archive: str | Path) -> list[str]:
    """List the files of ``archive`` that its manifest lacks, as they are now (a run archived by code older than
    the manifest); returns them. A listed file that changed or is missing is an :class:`InputError`: this only
    adds, it never vouches for a changed file."""
    archive = Path(archive)
    sums = read(archive)
    changed = [p for p in problems(archive) if "is not listed" not in p]
    if changed:
        raise InputError(f"{changed[0]}; nothing listed (a listed file is never listed again)")
    new = [rel for rel in run_files(archive) if rel not in sums]
    write(archive, {**sums, **{rel: sha256(archive / rel) for rel in new}})
    return new
