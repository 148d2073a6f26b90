"""Tests of mrdlib.zoo: the course-model cache."""
from __future__ import annotations

import time

import numpy as np
import pytest

from mrdlib.contrastive import ContrastiveConfig, ContrastiveModel, embed_motion, embed_music
from mrdlib.course import zoo
from mrdlib.errors import ModelError


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MRD_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_cache_dir_follows_mrd_cache(cache, monkeypatch):
    assert zoo.cache_dir() == cache and cache.is_dir()
    monkeypatch.delenv("MRD_CACHE")
    monkeypatch.setenv("HOME", str(cache / "home"))
    assert zoo.cache_dir() == cache / "home" / ".cache" / "mrdlib"


def test_a_cache_variable_naming_a_file_is_a_one_line_model_error(tmp_path, monkeypatch):
    f = tmp_path / "passwd"
    f.write_text("root:x:0:0")
    monkeypatch.setenv("MRD_CACHE", str(f))
    with pytest.raises(ModelError, match=r"MRD_CACHE=.*passwd: expected a folder for mrdlib's "
                                         r"cache of models and data, found a file"):
        zoo.cache_dir()
    monkeypatch.setenv("MRD_CACHE", str(f / "below"))
    with pytest.raises(ModelError, match=r"passwd/below: expected a folder .*could not make it"):
        zoo.cache_dir()


def test_cache_key_is_stable_and_sensitive():
    a = zoo.cache_key(config={"x": 1, "y": [1, 2]}, data="abc")
    assert a == zoo.cache_key(data="abc", config={"y": [1, 2], "x": 1})
    assert a != zoo.cache_key(config={"x": 2, "y": [1, 2]}, data="abc")
    assert a != zoo.cache_key(config={"x": 1, "y": [1, 2]}, data="abd")
    assert zoo.source_fingerprint("contrastive") != zoo.source_fingerprint("audio.py")
    assert zoo.source_fingerprint("contrastive") == zoo.source_fingerprint("contrastive")


class _Toy:
    def __init__(self, value):
        self.value = value

    def save(self, folder, meta=None):
        (folder / "model.txt").write_text(str(self.value))

    @classmethod
    def load(cls, folder):
        text = (folder / "model.txt").read_text()
        if not text.isdigit():
            raise ModelError(f"{folder}: corrupt")
        return cls(int(text))


def test_cached_model_trains_once_then_loads_and_repairs_corruption(cache):
    calls = []

    def train():
        calls.append(1)
        return _Toy(7), {}

    assert zoo.cached_model("toy", "tiny", "k1", train, _Toy.load).value == 7
    assert zoo.cached_model("toy", "tiny", "k1", train, _Toy.load).value == 7
    assert len(calls) == 1
    entry = cache / "models" / "toy-tiny-k1"
    (entry / "model.txt").write_text("garbage")
    assert zoo.cached_model("toy", "tiny", "k1", train, _Toy.load).value == 7
    assert len(calls) == 2
    assert not [p for p in (cache / "models").iterdir() if p.name.startswith(".tmp")]


