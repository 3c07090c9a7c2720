"""One writer per run directory (:mod:`sirl.common.runlock`): a second ``sirl train`` into a directory another
process is writing is refused naming the directory and the holder's pid; the lock of a killed process is taken over."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from sirl.cli import main
from tests.helpers import one_line, quick_run


def _sirl(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "sirl", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip


def test_a_second_writer_is_refused_naming_the_directory_and_the_holders_pid(tmp_path, capsys):
    out = tmp_path / "D"
    first = _sirl(*quick_run(out, "sac", "--steps", "5000"))  # long enough to be running still
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not (out / "run.json").exists():
            time.sleep(0.1)
        assert first.poll() is None, first.communicate()
        assert main(quick_run(out, "sac", "--seed", "0", "--steps", "10")) == 2
        err = one_line(capsys)
        assert str(out) in err and f"pid {first.pid}" in err and "--out" in err, err
        assert json.loads((out / "run.json").read_text())["seed"] == 1, "the first run's run.json stays"
    finally:
        first.kill()
        first.communicate()


def test_a_stale_lock_of_a_killed_process_is_taken_over(tmp_path, capsys):
    out = tmp_path / "D"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom sirl.common.runlock import hold\n"
         "with hold(sys.argv[1]):\n    print('held', flush=True)\n    time.sleep(600)", str(out)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert holder.stdout.readline().strip() == "held"
    assert main(quick_run(out, "sac", "--steps", "10")) == 2, "held: refused"
    assert f"pid {holder.pid}" in one_line(capsys)
    holder.send_signal(signal.SIGKILL)
    holder.wait()
    assert main(quick_run(out, "sac", "--steps", "10")) == 0
    err = capsys.readouterr().err
    assert f"stale lock of pid {holder.pid}" in err, err
    assert (out / "model.zip").exists()


def test_pid_in_lock_file_while_held(tmp_path):
    from sirl.common.runlock import LOCK_NAME, RunDirBusy, hold

    with hold(tmp_path / "r") as lock:
        assert lock.name == LOCK_NAME and lock.read_text().strip() == str(os.getpid())
        with pytest.raises(RunDirBusy, match=str(os.getpid())), hold(tmp_path / "r"):
            pass
    assert (tmp_path / "r" / LOCK_NAME).read_text() == "", "released: nothing stale"
