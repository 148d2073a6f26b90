"""One model folder format for every trained model: ``model.safetensors`` (the weights) beside
``config.json`` (everything needed to rebuild the model: its config, a normaliser, metadata).

``save_model_folder`` writes both atomically; ``read_model_folder`` reads them back and turns
every way a folder can be broken (missing file, unreadable JSON, JSON that is not an object,
corrupt safetensors) into one ``ModelError`` naming the file. The contrastive model
(``ContrastiveModel.save/load``) and the diffusion model (``diffusion.model.save_model/
load_model``, with its normaliser) both use it.
"""
from __future__ import annotations

import json
import os

from .errors import ModelError
from .io_utils import atomic_write_text, load_safetensors, save_safetensors

WEIGHTS_FILE = "model.safetensors"
CONFIG_FILE = "config.json"


def save_model_folder(folder, state_dict: dict, config: dict) -> None:
    """Write ``folder/model.safetensors`` (``state_dict``: name -> tensor) and
    ``folder/config.json`` (``config``: JSON-able dict), each atomically."""
    folder = os.fspath(folder)
    os.makedirs(folder, exist_ok=True)
    save_safetensors(os.path.join(folder, WEIGHTS_FILE), state_dict)
    atomic_write_text(os.path.join(folder, CONFIG_FILE), json.dumps(config, indent=1))


def read_model_folder(folder, what: str = "model") -> tuple[dict, dict]:
    """(tensors, config) of a folder written by ``save_model_folder``; ``what`` names the model
    in error messages ("contrastive model", ...)."""
    folder = os.fspath(folder)
    wpath, cpath = os.path.join(folder, WEIGHTS_FILE), os.path.join(folder, CONFIG_FILE)
    for p in (cpath, wpath):
        if not os.path.isfile(p):
            raise ModelError(f"{p}: expected a saved {what} file, found nothing")
    try:
        config = json.loads(open(cpath, encoding="utf-8").read())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ModelError(f"{cpath}: expected the {what}'s config as JSON, found unreadable "
                         f"data ({e})") from None
    if not isinstance(config, dict):
        raise ModelError(f"{cpath}: expected a JSON object, found {type(config).__name__}")
    return load_safetensors(wpath), config
