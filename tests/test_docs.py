"""Every ```python and ```bash block of README.md and docs/ runs as written, from the repository root.

Blocks that are not meant to run (output listings, a cluster's set-up, BibTeX) are marked ```text, ```bibtex
and the like, and are not run. The blocks keep their own budgets small; the commands find ``sirl`` and
``python`` on the PATH as after ``source .venv/bin/activate``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^```(\w+)[^\n]*\n(.*?)^```", re.S | re.M)
RUNNABLE = ("python", "bash")


def blocks() -> list[tuple[str, str, str]]:
    """``(where, language, code)`` of every runnable block."""
    out = []
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        text = path.read_text()
        for m in FENCE.finditer(text):
            if m.group(1) in RUNNABLE:
                line = text[: m.start()].count("\n") + 1
                out.append((f"{path.relative_to(ROOT)}:{line}", m.group(1), m.group(2)))
    return out


BLOCKS = blocks()


def test_the_docs_have_runnable_blocks():
    assert len(BLOCKS) >= 10 and {lang for _, lang, _ in BLOCKS} == set(RUNNABLE)


@pytest.mark.parametrize(("where", "lang", "code"), BLOCKS, ids=[w for w, _, _ in BLOCKS])
def test_a_block_runs_as_written(where, lang, code):
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
           "MPLBACKEND": "Agg", "SIRL_TORCH_THREADS": "1", "OMP_NUM_THREADS": "1"}  # fmt: skip
    cmd = [sys.executable, "-c", code] if lang == "python" else ["bash", "-euo", "pipefail", "-c", code]
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, f"{where} failed:\n{done.stdout[-2000:]}\n{done.stderr[-4000:]}"


def test_the_readme_is_a_front_door():
    """At most 200 lines; the two set-up commands first, then a quick path of commands that run in seconds within its
    first 30 lines, and a Python snippet (run above, as every block)."""
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 200
    assert "make reproduce" in lines[3] and "make test" in lines[4]
    assert any(re.match(r"sirl (drive|evaluate|render) ", line) for line in lines[:30])
    assert any(where.startswith("README.md") for where, lang, _ in BLOCKS if lang == "python")
