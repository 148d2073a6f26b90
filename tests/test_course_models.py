"""The shipped course models (mrdlib/course/models): current, whole, loaded and never trained.

A shipped model is stale when the code or the settings that make it no longer match the recipe in
its manifest; the first test then fails (run ``make course-models``, then ``make notebooks``).
"""
from __future__ import annotations

import dataclasses
import json
import shutil

import pytest

from mrdlib import profiles
from mrdlib.course import zoo
from mrdlib.errors import ModelError

NAMES = {"contrastive-tiny", "graph-tiny", "diffusion-tiny", "diffusion-only-tiny",
         "diffusion-concat-tiny"}
#: The issue's budget for the shipped files together.
MAX_SHIPPED_BYTES = 15_000_000


def test_shipped_course_models_are_current_and_whole():
    """Fails when a file that decides a model's weights, or a setting of the tiny profile, was
    changed since `make course-models` made it (the message says what changed)."""
    assert zoo.shipped_problems("tiny") == []
    assert set(zoo.shipped_manifest()["models"]) == set(zoo.course_models("tiny")) == NAMES


def test_manifest_records_hashes_recipe_and_key_of_each_model():
    manifest = zoo.shipped_manifest()
    assert manifest["made_by"] == "make course-models" and manifest["profile"] == "tiny"
    assert {"cpu", "torch", "numpy", "blas"} <= set(manifest["made_on"])
    for name, entry in manifest["models"].items():
        assert entry["key"] == zoo.recipe_key(entry["recipe"]), name
        assert set(entry["recipe"]) == {"settings", "sources", "upstream"}
        assert "contrastive/train.py" in entry["recipe"]["sources"] or name != "contrastive-tiny"
        assert all(len(d) == 64 for d in entry["files"].values()) and entry["files"]
    cm_key = manifest["models"]["contrastive-tiny"]["key"]
    for name in NAMES - {"contrastive-tiny"}:           # built on the shipped contrastive model
        assert manifest["models"][name]["recipe"]["upstream"] == {"contrastive": cm_key}
    settings = manifest["models"]["diffusion-only-tiny"]["recipe"]["settings"]
    assert settings["retrieval"] is False
    assert settings["train"]["steps"] == profiles.COURSE_TRAIN_STEPS


def test_shipped_files_stay_under_15_mb():
    total = sum(p.stat().st_size for p in zoo.SHIPPED_DIR.rglob("*") if p.is_file())
    assert 1_000_000 < total < MAX_SHIPPED_BYTES


def test_an_edited_source_file_makes_the_model_and_what_is_built_on_it_stale(monkeypatch):
    real = zoo.source_hashes

    def edited(*paths):
        hashes = real(*paths)
        if "contrastive/train.py" in hashes:
            hashes["contrastive/train.py"] = "0" * 64
        return hashes

    monkeypatch.setattr(zoo, "source_hashes", edited)
    problems = zoo.shipped_problems("tiny")
    assert sorted(p.split(":")[0] for p in problems) == sorted(NAMES)
    first = next(p for p in problems if p.startswith("contrastive-tiny"))
    assert "source contrastive/train.py" in first and "make course-models" in first
    graph = next(p for p in problems if p.startswith("graph-tiny"))
    assert "the contrastive model it is built on" in graph and "source" not in graph


def test_a_changed_setting_makes_only_the_models_that_read_it_stale(monkeypatch):
    tiny = profiles.Profile.tiny()
    longer = tiny.replace(diffusion_train=dataclasses.replace(tiny.diffusion_train, steps=401))
    monkeypatch.setattr(profiles, "resolve", lambda p=None: longer)
    problems = zoo.shipped_problems("tiny")
    assert sorted(p.split(":")[0] for p in problems) == ["diffusion-concat-tiny",
                                                         "diffusion-only-tiny", "diffusion-tiny"]
    assert all("changed: settings train" in p for p in problems)


@pytest.fixture()
def shipped_copy(tmp_path, monkeypatch):
    """A copy of the shipped models that the zoo loads from instead."""
    copy = tmp_path / "models"
    shutil.copytree(zoo.SHIPPED_DIR, copy)
    monkeypatch.setattr(zoo, "SHIPPED_DIR", copy)
    monkeypatch.setenv("MRD_CACHE", str(tmp_path / "cache"))
    return copy


