"""``python -m sirl.experiments.execute NAME OUT [-p KEY VALUE]...``: run ``notebooks/NAME.py`` with papermill.

The one way the project executes a notebook (the Makefile's notebook targets, ``make tables`` and the test suite):
jupytext turns the ``.py`` into a notebook, papermill runs it with the parameters, and the executed copy is
renamed into ``OUT`` only once complete, so an interrupted run leaves no half-executed notebook under its name.

The kernel talks to papermill over IPC (Unix sockets in Jupyter's runtime folder) instead of TCP on localhost:
no port is opened, and ipykernel has no reason for its "running over TCP without encryption" warning.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import yaml
from jupyter_client.manager import AsyncKernelManager


class IPCKernelManager(AsyncKernelManager):
    """A kernel manager whose kernels listen on IPC sockets, not TCP ports."""

    transport = "ipc"


def execute(name: str | Path, out: str | Path, parameters: dict | None = None, cwd: str | Path | None = None) -> Path:
    """Runs notebook ``name`` (``notebooks/NAME.py`` of the repository root, or a path to a ``.py`` notebook) with
    ``parameters`` into ``out`` (an ``.ipynb``), in the working directory ``cwd`` (default: the repository root,
    :func:`sirl.experiments.repo_root`). Returns ``out``.

    Raises ``FileNotFoundError`` naming the notebook when it does not exist; a failing cell raises papermill's
    ``PapermillExecutionError`` and leaves ``out`` as it was.
    """
    import jupytext
    import papermill as pm

    from sirl.experiments import repo_root

    notebooks = repo_root() / "notebooks"
    src = Path(name) if str(name).endswith(".py") else notebooks / f"{name}.py"
    if not src.is_file():
        allowed = sorted(p.stem for p in notebooks.glob("*.py"))
        raise FileNotFoundError(f"notebook {str(name)!r}: no such file {str(src)!r}; allowed: {allowed}")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    pid = os.getpid()
    staged, running = out.with_name(f".{out.stem}.{pid}.in.ipynb"), out.with_name(f".{out.stem}.{pid}.tmp.ipynb")
    try:
        jupytext.write(jupytext.read(src), staged)
        pm.execute_notebook(staged, running, parameters=parameters or {}, kernel_name="python3", progress_bar=False,
                            cwd=str(cwd or repo_root()), kernel_manager_class=IPCKernelManager)  # fmt: skip
        os.replace(running, out)
    finally:
        staged.unlink(missing_ok=True)
        running.unlink(missing_ok=True)
    return out


def parse_value(text: str):
    """A ``-p`` value as papermill's command line reads it: YAML (``1``, ``0.5``, ``False``, ``null``, ``[a, b]``;
    ``None`` too is None), else the string itself."""
    if text == "None":
        return None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sirl.experiments.execute", description=__doc__.split("\n")[0])
    ap.add_argument("notebook", help="a notebook's name (notebooks/NAME.py) or a path to a .py notebook")
    ap.add_argument("out", help="the executed notebook (.ipynb), written once complete")
    ap.add_argument("-p", "--parameter", nargs=2, action="append", default=[], metavar=("KEY", "VALUE"),
                    help="a notebook parameter; VALUE read as YAML (repeatable)")  # fmt: skip
    ap.add_argument("-r", "--raw", nargs=2, action="append", default=[], metavar=("KEY", "VALUE"),
                    help="a notebook parameter kept as a string (repeatable)")  # fmt: skip
    args = ap.parse_args(argv)
    parameters = {k: parse_value(v) for k, v in args.parameter} | dict(args.raw)
    try:
        execute(args.notebook, args.out, parameters)
    except FileNotFoundError as e:
        print(f"python -m sirl.experiments.execute: error: {e}", file=sys.stderr)
        return 2
    except Exception as e:  # a failing cell: papermill's message names the cell and the error
        print(f"python -m sirl.experiments.execute: {args.notebook} failed: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
