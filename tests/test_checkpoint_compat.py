"""A checkpoint pickled by earlier code of the same run code version resumes under this code.

``sirl.common.checkpoint.save`` pickles the whole training env (the town, the prior wrapper, the sparse expert). If a
class of the package gains an attribute in ``__init__`` without a class default, an env pickled before lacks it
and the resumed run fails (or silently differs) when the attribute is read. The fixture
``tests/fixtures/checkpoint_env.pkl.gz`` is such an env, pickled mid-episode; it is remade only when
``RUN_CODE_VERSION`` is bumped (old checkpoints are then never resumed: their run keys are gone).
"""

from __future__ import annotations

import gzip

import cloudpickle
import numpy as np
import pytest

from sirl.common import runcode
from sirl.envs.town_env import TownEnv
from sirl.training import make_env
from tests.fixtures import make_checkpoint_env as fixture

REMAKE = "remake it with `.venv/bin/python tests/fixtures/make_checkpoint_env.py`"


def _ours(x) -> bool:
    return type(x).__module__.split(".")[0] == "sirl" and hasattr(x, "__dict__")


def package_objects(root, limit: int = 6) -> dict[str, object]:
    """The package's objects reachable from ``root`` through attributes, lists, tuples and dicts (``limit`` levels
    of them), by path; the gymnasium wrappers around the town count as the package's."""
    found, seen = {}, set()

    def walk(x, path, depth):
        if id(x) in seen or depth > limit:
            return
        seen.add(id(x))
        if _ours(x) or (path.count(".env") == path.count(".") and hasattr(x, "__dict__")):  # the wrapper chain
            found[path] = x
            for k, v in vars(x).items():
                walk(v, f"{path}.{k}", depth + 1)
        elif isinstance(x, list | tuple):
            for i, v in enumerate(x[:3]):
                walk(v, f"{path}[{i}]", depth + 1)
        elif isinstance(x, dict):
            for k, v in list(x.items())[:20]:
                walk(v, f"{path}[{k!r}]", depth + 1)

    walk(root, "env", 0)
    return found


def missing_attributes(old_root, new_root) -> dict[str, list[str]]:
    """Per path, the instance attributes an object of this code has and the pickled one lacks, class defaults
    aside: what a resumed run would miss."""
    old, new = package_objects(old_root), package_objects(new_root)
    out = {}
    for path, obj in new.items():
        if path not in old:
            continue
        gone = [k for k in vars(obj) if k not in vars(old[path]) and not hasattr(type(obj), k)]
        if gone:
            out[f"{path} ({type(obj).__name__})"] = sorted(gone)
    return out


@pytest.fixture(scope="module")
def pickled():
    blob = cloudpickle.loads(gzip.decompress(fixture.PATH.read_bytes()))
    assert blob["run_code_version"] == runcode.RUN_CODE_VERSION, (
        f"the fixture was made at run code version {blob['run_code_version']}, this is "
        f"{runcode.RUN_CODE_VERSION}: {REMAKE}")  # fmt: skip
    return blob


def test_a_pickled_env_has_every_attribute_of_this_codes(pickled):
    fresh = fixture.drive(make_env(**pickled["args"]), pickled["steps"])
    objects = package_objects(fresh)
    assert any(isinstance(o, TownEnv) for o in objects.values()) and len(objects) > 5, sorted(objects)
    missing = missing_attributes(pickled["env"], fresh)
    assert not missing, (
        f"attributes a checkpoint pickled before lacks: {missing}. Give each a class default (read with a "
        f"fallback), or bump RUN_CODE_VERSION and {REMAKE}")  # fmt: skip


def test_a_pickled_env_drives_on_as_a_fresh_one_does(pickled):
    """Same seed, same steps: the pickled env and one made now step on to the same observations, rewards and
    priors (the env's and the sparse expert's random streams were pickled with them)."""
    old = pickled["env"]
    new = fixture.drive(make_env(**pickled["args"]), pickled["steps"])
    for k in range(40):
        a = np.array([0.05 * np.sin(k / 5), 0.3], dtype=np.float32)
        o1, r1, _, _, i1 = old.step(a)
        o2, r2, _, _, i2 = new.step(a)
        # equal on one machine; the fixture may come from another CPU, whose last bits may differ
        np.testing.assert_allclose(o1, o2, rtol=0, atol=1e-6)
        assert r1 == pytest.approx(r2, abs=1e-9)
        np.testing.assert_allclose(i1["prior"]["mean"], i2["prior"]["mean"], rtol=0, atol=1e-6)


def test_the_check_names_an_attribute_added_without_a_default(pickled, monkeypatch):
    init = TownEnv.__init__

    def with_new_attribute(self, *args, **kwargs):
        init(self, *args, **kwargs)
        self.new_counter = 0

    monkeypatch.setattr(TownEnv, "__init__", with_new_attribute)
    fresh = fixture.drive(make_env(**pickled["args"]), 1)
    missing = missing_attributes(pickled["env"], fresh)
    assert any("TownEnv" in k and v == ["new_counter"] for k, v in missing.items()), missing
    monkeypatch.setattr(TownEnv, "new_counter", 0, raising=False)  # a class default: nothing missing
    assert not missing_attributes(pickled["env"], fresh)
