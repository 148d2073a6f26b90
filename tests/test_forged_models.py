"""Edited or forged model folders (the manifest's checksum is no protection: anyone can recompute
it): config.json contents are validated, and the model is sized on the meta device against its
weights before anything is allocated, so each edit gives one ModelError line naming the file."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

from mrdlib.contrastive.model import ContrastiveConfig, ContrastiveModel
from mrdlib.diffusion.model import DiffusionConfig, DiffusionModel, load_model, save_model
from mrdlib.errors import ModelError
from mrdlib.motion import MotionNormalizer


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    root = tmp_path_factory.mktemp("models")
    ContrastiveModel(ContrastiveConfig.tiny()).save(root / "c")
    norm = MotionNormalizer()
    norm.min_, norm.max_ = np.zeros(151, np.float32), np.ones(151, np.float32)
    save_model(root / "d", DiffusionModel(DiffusionConfig.tiny(), norm))
    return root


def forge(saved, tmp_path, which, edit):
    """A copy of a saved folder whose config.json was edited as an attacker would."""
    src, dst = saved / which, tmp_path / which
    dst.mkdir()
    for name in os.listdir(src):
        (dst / name).write_bytes((src / name).read_bytes())
    config = json.loads((dst / "config.json").read_text())
    edit(config)
    (dst / "config.json").write_text(json.dumps(config))
    return dst


def _set(path, value):
    def edit(config):
        d = config
        for key in path[:-1]:
            d = d[key]
        d[path[-1]] = value
    return edit


@pytest.mark.parametrize("path, value, expected", [
    (("config", "motion", "width"), 2**40,
     "config.motion.width: expected an integer from 0 to 1000000, found 1099511627776 (int)"),
    (("config", "motion", "width"), "64", "config.motion.width: expected an integer from 0 to "
                                          "1000000, found '64' (str)"),
    (("config", "window_s"), float("nan"), "config.window_s: expected a finite number of "
                                           "magnitude at most 1e+06, found nan (float)"),
    (("config", "rvq", "extra"), 1, "config.rvq.extra: expected a field of RVQConfig"),
    (("config", "music"), [], "config.music.: expected an object of the fields of "
                              "MusicEncoderConfig, found [] (list)"),
], ids=["huge-width", "str-width", "nan", "unknown-key", "list"])
def test_contrastive_config_fields_are_checked(saved, tmp_path, path, value, expected):
    folder = forge(saved, tmp_path, "c", _set(path, value))
    with pytest.raises(ModelError) as e:
        ContrastiveModel.load(folder)
    cpath = os.path.join(folder, "config.json")
    assert str(e.value).startswith(f"{cpath}: {expected[len('config.'):]}")


def test_a_contrastive_config_that_disagrees_with_its_weights_allocates_nothing(saved, tmp_path):
    folder = forge(saved, tmp_path, "c", _set(("config", "motion", "width"), 999_999))
    with pytest.raises(ModelError) as e:
        ContrastiveModel.load(folder)
    assert str(e.value).startswith(f"{folder}/model.safetensors: weights do not match the config "
                                   f"in {folder}/config.json: ")
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("path, value, expected", [
    (("diffusion", "denoiser", "ff"), 10**6, "weights do not match the config in"),
    (("diffusion", "denoiser", "heads"), 7, "expected a config that builds a model, found one "
                                            "that does not"),
    (("diffusion", "sample_steps"), 5000, "diffusion.sample_steps: expected at most "
                                          "n_train_steps (1000), found 5000"),
    (("normalizer", "min"), [0.0] * 3, "normalizer.min: expected a list of 151 finite float32 "
                                       "numbers, found [0.0, 0.0, 0.0] (list)"),
    (("normalizer", "eps"), -1, "normalizer.eps: expected a number in (0, 1), found -1 (int)"),
    (("diffusion", "window"), True, "window: expected an integer from 0 to 1000000, found True"),
], ids=["huge-ff", "heads", "sample-steps", "normalizer", "eps", "bool-window"])
def test_diffusion_config_fields_are_checked(saved, tmp_path, path, value, expected):
    folder = forge(saved, tmp_path, "d", _set(path, value))
    with pytest.raises(ModelError) as e:
        load_model(folder)
    assert expected in str(e.value) and str(e.value).startswith(str(folder))
    assert "\n" not in str(e.value)


def test_a_missing_diffusion_section_is_one_line(saved, tmp_path):
    folder = forge(saved, tmp_path, "d", lambda c: c.pop("normalizer"))
    with pytest.raises(ModelError) as e:
        load_model(folder)
    assert str(e.value) == (f"{folder}/config.json: expected a 'normalizer' object, found None "
                            f"(NoneType)")
