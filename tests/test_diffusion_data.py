"""Training windows with retrieved candidates, and the accelerate path.

Covers mrdlib.diffusion.data and mrdlib.diffusion.train.
"""
import numpy as np
import torch
from diffusion_helpers import random_data, random_motion, tiny_model

from mrdlib.contrastive import ContrastiveConfig, ContrastiveModel
from mrdlib.data.windows import WindowSet
from mrdlib.diffusion import TrainConfig, train
from mrdlib.diffusion.data import contrastive_music_embedder, training_data


def _windows(n_songs=4, per_song=3, W=60):
    rng = np.random.default_rng(0)
    motion = np.stack([random_motion(W, i).to_vector() for i in range(n_songs * per_song)])
    song = np.repeat(np.arange(n_songs), per_song)
    return WindowSet(motion=motion, music=rng.normal(size=(len(motion), W, 35)).astype(np.float32),
                     beats=rng.random((len(motion), W, 3)).astype(np.float32), seq=song.copy(),
                     music_id=song, start=np.tile(np.arange(per_song) * W, n_songs),
                     names=tuple(f"s{i}" for i in range(n_songs)))


def test_training_candidates_never_come_from_the_same_song():
    torch.manual_seed(0)
    cm = ContrastiveModel(ContrastiveConfig.tiny()).eval()
    ws = _windows()
    data, norm, mu, sd = training_data(ws, cm, k=3)
    assert data.candidates.shape[:2] == (len(ws), 3)
    # recover which window each candidate token block came from, and check its song
    with torch.no_grad():
        enc = cm.motion_encoder.encode_tokens(torch.as_tensor(ws.motion))
    for i in range(len(ws)):
        for j in range(3):
            src = int(torch.argmin(((enc - data.candidates[i, j]) ** 2).sum(dim=(1, 2))))
            assert ws.music_id[src] != ws.music_id[i]
    assert float(data.motion.min()) >= -1.0001 and float(data.motion.max()) <= 1.0001
    assert mu.shape == (35,) and (sd > 0).all()


def test_music_embedder_accepts_any_window_length():
    cm = ContrastiveModel(ContrastiveConfig.tiny()).eval()
    embed = contrastive_music_embedder(cm)
    for W in (40, 60, 90):
        e = embed(np.random.default_rng(0).normal(size=(2, W, 35)).astype(np.float32))
        assert e.shape == (2, cm.embed_dim)


def test_accelerate_path_matches_plain_loop():
    from accelerate import Accelerator
    cfg = TrainConfig.tiny(steps=3, batch_size=4)
    m1, m2 = tiny_model(), tiny_model()
    plain = train(m1, random_data(m1), cfg, progress=False).history
    acc = train(m2, random_data(m2), cfg, accelerator=Accelerator(cpu=True), progress=False).history
    np.testing.assert_allclose([h["total"] for h in plain], [h["total"] for h in acc], rtol=1e-5)