def test_contrastive_from_empty_cache_then_from_cache(cache, monkeypatch, capsys):
    from mrdlib.profiles import Profile, WorldConfig
    small = Profile.tiny().replace(world=WorldConfig(12, 3.0))       # a very small world
    cfg = ContrastiveConfig.tiny().replace(train={"epochs": 1})
    first = zoo.contrastive(small, config=cfg, progress=True)
    said = capsys.readouterr().err          # a first run says what it does before it does it
    making = said.index("mrd: first run: making the tiny profile's synthetic world "
                        "(12 songs x 3 s)")
    training = said.index("mrd: first run: training the contrastive model of the tiny profile")
    assert making < said.index("synthetic world (songs)") < training   # then its progress bar
    assert str(cache / "models") in said
    entries = list((cache / "models").iterdir())
    assert len(entries) == 1 and ({p.name for p in entries[0].iterdir()}
                                  == {"model.safetensors", "config.json"})
    assert first.meta["history"]["epoch"] == [1] and first.meta["profile"] == "tiny"
    t0 = time.perf_counter()
    second = zoo.contrastive(small, config=cfg, progress=True)
    assert time.perf_counter() - t0 < 10
    assert "first run" not in capsys.readouterr().err                 # from the cache: silent
    data = zoo.contrastive_data(small, cfg)
    assert np.array_equal(embed_motion(first, data.test), embed_motion(second, data.test))
    assert np.array_equal(embed_music(first, data.test), embed_music(second, data.test))
    assert isinstance(second, ContrastiveModel) and not second.training
    other = zoo.contrastive(small, config=cfg.replace(train={"epochs": 1, "seed": 5}),
                            progress=False)
    assert len(list((cache / "models").iterdir())) == 2                 # new config, new entry
    assert not np.array_equal(embed_motion(other, data.test), embed_motion(first, data.test))
    assert len(data.test) == len(set(zip(data.test.music_id, data.test.start)))


def test_diffusion_training_data_is_made_at_the_trainings_thread_count(monkeypatch):
    """The weights must not depend on the caller's torch threads: the training windows'
    embeddings and retrieval run under the training config's fixed thread count."""
    import torch

    import mrdlib.diffusion.data as diffusion_data
    from mrdlib import profiles
    from mrdlib.course import zoo

    class Stop(Exception):
        pass

    seen = {}

    def record(*args, **kwargs):
        seen["threads"] = torch.get_num_threads()
        raise Stop

    monkeypatch.setattr(diffusion_data, "training_data", record)
    cm = zoo.contrastive("tiny", progress=False)
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with pytest.raises(Stop):          # steps=7: a key no cache holds, so fit() runs
            zoo.diffusion("tiny", steps=7, progress=False, contrastive_model=cm)
    finally:
        torch.set_num_threads(before)
    assert seen["threads"] == profiles.resolve("tiny").diffusion_train.threads == 2


def test_training_source_lists_name_real_files_and_classify_every_diffusion_module():
    """A typo would silently drop a file from a key (missing files are skipped); a new module
    under diffusion/ or graph/ must be put in a key or named as inference-only here."""
    from pathlib import Path
    pkg = Path(zoo.__file__).resolve().parent.parent
    for rel in zoo.DIFFUSION_TRAINING_SOURCES + zoo.GRAPH_BUILD_SOURCES:
        assert (pkg / rel).is_file(), rel
    inference_only = {"diffusion/__init__.py", "diffusion/refine.py", "diffusion/contact.py",
                      "diffusion/diagnostics.py",
                      "diffusion/longform.py", "graph/__init__.py", "graph/search.py",
                      "graph/smoothing.py", "graph/stage1.py", "graph/retiming.py"}
    for folder, keyed in (("diffusion", zoo.DIFFUSION_TRAINING_SOURCES),
                          ("graph", zoo.GRAPH_BUILD_SOURCES)):
        found = {f"{folder}/{p.name}" for p in (pkg / folder).glob("*.py")}
        assert found == (set(keyed) - {"motion.py", "skeleton.py"}) | (found & inference_only)
        assert not set(keyed) & inference_only


def test_contrastive_key_follows_the_weights():
    """The diffusion model's and the graph's keys stand for the contrastive model by its
    weights: the same config with other weights gives another key."""
    import torch
    cfg = ContrastiveConfig.tiny()
    torch.manual_seed(0)
    a = ContrastiveModel(cfg)
    torch.manual_seed(0)
    b = ContrastiveModel(cfg)
    assert zoo.contrastive_key(a) == zoo.contrastive_key(b)
    with torch.no_grad():
        next(b.parameters()).view(-1)[0] += 1e-3
    assert zoo.contrastive_key(a) != zoo.contrastive_key(b)
