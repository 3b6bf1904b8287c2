"""Published models by name: ``models/index.toml`` lists each model (its file in ``models/``, the
scenario it was trained for, the command and frames that trained it, its figures on unseen
seeds), and the ``model`` policy plays one by name: ``model:arena``, ``model:clearer?sample``.

The folder is the checkout's ``models/`` (``HPSP_MODELS`` names another: an installed package
does not carry the weights).
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any

from hpsp.agents.mdsl.policy import MemoryPolicy
from hpsp.agents.mdsl.policy import make_policy as checkpoint_policy


def models_dir() -> Path:
    return Path(os.environ.get("HPSP_MODELS") or Path(__file__).resolve().parents[2] / "models")


def published() -> dict[str, dict[str, Any]]:
    """The index, by model name ({} where there is none)."""
    index = models_dir() / "index.toml"
    return tomllib.loads(index.read_text()) if index.is_file() else {}


def model_path(name: str) -> Path:
    """The file of the published model ``name``.

    Raises:
        ValueError: no such model; the message lists the names there are.
    """
    entry = published().get(name)
    if entry is None:
        raise ValueError(f"no published model '{name}' in {models_dir() / 'index.toml'}; "
                         f"published: {sorted(published())}")  # fmt: skip
    return models_dir() / entry["file"]


def make_policy(argument: str | None, context: Any) -> MemoryPolicy:
    """The ``model`` entry of ``hpsp.policies``: ``model:NAME`` or ``model:NAME?MODE``, the
    published model ``NAME`` played as ``ckpt:`` plays its file."""
    if not argument:
        raise ValueError(f"policy 'model' needs a name: model:NAME, one of {sorted(published())}")
    name, sep, mode = argument.partition("?")
    return checkpoint_policy(f"{model_path(name)}{sep}{mode}", context)
