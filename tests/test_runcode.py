"""The run code's version (:mod:`sirl.common.runcode`): a decision at every change, and the names it keeps."""

from pathlib import Path

import pytest

from sirl.common import runcode
from sirl.evaluation import EpisodeSpec, expert_episode
from sirl.runner import spec

REPO = Path(__file__).resolve().parent.parent


def test_a_change_to_the_run_code_is_a_decision():
    now = runcode.files_hash(runcode.RUN_CODE)
    assert now == runcode.RUN_CODE_HASH, (
        f"the run code changed (its files' hash is {now}; RUN_CODE_VERSION {runcode.RUN_CODE_VERSION!r} was confirmed "
        f"at {runcode.RUN_CODE_HASH}). In sirl/common/runcode.py: if the change can alter what any run computes, bump "
        f"RUN_CODE_VERSION (every run is computed afresh) and the fingerprints below; if it cannot, set "
        f"RUN_CODE_HASH = {now!r} alone (the cache and the archive stay valid)"
    )


def test_keys_follow_the_version_not_the_files(monkeypatch):
    s = spec("sparse-expert", "route00", 0, eval_episodes=2)
    before = s.name()
    monkeypatch.setitem(runcode._FILES, runcode.RUN_CODE, "0" * 12)  # the files changed, the version did not
    assert s.name() == before
    monkeypatch.setitem(runcode._VERSIONS, runcode.RUN_CODE, "another")  # the version was bumped
    assert s.name() != before and s.name().startswith("sparse-expert_route00_s0_")
    runcode.use_version(runcode.RUN_CODE_VERSION)  # a grid's worker, told the grid's version
    assert s.name() == before


def test_the_archived_runs_keep_their_names():
    # The key is the run configuration's (sirl.config): the study's runs are found in data/quick/runs/ under the
    # names the archive was given once, when the key stopped hashing the spec's Python layout (RENAMED.csv says
    # which name each run had before). A rename would orphan every archived run.
    import csv

    from sirl.experiments import study

    s = study("ablation_route00", "quick", runs_dir=str(REPO / "runs"), data_dir=str(REPO / "data"),
              figures_dir=str(REPO / "figures"))  # fmt: skip
    paper_s0 = [r for r in s.specs if dict(r.tags).get("variant") == "paper" and r.seed == 0]
    assert [r.name() for r in paper_s0] == ["sirl_route00_s0_sp0.01_239bf729d290"]
    assert (REPO / "data" / "quick" / "runs" / paper_s0[0].name() / "result.json.gz").is_file()
    with (REPO / "data" / "quick" / "runs" / "RENAMED.csv").open() as f:
        renamed = {r["old"]: r["new"] for r in csv.DictReader(f)}
    assert renamed["sirl_route00_s0_sp0.01_28c0968d99b8"] == paper_s0[0].name()


# The golden episodes: what the run code computes at this RUN_CODE_VERSION, on a few same-seed episodes. A change to
# the run code that alters one of them without a bump fails here (a refactor that alters none needs no bump). The
# experts' episodes are the same on every CPU seen (AMD EPYC, Intel Xeon); a learner's are the same on one CPU only,
# so the learners' golden run is compared on the CPU model it was recorded on.
OPTIONS = {"flagged_interval_m": 1.0, "requery_on_light_change": True, "stop_line_hold": True}
EPISODES = {  # name: (driver, route, episode seed, env config, the sparse expert's options)
    "sparse-expert": ("sparse-expert", "route00", 10_003, {"time_limit_s": 60}, {}),
    "dense-expert": ("dense-expert", "route00", 10_003, {"time_limit_s": 60}, {}),
    "sparse-expert, three options": ("sparse-expert", "route03", 10_412, {"time_limit_s": 60}, OPTIONS),
}
FINGERPRINTS = {  # RUN_CODE_VERSION: name: (steps, TR, distance [m], steps by what limited the speed)
    "8660cd65a9e2": {
        "sparse-expert": (600, -0.71, 259.163487, {"vehicle": 379, "cruise": 149, "caution": 54, "pedestrian": 18}),
        "dense-expert": (600, 0.0, 259.791434, {"vehicle": 392, "cruise": 126, "caution": 42, "pedestrian": 40}),
        "sparse-expert, three options": (
            600,
            -1.8,
            228.366921,
            {"cruise": 154, "obstacle": 107, "light": 17, "curve": 68, "caution": 25, "pedestrian": 41, "vehicle": 188},
        ),
    }
}
LEARNERS = {  # RUN_CODE_VERSION: CPU (model, vector ISA): method: (policy weights' hash, training episodes' hash)
    "8660cd65a9e2": {
        "AMD EPYC, avx2": {
            "sirl": ("024f5e2b346e", "c92a8bc8b42c"),
            "residual": ("16896a0a6354", "a0ab38a3d4cb"),
            "kl": ("a6b171853ea8", "cd3a5300857d"),
        },
    }
}


