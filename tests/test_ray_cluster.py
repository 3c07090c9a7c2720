"""The Ray backend on a real multi-process cluster on this machine (issue #15).

A head node and one worker node (``ray start``, every node bound to 127.0.0.1, one CPU each), a small grid
run through ``RAY_ADDRESS`` in a driver process, the worker node's raylet killed with SIGKILL while it runs a
task. The grid must finish (Ray retries the task on the head node; should a task fail anyway, the runner names
it and a rerun computes only what is missing) with the same tables as the local backend, every run's
``result.json`` there, and no run trained to the end twice (each run's TensorBoard folder counts the trainings
that started from scratch; a run resumed from its checkpoint goes on in the same folder).

``pytest -m slow -s tests/test_ray_cluster.py``; the measured outcome is in RELIABILITY.md.
"""

from __future__ import annotations

import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
RAY = Path(sys.executable).parent / "ray"

GRID = """
import json, sys
from sirl.runner import GridError, run_grid, spec
ENV = {"time_limit_s": 8.0}
def grid():
    out = []
    for method in ("sac", "sirl"):
        for seed in (0, 1):
            hyper = {"learning_starts": 50, "net_arch": (32, 32), **({"n_agents": 2} if method == "sirl" else {})}
            out.append(spec(method, "route03", seed, 600, env_config=ENV, hyper=hyper, eval_episodes=1,
                            traffic="light"))
    return out
if __name__ == "__main__":
    backend, root, report = sys.argv[1:4]
    try:
        results = run_grid(grid(), root, backend=backend, workers=2, progress=False, checkpoint_every=100)
        json.dump({"ok": True, "wall_s": [r["wall_s"] for r in results]}, open(report, "w"))
    except GridError as e:
        json.dump({"ok": False, "error": str(e)}, open(report, "w"))
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _raylets() -> dict[int, list[str]]:
    import psutil

    found = {}
    for p in psutil.process_iter(["pid", "cmdline"]):
        cmd = p.info["cmdline"] or []
        if cmd and cmd[0].endswith("/raylet"):
            found[p.info["pid"]] = cmd
    return found


def _running_tasks(raylet_pid: int) -> list[int]:
    """Worker processes of the raylet executing the runner's task (Ray sets their title to ``ray::_worker``)."""
    import psutil

    try:
        kids = psutil.Process(raylet_pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []
    out = []
    for k in kids:
        try:
            if " ".join(k.cmdline()).startswith("ray::_worker"):
                out.append(k.pid)
        except psutil.NoSuchProcess:
            pass
    return out


def _run_dirs(pids: list[int]) -> set[str]:
    """The run directories whose lock files these processes hold open."""
    import psutil

    out = set()
    for pid in pids:
        try:
            for f in psutil.Process(pid).open_files():
                if f.path.endswith("/.lock"):
                    out.add(Path(f.path).parent.name)
        except psutil.NoSuchProcess:
            pass
    return out


# ``ray start`` turns --node-ip-address=127.0.0.1 into the machine's routable address
# (services.resolve_ip_for_localhost); kept as given, every node is bound to the loopback address
RAY_CLI = (
    "import sys, ray._private.services as s; s.resolve_ip_for_localhost = lambda host: host; "
    "from ray.scripts.scripts import main; sys.argv[0] = 'ray'; main()"
)


def _alive(pid: int) -> bool:
    import psutil

    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _listening() -> list[str]:
    """The addresses Ray's processes listen on (TCP)."""
    import psutil

    ray_pids = {p.pid for p in psutil.process_iter(["cmdline"]) if "ray" in " ".join(p.info["cmdline"] or [])}
    found = set()
    for c in psutil.net_connections(kind="tcp"):
        if c.status == psutil.CONN_LISTEN and c.pid in ray_pids:
            found.add(c.laddr.ip)
    return sorted(found)


def _ray(env: dict, *args: str) -> None:
    subprocess.run([sys.executable, "-c", RAY_CLI, *args], env=env, check=True, timeout=180, capture_output=True)


def _tables(root: Path):
    sys.path.insert(0, str(ROOT))
    from sirl.runner import eval_episodes, training_episodes

    ns: dict = {}
    exec(GRID.split("if __name__")[0], ns)
    specs = ns["grid"]()
    ev = eval_episodes(specs, root).drop(columns=["run"])
    tr = training_episodes(specs, root).drop(columns=["run"])
    return specs, ev, tr


def _trainings_from_scratch(run_dir: Path) -> int:
    return len([p for p in (run_dir / "tb").glob("*") if p.is_dir()]) if (run_dir / "tb").exists() else 0


@pytest.mark.slow
def test_a_worker_node_killed_mid_grid_loses_no_run_and_computes_none_twice(tmp_path):
    pytest.importorskip("ray")
    port = _free_port()
    address = f"127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
           "RAY_USAGE_STATS_ENABLED": "0", "SIRL_TORCH_THREADS": "1"}  # fmt: skip
    env.pop("RAY_ADDRESS", None)
    env["RAY_AUTH_TOKEN"] = secrets.token_hex(32)  # Ray's token authentication: a token of this cluster only
    script = tmp_path / "grid.py"
    script.write_text(GRID)
    t0 = time.time()
    report: dict = {}
    driver = None
    try:
        before = set(_raylets())
        _ray(env, "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}", "--num-cpus=1",
             "--include-dashboard=false", "--disable-usage-stats", "--object-store-memory=100000000")  # fmt: skip
        head = set(_raylets()) - before
        _ray(env, "start", f"--address={address}", "--node-ip-address=127.0.0.1", "--num-cpus=1",
             "--disable-usage-stats", "--object-store-memory=100000000")  # fmt: skip
        (worker,) = set(_raylets()) - before - head
        report["cluster_start_s"] = round(time.time() - t0, 1)
        report["listening"] = _listening()
        root = tmp_path / "runs"  # one folder both nodes see
        # the driver resolves RAY_ADDRESS's 127.0.0.1 to the routable address too, unless told it is alone
        driver_env = {**env, "RAY_ADDRESS": address, "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
        cmd = [sys.executable, str(script), "ray", str(root), str(tmp_path / "ray1.json")]
        driver = subprocess.Popen(cmd, env=driver_env, cwd=tmp_path)
        # kill the worker node while it runs a task and some run of the grid is finished
        deadline = time.time() + 240
        killed_at = None
        while time.time() < deadline and driver.poll() is None:
            _running_tasks_snapshot = _running_tasks(worker)
            busy = _run_dirs(_running_tasks_snapshot)
            mid = [
                b
                for b in busy
                if list((root / b / "checkpoints").glob("step_*")) and not (root / b / "model.zip").exists()
            ]
            if mid:  # a run of the worker node with a checkpoint, still training
                os.kill(worker, signal.SIGKILL)
                killed_at = time.time()
                report["killed_run"] = sorted(mid)
                break
            time.sleep(0.2)
        assert killed_at is not None, "the worker node never ran a task"
        report["killed_after_s"] = round(killed_at - t0, 1)
        orphans = busy_pids = _running_tasks_snapshot
        while orphans and time.time() < killed_at + 60:  # the node's task processes notice and exit
            orphans = [p for p in busy_pids if _alive(p)]
            time.sleep(0.1)
        report["task_process_gone_after_s"] = round(time.time() - killed_at, 1)
        report["killed_run_finished_before_its_process_died"] = all(
            (root / b / "result.json").exists() for b in report["killed_run"]
        )
        report["done_at_kill"] = len(list(root.glob("*/result.json")))
        report["ckpts_at_kill"] = sorted(p.parent.parent.name for p in root.glob("*/checkpoints/step_*"))
        driver.wait(timeout=420)
        first = json.loads((tmp_path / "ray1.json").read_text())
        report["first_grid"] = first
        report["grid_s"] = round(time.time() - killed_at, 1)
        if not first["ok"]:  # a failed task is named: the rerun computes only what is missing
            done = {p.parent.name for p in root.glob("*/result.json")}
            report["done_before_rerun"] = len(done)
            subprocess.run([*cmd[:-1], str(tmp_path / "ray2.json")], env=driver_env, cwd=tmp_path, timeout=420,
                           check=True)  # fmt: skip
            report["second_grid"] = json.loads((tmp_path / "ray2.json").read_text())
            assert report["second_grid"]["ok"]
    finally:
        if driver is not None and driver.poll() is None:
            driver.kill()
        subprocess.run([str(RAY), "stop", "--force"], env=env, timeout=120, capture_output=True)
        print("ray cluster:", json.dumps(report))
    specs, ev_r, tr_r = _tables(root)
    stamps = {s.name(): (root / s.name() / "result.json").stat().st_mtime_ns for s in specs}
    assert len(stamps) == len(specs), "a run was lost"
    scratch = {s.name(): _trainings_from_scratch(root / s.name()) for s in specs}
    report["trainings_from_scratch"] = scratch
    print("ray cluster:", json.dumps(report))
    assert all(n == 1 for n in scratch.values()), f"a run was trained from scratch twice: {scratch}"
    assert set(report["listening"]) <= {"127.0.0.1", "::ffff:127.0.0.1", "::1"}, report["listening"]  # loopback only
    # the same tables as the local backend
    subprocess.run([sys.executable, str(script), "local", str(tmp_path / "local"), str(tmp_path / "local.json")],
                   env=env, cwd=tmp_path, timeout=420, check=True)  # fmt: skip
    _, ev_l, tr_l = _tables(tmp_path / "local")
    assert len(ev_l) == len(specs) and len(tr_l) > len(specs)
    pd.testing.assert_frame_equal(ev_l, ev_r)
    pd.testing.assert_frame_equal(tr_l, tr_r)
    assert {s.name(): (root / s.name() / "result.json").stat().st_mtime_ns for s in specs} == stamps
