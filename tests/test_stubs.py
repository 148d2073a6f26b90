"""data_stubs/: AIST++- and FineDance-format files written by the synthetic world, bit-identical
on regeneration, readable by the project's loaders and by plain pickle / numpy / wave."""
import json
import os
import pickle
import wave

import numpy as np
import pytest

from mrdlib.data import aistpp, finedance, synth

ROOT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data_stubs")
AIST = os.path.join(ROOT, "aistpp")
FD = os.path.join(ROOT, "finedance")


def _read_wav(path):
    with wave.open(path, "rb") as w:
        assert w.getnchannels() == 1 and w.getsampwidth() == 2
        return np.frombuffer(w.readframes(w.getnframes()), "<i2"), w.getframerate()


def test_checksums_match_the_files():
    sums = synth.read_checksums(ROOT)
    assert len(sums) >= 20
    for rel, digest in sums.items():
        assert synth.sha256_of(os.path.join(ROOT, rel)) == digest, rel


def test_every_generated_file_is_checksummed():
    sums = synth.read_checksums(ROOT)
    for sub in ("aistpp", "finedance"):
        for d, _, files in os.walk(os.path.join(ROOT, sub)):
            for f in files:
                rel = os.path.relpath(os.path.join(d, f), ROOT).replace(os.sep, "/")
                assert rel in sums, f"{rel} is not in SHA256SUMS (stale? rerun --write-stubs)"


def test_regeneration_is_bit_identical(tmp_path):
    written = synth.write_stubs(tmp_path)
    assert synth.read_checksums(tmp_path) == synth.read_checksums(ROOT)
    assert sorted(written) == sorted(synth.read_checksums(ROOT))


def test_stubs_are_small():
    total = sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(ROOT) for f in fs)
    assert total < 10e6, f"data_stubs/ holds {total / 1e6:.1f} MB, the budget is 10 MB"


def test_aistpp_tree_reads_with_plain_pickle():
    names = sorted(f[:-4] for f in os.listdir(os.path.join(AIST, "motions")))
    assert len(names) >= 8
    for name in names:
        assert aistpp.SEQ_PATTERN.match(name), name
        with open(os.path.join(AIST, "motions", name + ".pkl"), "rb") as f:
            d = pickle.load(f)
        assert set(d) == {"smpl_poses", "smpl_trans", "smpl_scaling", "smpl_loss"}
        assert d["smpl_poses"].dtype == np.float32 and d["smpl_poses"].shape[1] == 72
        assert (d["smpl_trans"].dtype == np.float32
                and d["smpl_trans"].shape == (len(d["smpl_poses"]), 3))
        assert d["smpl_scaling"].dtype == np.float32 and d["smpl_scaling"].shape == (1,)
        assert isinstance(d["smpl_loss"], float)


def test_aistpp_tree_reads_with_the_loader():
    ds = aistpp.AISTDataset(AIST)
    lat = json.load(open(os.path.join(AIST, "synth_latents.json")))
    music_of = {}
    for name in ds.all_names():
        m = ds.load(name)
        assert m.fps == 60 and m.rotations.shape[1:] == (24, 3)
        seq = lat["sequences"][name]
        assert seq["style"] == ds.genre(name)
        assert len(m) == round(seq["seconds"] * 60)
        audio, sr = _read_wav(ds.music_path(name))
        assert len(audio) == round(seq["seconds"] * sr) and np.abs(audio).max() > 10000
        assert max(seq["beat_times"]) < seq["seconds"]
        # the pickle holds the generator's dance (float32 round trip)
        song = synth.make_song(seq["style"], seq["seconds"], seq["seed"], sr=8000, fps=60,
                               dancer=seq["dancer"]["id"])
        np.testing.assert_allclose(m.root, song.motion.root, atol=1e-5)
        music_of.setdefault(aistpp.music_id(name), set()).add(aistpp.parse_name(name)["dancer"])
    assert any(len(d) >= 2 for d in music_of.values())          # songs shared across dancers
    assert set(lat["music"]) == set(music_of)


def test_aistpp_splits_are_disjoint_by_music():
    all_names = set(aistpp.AISTDataset(AIST).all_names())
    music = {}
    for split in aistpp.SPLITS:
        names = aistpp.read_split(AIST, split)
        assert names and set(names) <= all_names
        music[split] = {aistpp.music_id(n) for n in names}
    assert not music["train"] & music["val"] and not music["train"] & music["test"]
    assert not music["val"] & music["test"]
    assert sum(len(aistpp.read_split(AIST, s)) for s in aistpp.SPLITS) == len(all_names)
    assert aistpp.read_ignore_list(AIST) == []


def test_finedance_tree_reads_with_numpy_and_the_loader():
    tracks = sorted(f[:-4] for f in os.listdir(os.path.join(FD, "motion")))
    lat = json.load(open(os.path.join(FD, "synth_latents.json")))["tracks"]
    assert len(tracks) >= 2 and set(tracks) == set(lat)
    assert finedance.split_tracks(FD, "test") and finedance.split_tracks(FD, "train")
    for t in tracks:
        a = np.load(os.path.join(FD, "motion", t + ".npy"), allow_pickle=False)
        assert a.dtype == np.float32 and a.ndim == 2 and a.shape[1] == 315
        six = a[:, 3:].reshape(len(a), 52, 6)
        np.testing.assert_allclose(six[:, 22:], np.tile([1, 0, 0, 0, 1, 0], (len(a), 30, 1)))
        m = finedance.load_motion(os.path.join(FD, "motion", t + ".npy"))
        assert m.fps == 30 and len(m) == round(lat[t]["seconds"] * 30)
        audio, sr = _read_wav(finedance.music_path(t, FD))
        assert len(audio) == round(lat[t]["seconds"] * sr)


@pytest.mark.parametrize("path", ["aistpp/synth_latents.json", "finedance/synth_latents.json"])
def test_latents_json_is_plain(path):
    obj = json.load(open(os.path.join(ROOT, path)))
    assert "note" in obj
