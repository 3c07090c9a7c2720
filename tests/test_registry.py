"""The method registry (configs/methods.yaml): the one list of methods, their defaults and how they act."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from sirl import registry
from sirl.agents.kl import KL_SIGMA_PSI_DEFAULT
from sirl.agents.sirl import SIGMA_PSI_DEFAULT

PACKAGE = Path(registry.__file__).parent


def test_the_registry_lists_the_methods_in_the_papers_order():
    assert registry.names() == ("sirl", "sparse-expert", "sac", "residual", "kl", "dense-expert")
    assert registry.learners() == ("sirl", "sac", "residual", "kl")
    assert registry.experts() == ("sparse-expert", "dense-expert")
    assert (registry.role("ours"), registry.role("prior"), registry.role("reference")) == (
        "sirl", "sparse-expert", "dense-expert")  # fmt: skip
    assert registry.labels()["kl"] == "KL-regularised SAC"
    with pytest.raises(ValueError, match=r"method: bad value 'ppo'; allowed: \['sirl'"):
        registry.get("ppo")


def test_defaults_come_from_one_place():
    sirl, kl, sac = registry.get("sirl"), registry.get("kl"), registry.get("sac")
    assert sirl.resolve()[0] == SIGMA_PSI_DEFAULT == 0.01 and kl.resolve()[0] == KL_SIGMA_PSI_DEFAULT == 0.1
    assert sac.resolve()[0] is None and sirl.resolve(0.05)[0] == 0.05
    hyper = sirl.resolve(hyper={"batch_size": 8})[1]
    assert hyper["batch_size"] == 8 and hyper["n_agents"] == 3 and hyper["learning_rate"] == 1e-3
    with pytest.raises(ValueError, match=r"sigma_psi.*sac"):
        sac.resolve(0.1)
    with pytest.raises(ValueError, match=r"hyper.*dense-expert"):
        registry.get("dense-expert").resolve(hyper={"gamma": 0.9})


def test_how_each_method_acts():
    acts = {m: registry.get(m).acts for m in registry.names()}
    assert acts == {"sirl": "composite", "sparse-expert": "expert", "sac": "policy", "residual": "prior+residual",
                    "kl": "policy", "dense-expert": "expert"}  # fmt: skip
    assert [m for m in registry.names() if registry.get(m).uses_prior_to_act] == ["sirl", "residual"]


def test_no_other_list_of_method_names_in_the_package():
    """A method's name in quotes appears in no module of the package: each asks the registry ("sirl" is also the
    package's name and "kl" the KL divergence's log key, so they are left out)."""
    names = [n for n in registry.names() if n not in ("sirl", "kl")]
    found = []
    for path in PACKAGE.rglob("*.py"):
        text = path.read_text()
        found += [f"{path.relative_to(PACKAGE)}: {n}" for n in names if re.search(rf"[\"']{re.escape(n)}[\"']", text)]
    assert not found, found
