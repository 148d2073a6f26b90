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


# ---- a whole MotionRAGDiff folder, forged and its checksums recomputed -------------------------

COURSE_MODELS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                             "mrdlib", "course", "models")


@pytest.fixture(scope="module")
def pipeline_folder(tmp_path_factory):
    """The folder ``MotionRAGDiff.save`` writes, made from the shipped tiny course models' files
    (so that no recipe or staleness check is involved): contrastive/, diffusion/, graph.npz and
    graph.json, and a manifest of their checksums."""
    import shutil

    from mrdlib import profiles
    from mrdlib.course.manifest import folder_files, profile_settings, write_manifest
    folder = tmp_path_factory.mktemp("pipeline") / "m"
    shutil.copytree(os.path.join(COURSE_MODELS, "contrastive-tiny"), folder / "contrastive")
    shutil.copytree(os.path.join(COURSE_MODELS, "diffusion-tiny"), folder / "diffusion")
    for name in ("graph.npz", "graph.json"):
        shutil.copy(os.path.join(COURSE_MODELS, "graph-tiny", name), folder / name)
    with open(os.path.join(COURSE_MODELS, "graph-tiny", "database.json")) as f:
        fingerprint = json.load(f)["fingerprint"]
    write_manifest(folder, folder_files(folder), profile="tiny", data_fingerprint=fingerprint,
                   extra={"profile_settings": profile_settings(profiles.resolve("tiny"))})
    return folder


