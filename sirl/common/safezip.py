"""A stable-baselines3 ``model.zip`` read without its pickles.

SB3's ``save`` writes every attribute that is not plain JSON (the spaces, the policy class, the learning-rate
schedule, ``_last_obs``, the episode-info deques, ...) as a cloudpickle inside the zip's ``data`` JSON (a value
with a ``":serialized:"`` key), and ``load`` would unpickle each, running whatever code it names. Here every
such entry is passed to ``load`` as a *custom object* instead (SB3's ``json_to_data`` then never decodes it),
rebuilt from the run's own configuration: a model made afresh from ``run.json`` (:func:`rebuilt`), or, for a
checkpoint, the values its data files hold (:mod:`sirl.common.checkpoint`). An entry that cannot be rebuilt
(a key outside :data:`CONFIG_KEYS` and :data:`PROGRESS_KEYS`) refuses the file, naming the key. The networks
and optimisers (the zip's ``.pth`` files) are read by SB3 with ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

from sirl.errors import InputError

# what the run's configuration determines: taken from a model made afresh from run.json
CONFIG_KEYS = ("policy_class", "observation_space", "action_space", "lr_schedule", "learning_rate", "train_freq",
               "replay_buffer_class", "replay_buffer_kwargs", "policy_kwargs", "action_noise")  # fmt: skip
# the state of a run in progress: a fresh model's (a deployed run), or a checkpoint's own
PROGRESS_KEYS = ("_last_obs", "_last_episode_starts", "_last_original_obs", "ep_info_buffer", "ep_success_buffer")


def serialized_keys(path: str | Path) -> list[str]:
    """The keys of the zip's ``data`` whose values are pickles (``ValueError`` for a zip without readable data)."""
    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data"))
    except zipfile.BadZipFile as e:
        raise ValueError(f"not a zip-file: {e}") from e
    except (OSError, KeyError, UnicodeDecodeError) as e:
        raise ValueError(f"{type(e).__name__}: {e}") from e
    if not isinstance(data, dict):
        raise ValueError("its data is not a JSON object")
    return [k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v]


def describe(e: Exception) -> str:
    """``e`` in one line: torch's refusal of a ``.pth`` that holds more than weights is several."""
    text = str(e)
    for line in text.splitlines():
        if "WeightsUnpickler error:" in line:
            return f"a .pth file holds more than weights, refused: {line.split(':', 1)[1].strip()}"
    return f"{type(e).__name__}: {text.splitlines()[0] if text else ''}"


def rebuilt(template) -> dict:
    """The values of :data:`CONFIG_KEYS` and :data:`PROGRESS_KEYS` of ``template``, a model made afresh from the
    run's configuration (not trained)."""
    return {k: getattr(template, k) for k in (*CONFIG_KEYS, *PROGRESS_KEYS) if hasattr(template, k)}


def load(cls, path: str | Path, values: dict, **kwargs):
    """``cls.load(path, **kwargs)`` with every pickled entry of the zip replaced by its value in ``values``;
    :class:`InputError` naming the first entry that ``values`` lacks (nothing is unpickled)."""
    keys = serialized_keys(path)
    for k in keys:
        if k not in values:
            raise InputError(
                f"{str(path)!r}: its entry {k!r} is a pickle that the run's configuration cannot rebuild "
                "(a model.zip is read without its pickles); refused"
            )
    return cls.load(path, custom_objects={k: values[k] for k in keys}, **kwargs)