def test_a_damaged_or_unlisted_file_is_refused_by_name(shipped_copy):
    npz = shipped_copy / "graph-tiny" / "graph.npz"
    data = bytearray(npz.read_bytes())
    data[len(data) // 2] ^= 0xFF
    npz.write_bytes(bytes(data))
    with pytest.raises(ModelError, match=r"graph-tiny/graph\.npz: its SHA-256 differs"):
        zoo.course_graph("tiny")
    assert [p.split(":")[0] for p in zoo.shipped_problems("tiny", shipped_copy)] == ["graph-tiny"]
    (shipped_copy / "contrastive-tiny" / "notes.txt").write_text("x")
    with pytest.raises(ModelError, match=r"contrastive-tiny/notes\.txt: found in a shipped"):
        zoo.contrastive("tiny")
    (shipped_copy / zoo.SHIPPED_MANIFEST).write_text("{not json")
    with pytest.raises(ModelError, match=r"manifest\.json: expected the shipped course models"):
        zoo.contrastive("tiny")


def _refuse(name):
    def refuse(*args, **kwargs):
        raise AssertionError(f"{name} was called: a course model was trained or built")
    return refuse


@pytest.fixture()
def no_training(monkeypatch):
    """Every way the zoo trains or builds a course model, or makes its data, fails the test."""
    import importlib
    contrastive_pkg = importlib.import_module("mrdlib.contrastive")
    diffusion_train = importlib.import_module("mrdlib.diffusion.train")
    stage1 = importlib.import_module("mrdlib.graph.stage1")
    monkeypatch.setattr(contrastive_pkg, "train_contrastive", _refuse("train_contrastive"))
    monkeypatch.setattr(diffusion_train, "train", _refuse("diffusion train"))
    monkeypatch.setattr(stage1, "build_graph", _refuse("build_graph"))
    monkeypatch.setattr(zoo, "contrastive_data", _refuse("contrastive_data"))
    monkeypatch.setattr(zoo, "contrastive_data_summary", _refuse("contrastive_data_summary"))


def test_an_empty_cache_loads_every_course_model_and_trains_none(tmp_path, monkeypatch,
                                                                  no_training):
    from mrdlib.course.manifest import sha256_file
    from mrdlib.course.pipeline import MotionRAGDiff
    monkeypatch.setenv("MRD_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(zoo, "OBTAINED", [])
    pipe = MotionRAGDiff.fit(profile="tiny")
    zoo.diffusion("tiny", retrieval=False)
    zoo.diffusion(profiles.Profile.tiny(), config=zoo.concat_fusion_config("tiny"))
    assert sorted({o["name"] for o in zoo.OBTAINED}) == sorted(NAMES)
    assert not any(o["trained"] for o in zoo.OBTAINED)
    assert all(o["folder"].parent == zoo.SHIPPED_DIR for o in zoo.OBTAINED)
    assert not (tmp_path / "cache" / "models").exists()
    manifest = zoo.shipped_manifest()["models"]
    assert pipe.contrastive.meta["recipe_key"] == manifest["contrastive-tiny"]["key"]
    assert pipe.diffusion.meta["history"]                  # the shipped training history
    weights = zoo.SHIPPED_DIR / "diffusion-tiny" / "model.safetensors"
    assert sha256_file(weights) == manifest["diffusion-tiny"]["files"]["model.safetensors"]


def test_a_stale_shipped_model_is_an_error_not_a_silent_retrain(monkeypatch, tmp_path,
                                                                no_training):
    monkeypatch.setenv("MRD_CACHE", str(tmp_path / "cache"))
    real = zoo.source_hashes
    monkeypatch.setattr(zoo, "source_hashes", lambda *p: {**real(*p), "audio.py": "1" * 64}
                        if "audio.py" in real(*p) else real(*p))
    with pytest.raises(ModelError, match=r"contrastive-tiny: the shipped course model was made by "
                                         r"other code or settings .*changed: source audio\.py.*"
                                         r"make course-models"):
        zoo.contrastive("tiny")
    # asked for explicitly, the cache trains it (here: the refused data step shows it tried)
    monkeypatch.setenv(zoo.COURSE_MODELS_ENV, "train")
    with pytest.raises(AssertionError, match="contrastive_data_summary was called"):
        zoo.contrastive("tiny")
    monkeypatch.setenv(zoo.COURSE_MODELS_ENV, "sometimes")
    with pytest.raises(ModelError, match=r"MRD_COURSE_MODELS='sometimes': expected 'shipped'"):
        zoo.contrastive("tiny")


def test_a_variant_of_the_profile_is_not_served_the_shipped_model(monkeypatch, tmp_path,
                                                                 no_training):
    """Other settings are another model: the cache trains it, the shipped one is not used."""
    monkeypatch.setenv("MRD_CACHE", str(tmp_path / "cache"))
    variant = profiles.Profile.tiny().replace(world=profiles.WorldConfig(12, 3.0))
    with pytest.raises(AssertionError, match="contrastive_data_summary was called"):
        zoo.contrastive(variant)
    cm = zoo.contrastive("tiny")
    with pytest.raises(AssertionError, match="contrastive_data_summary was called"):
        zoo.diffusion("tiny", steps=7, contrastive_model=cm)
    wider = dataclasses.replace(zoo.concat_fusion_config("tiny"), cond_drop=0.5)
    with pytest.raises(AssertionError, match="contrastive_data_summary was called"):
        zoo.diffusion("tiny", config=wider, contrastive_model=cm)
    with pytest.raises(AssertionError, match="build_graph was called"):
        zoo.course_graph(variant, contrastive_model=cm)
    stricter = dataclasses.replace(profiles.Profile.tiny().graph, count_rule="joint")
    with pytest.raises(AssertionError, match="build_graph was called"):
        zoo.course_graph("tiny", contrastive_model=cm, config=stricter)


def test_source_hashes_ignore_line_endings(tmp_path, monkeypatch):
    pkg = tmp_path / "mrdlib"
    (pkg / "course").mkdir(parents=True)
    (pkg / "a.py").write_bytes(b"x = 1\ny = 2\n")
    monkeypatch.setattr(zoo, "__file__", str(pkg / "course" / "zoo.py"))
    unix = zoo.source_hashes("a.py")
    (pkg / "a.py").write_bytes(b"x = 1\r\ny = 2\r\n")
    assert zoo.source_hashes("a.py") == unix
    (pkg / "a.py").write_bytes(b"x = 1\ny = 3\n")
    assert zoo.source_hashes("a.py") != unix and list(unix) == ["a.py"]


def test_remake_writes_what_the_check_accepts(tmp_path, monkeypatch):
    """tools/course_models.py on a tiny stand-in set: folders copied from the cache, manifest
    with hashes and keys, then --check passes; a changed file fails it."""
    import importlib.util
    from pathlib import Path
    spec = importlib.util.spec_from_file_location(
        "course_models_tool", Path(__file__).resolve().parent.parent / "tools" /
        "course_models.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)

    class Toy:
        def __init__(self, v):
            self.v, self.meta = v, {}

        def save(self, folder, meta=None):
            (Path(folder) / "w.txt").write_text(str(self.v))

        @classmethod
        def load(cls, folder):
            return cls(int((Path(folder) / "w.txt").read_text()))

    recipe = {"settings": {"v": 3}, "sources": {}, "upstream": {}}
    obtain = {"toy-tiny": lambda: zoo.cached_model("toy", "tiny", "k", lambda: (Toy(3), {}),
                                                   Toy.load, recipe=recipe,
                                                   shipped_name="toy-tiny")}
    monkeypatch.setattr(zoo, "SHIPPED_DIR", tmp_path / "models")
    monkeypatch.setattr(zoo, "course_models", lambda profile: obtain)
    monkeypatch.setattr(zoo, "course_model_recipes", lambda profile: {"toy-tiny": recipe})
    monkeypatch.setenv("MRD_CACHE", str(tmp_path / "unused"))
    assert tool.main([]) == 0
    m = json.loads((tmp_path / "models" / "manifest.json").read_text())
    assert m["models"]["toy-tiny"]["key"] == zoo.recipe_key(recipe)
    assert list(m["models"]["toy-tiny"]["files"]) == ["w.txt"]
    monkeypatch.delenv(zoo.COURSE_MODELS_ENV, raising=False)
    assert tool.main(["--check"]) == 0
    assert zoo.cached_model("toy", "tiny", "k", _refuse("train"), Toy.load, recipe=recipe,
                            shipped_name="toy-tiny").v == 3             # served from the copy
    (tmp_path / "models" / "toy-tiny" / "w.txt").write_text("4")
    assert tool.main(["--check"]) == 1


def test_a_truncated_cached_graph_is_a_model_error_so_the_cache_rebuilds_it(tmp_path):
    """cached_model retrains an entry whose load raises ModelError; a truncated graph.npz raised
    zipfile.BadZipFile before, on every later run."""
    entry = tmp_path / "graph-tiny-0123"
    shutil.copytree(zoo.SHIPPED_DIR / "graph-tiny", entry)
    assert zoo._CachedGraph.load(entry).graph is not None
    npz = entry / "graph.npz"
    npz.write_bytes(npz.read_bytes()[: npz.stat().st_size // 3])
    with pytest.raises(ModelError, match=r"graph-tiny-0123: unreadable cached motion graph"):
        zoo._CachedGraph.load(entry)
