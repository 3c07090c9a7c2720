"""The run code's version (:mod:`sirl.runcode`): a decision at every change, and the names it keeps."""

from pathlib import Path

import pytest

from sirl import runcode
from sirl.evaluation import EpisodeSpec, run_episode
from sirl.runner import spec

REPO = Path(__file__).resolve().parent.parent


def test_a_change_to_the_run_code_is_a_decision():
    now = runcode.files_hash(runcode.RUN_CODE)
    assert now == runcode.RUN_CODE_HASH, (
        f"the run code changed (its files' hash is {now}; RUN_CODE_VERSION {runcode.RUN_CODE_VERSION!r} was confirmed "
        f"at {runcode.RUN_CODE_HASH}). In sirl/runcode.py: if the change can alter what any run computes, bump "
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
    # The version was frozen at the files' hash of the code that computed data/quick/runs/: the study's runs
    # are still found there (a rename would orphan every archived run).
    from sirl.experiments import study

    s = study("ablation_route00", "quick", runs_dir=str(REPO / "runs"), data_dir=str(REPO / "data"),
              figures_dir=str(REPO / "figures"))  # fmt: skip
    paper_s0 = [r for r in s.specs if dict(r.tags).get("variant") == "paper" and r.seed == 0]
    assert [r.name() for r in paper_s0] == ["sirl_route00_s0_sp0.01_28c0968d99b8"]
    assert (REPO / "data" / "quick" / "runs" / paper_s0[0].name() / "result.json.gz").is_file()


# What the experts drive at this RUN_CODE_VERSION: a change to the env or the experts that alters an episode
# without a bump fails here (the experts' episodes are the same on every CPU seen, AMD EPYC and Intel Xeon).
FINGERPRINTS = {
    "8660cd65a9e2": {
        "sparse-expert": (600, -0.71, 259.163487, {"vehicle": 379, "cruise": 149, "caution": 54, "pedestrian": 18}),
        "dense-expert": (600, 0.0, 259.791434, {"vehicle": 392, "cruise": 126, "caution": 42, "pedestrian": 40}),
    }
}


@pytest.mark.parametrize("driver", ["sparse-expert", "dense-expert"])
def test_the_experts_drive_the_versions_episode(driver):
    assert runcode.RUN_CODE_VERSION in FINGERPRINTS, "bumped RUN_CODE_VERSION: record its experts' fingerprints"
    out = run_episode(EpisodeSpec(driver, "route00", 10_003, {"time_limit_s": 60}))
    got = (out["steps"], round(out["total_reward"], 6), round(out["distance_m"], 6), out["speed_limited_by"])
    assert got == FINGERPRINTS[runcode.RUN_CODE_VERSION][driver], (
        f"{driver} drove another episode at RUN_CODE_VERSION {runcode.RUN_CODE_VERSION!r}: {got}. If the change "
        "that did it is meant, bump RUN_CODE_VERSION in sirl/runcode.py and record the new fingerprint here"
    )