def recompute_checksums(folder) -> None:
    """What anyone can do after editing a model folder: the manifest's SHA-256 of every file and
    its own checksum, recomputed in a few lines without mrdlib."""
    import hashlib
    path = folder / "manifest.json"
    m = json.loads(path.read_text())
    for name in m["files"]:
        m["files"][name] = hashlib.sha256((folder / name).read_bytes()).hexdigest()
    body = {k: v for k, v in m.items() if k != "signature"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    m["signature"] = hashlib.sha256(text.encode("ascii")).hexdigest()
    path.write_text(json.dumps(m, indent=2))


def _forge_pipeline(pipeline_folder, tmp_path, name, edit):
    import shutil
    folder = tmp_path / "m"
    shutil.copytree(pipeline_folder, folder)
    edit(folder / name)
    recompute_checksums(folder)
    return folder


def _edit_json(edit):
    def apply(path):
        config = json.loads(path.read_text())
        edit(config)
        path.write_text(json.dumps(config))
    return apply


def _truncate(path):
    path.write_bytes(path.read_bytes()[:1000])


def _npz(**changes):
    def apply(path):
        with np.load(path, allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
        for key, value in changes.items():
            a[key] = value(a)
        np.savez_compressed(path, **a)
    return apply


def _forged_header(path):
    """take_rotations' .npy header says (10**9, 24, 3) float64 (576 GB): numpy would allocate
    that before reading the entry."""
    import zipfile
    with np.load(path, allow_pickle=False) as z:
        a = {k: z[k] for k in z.files}
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for key, value in a.items():
            with z.open(key + ".npy", "w") as f:
                if key == "take_rotations":
                    np.lib.format.write_array_header_1_0(
                        f, {"descr": "<f8", "fortran_order": False, "shape": (10**9, 24, 3)})
                    f.write(value.tobytes())
                else:
                    np.lib.format.write_array(f, value)


def _bomb(path):
    """take_rotations as 160 MiB of zeros, which deflate to about 160 kB, streamed."""
    import zipfile
    with np.load(path, allow_pickle=False) as z:
        a = {k: z[k] for k in z.files}
    rows = 160 * 2**20 // (72 * 8)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for key, value in a.items():
            with z.open(key + ".npy", "w", force_zip64=True) as f:
                if key != "take_rotations":
                    np.lib.format.write_array(f, value)
                    continue
                np.lib.format.write_array_header_1_0(
                    f, {"descr": "<f8", "fortran_order": False, "shape": (rows, 24, 3)})
                left, chunk = rows * 72 * 8, bytes(2**20)
                while left:
                    f.write(chunk[:min(left, len(chunk))])
                    left -= min(left, len(chunk))


def test_the_pipeline_folder_loads(pipeline_folder):
    from mrdlib.course.pipeline import MotionRAGDiff
    pipe = MotionRAGDiff.load(pipeline_folder)
    assert len(pipe.graph) == 301 and pipe.profile.name == "tiny"


@pytest.mark.parametrize("name, edit, expected", [
    ("graph.npz", _truncate,
     "{folder}/graph.npz: expected the npz (zip of .npy arrays) written by MotionGraph.save, "
     "found a corrupted file (BadZipFile: no end of central directory record)"),
    ("graph.npz", _forged_header,
     "{folder}/graph.npz: take_rotations.npy: expected its .npy header (shape (1000000000, 24, "
     "3), float64: 576000000000 bytes) to match the entry's 11059200 bytes of data, found a "
     "forged or corrupted header"),
    ("graph.npz", _bomb,
     "{folder}/graph.npz: expected arrays of at most {budget} bytes unpacked (64 MiB + 32 x the "
     "file's {size} bytes), found entries declaring {declared} bytes"),
    ("graph.npz", _npz(dst=lambda a: np.r_[a["dst"][:-1], 10**12]),
     "{folder}/graph.npz: dst: expected node positions in [0, 301), found values from 0 to "
     "1000000000000"),
    ("graph.npz", _npz(cost=lambda a: np.r_[np.nan, a["cost"][1:]]),
     "{folder}/graph.npz: cost: expected finite values, found 1 NaN/inf entries"),
    ("graph.json", _edit_json(lambda c: c.pop("names")),
     "{folder}/graph.json: names: expected a list of take names (strings), found None "
     "(NoneType)"),
    ("diffusion/config.json", _edit_json(_set(("diffusion", "sample_steps"), 5000)),
     "{folder}/diffusion/config.json: diffusion.sample_steps: expected at most n_train_steps "
     "(1000), found 5000"),
    ("diffusion/config.json", _edit_json(_set(("diffusion", "denoiser", "ff"), 10**6)),
     "{folder}/diffusion/model.safetensors: weights do not match the config in "
     "{folder}/diffusion/config.json: "),
    ("contrastive/config.json", _edit_json(_set(("config", "motion", "width"), 2**40)),
     "{folder}/contrastive/config.json: motion.width: expected an integer from 0 to 1000000, "
     "found 1099511627776 (int)"),
    ("contrastive/config.json", _edit_json(_set(("config", "motion", "width"), 999_999)),
     "{folder}/contrastive/model.safetensors: weights do not match the config in "
     "{folder}/contrastive/config.json: "),
], ids=["graph-truncated", "graph-header", "graph-bomb", "graph-edges", "graph-nan-cost",
        "graph-json", "diffusion-sample-steps", "diffusion-huge-ff", "contrastive-huge-width",
        "contrastive-width"])
def test_a_forged_pipeline_folder_is_one_line(pipeline_folder, tmp_path, name, edit, expected):
    """Each forged folder passes the manifest (its checksums were recomputed) and is refused by
    what loading checks: one ModelError/DataError line, nothing large allocated."""
    import tracemalloc
    import zipfile

    from mrdlib.course.pipeline import MotionRAGDiff
    from mrdlib.errors import DataError, MrdError
    from mrdlib.graph import motion_graph
    folder = _forge_pipeline(pipeline_folder, tmp_path, name, edit)
    tracemalloc.start()
    try:
        with pytest.raises(MrdError) as e:
            MotionRAGDiff.load(folder)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert type(e.value) in (ModelError, DataError) and "\n" not in str(e.value)
    values = {"folder": folder}
    if name == "graph.npz" and edit is _bomb:
        size = os.path.getsize(folder / name)
        with zipfile.ZipFile(folder / name) as z:
            declared = sum(i.file_size for i in z.infolist())
        values.update(size=size, declared=declared, budget=motion_graph.npz_budget(size))
    expected = expected.format(**values)
    if expected.endswith(": "):                # the rest names the mismatching weights
        assert str(e.value).startswith(expected)
    else:
        assert str(e.value) == expected
    assert peak < 64 * 2**20                    # a valid load peaks at about 15 MiB