def _cpu() -> str:
    """The CPU model and the vector instructions that decide a learner's last bits (torch picks its kernels by them)."""
    from pathlib import Path

    from sirl.common.precision import cpu_model

    try:
        flags = next(ln for ln in Path("/proc/cpuinfo").read_text().splitlines() if ln.startswith("flags")).split()
    except (OSError, StopIteration):
        flags = []
    isa = [f for f in ("avx2", "avx512f", "avx512_bf16", "amx_tile") if f in flags]
    return f"{cpu_model()}, {'+'.join(isa) or 'no avx2'}"


def _bump_hint(what: str, got) -> str:
    return (f"{what} changed at RUN_CODE_VERSION {runcode.RUN_CODE_VERSION!r}: {got}. If the change that did it is "
            "meant, bump RUN_CODE_VERSION in sirl/common/runcode.py and record the new golden values here")  # fmt: skip


@pytest.mark.parametrize("name", list(EPISODES))
def test_the_golden_expert_episodes_are_the_versions(name):
    assert runcode.RUN_CODE_VERSION in FINGERPRINTS, "bumped RUN_CODE_VERSION: record its golden episodes"
    driver, route, seed, config, options = EPISODES[name]
    out = expert_episode(EpisodeSpec(driver, route, seed, config, options))
    got = (out["steps"], round(out["total_reward"], 6), round(out["distance_m"], 6), out["speed_limited_by"])
    assert got == FINGERPRINTS[runcode.RUN_CODE_VERSION][name], _bump_hint(f"the {name}'s golden episode", got)


@pytest.mark.parametrize("method", ["sirl", "residual", "kl"])
def test_the_golden_learner_runs_are_the_versions(method, tmp_path):
    import hashlib
    import json

    from sirl.common.spec import train_spec
    from sirl.training import train

    recorded = LEARNERS.get(runcode.RUN_CODE_VERSION, {}).get(_cpu())
    if recorded is None:
        pytest.skip(f"no golden learner runs recorded on {_cpu()!r} at {runcode.RUN_CODE_VERSION!r}")
    env = {"time_limit_s": 6.0}
    if method == "sirl":  # the prior's and the shaping's options on, so that their code is in the golden run
        env |= {**OPTIONS, "training_reward": "infraction", "lane_reward": 0.1, "pose_features": True}
    spec = train_spec(method, "route03", 0, 130, traffic="light", env_config=env,
                      hyper={"learning_starts": 50, "net_arch": [32, 32]})  # fmt: skip
    model, rows = train(spec, tmp_path / method)
    weights = hashlib.sha1(b"".join(v.numpy().tobytes() for v in model.policy.state_dict().values())).hexdigest()
    episodes = hashlib.sha1(json.dumps(rows, sort_keys=True, default=str).encode()).hexdigest()
    got = (weights[:12], episodes[:12])
    assert got == recorded[method], _bump_hint(f"{method}'s golden training run on {_cpu()!r}", got)
