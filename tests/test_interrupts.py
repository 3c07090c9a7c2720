"""Ctrl-C (:mod:`sirl.common.interrupts`): during a checkpoint save, the save finishes, the run exits 130 with the
one line ``sirl: interrupted``, and ``--resume`` goes on from it."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

from sirl.cli import main
from sirl.common import checkpoint
from tests.helpers import quick_run

SLOW_SAVE = """
import pathlib, signal, sys, time
import sirl.common.safestate as safestate
# Ctrl-C as at a terminal: a shell starts background jobs with SIGINT ignored, and Python keeps that (a test
# run started with `&` would otherwise send signals that the child never sees).
signal.signal(signal.SIGINT, signal.default_int_handler)
dump = safestate.dump
def slow(*a, **k):  # the checkpoint's state.json: tell the test, then take a while
    pathlib.Path(sys.argv[1]).write_text("saving")
    time.sleep(2.0)
    return dump(*a, **k)
safestate.dump = slow
from sirl.cli import main
sys.exit(main(sys.argv[2:]))
"""


def test_ctrl_c_during_a_checkpoint_save_finishes_it_and_exits_130_with_one_line(tmp_path, capsys):
    out, flag = tmp_path / "run", tmp_path / "saving"
    cmd = [sys.executable, "-c", SLOW_SAVE, str(flag), *quick_run(out, "sac", "--checkpoint-every", "10")]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not flag.exists() and proc.poll() is None:
        time.sleep(0.05)
    assert flag.exists(), proc.communicate()
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)  # impatient: a second Ctrl-C
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip() == "sirl: interrupted", err
    root = checkpoint.checkpoint_dir(out)
    assert [p.name for p in root.iterdir()] == ["step_000000010"], "the save finished; no .tmp- left"
    assert main(quick_run(out, "sac", "--checkpoint-every", "10", "--resume")) == 0
