"""Training the contrastive model (paper Sec. 3.1): optional RVQ-VAE pre-training of the motion
encoder, then InfoNCE (Eq. (1)) on paired windows with AdamW.

Determinism: one seed fixes the initial weights (``torch.manual_seed``), a ``torch.Generator``
fixes the shuffling, and the number of CPU threads is fixed during training (floating-point sums
depend on how they are split). Same seed, same data, same threads: the same weights, bit for bit.

Scale: the loop runs through ``accelerate`` (``Accelerator.prepare`` wraps model, optimiser and
data loader), so the code that trains the tiny model on one CPU core trains the paper-sized one on
several GPUs (``accelerate launch -m mrdlib train contrastive --profile paper``).

Checkpoints (``checkpoint_dir``): after every epoch, weights, optimiser state and random-number
states go to ``checkpoint.safetensors`` and the epoch/history to ``checkpoint.json``;
``resume=True`` continues from there and ends with the same weights as an uninterrupted run.
"""
from __future__ import annotations

import contextlib
import json
import os
from dataclasses import dataclass, field

import numpy as np
import torch

from ..errors import DataError, ModelError
from ..io_utils import atomic_write_text, save_safetensors
from ..progress import track
from .loss import clamp_logit_scale, info_nce, temperature
from .model import ContrastiveConfig, ContrastiveModel
from .retrieval import embed_motion, embed_music, retrieval_metrics
from .rvq import RVQVAE

CHECKPOINT_WEIGHTS = "checkpoint.safetensors"
CHECKPOINT_STATE = "checkpoint.json"


@dataclass
class TrainResult:
    """The trained model (eval mode) and its training curve: per logged epoch ``epoch``, ``loss``
    (mean InfoNCE), ``temperature`` (tau = 1/exp(logit_scale)) and, with validation windows,
    ``val_recall_at_1``; ``rvq_loss`` per pre-training epoch."""

    model: ContrastiveModel
    history: dict = field(default_factory=dict)


@contextlib.contextmanager
def fixed_threads(n: int):
    """Run with ``torch.set_num_threads(n)``, restoring the previous value afterwards."""
    before = torch.get_num_threads()
    torch.set_num_threads(max(1, int(n)))
    try:
        yield
    finally:
        torch.set_num_threads(before)


def music_inputs(windows, config: ContrastiveConfig) -> np.ndarray:
    """The music array the configured encoder reads: features (N, W, 35) or audio (N, S)."""
    if config.music.kind == "spectrogram":
        if windows.audio is None:
            raise DataError("train: the spectrogram music encoder needs windows with audio "
                            "(paired_windows(..., with_audio=True)), found audio=None")
        return windows.audio
    return windows.music


def _loader(arrays, batch_size: int, generator: torch.Generator):
    data = torch.utils.data.TensorDataset(*[torch.as_tensor(a) for a in arrays])
    bs = min(batch_size, len(data))
    return torch.utils.data.DataLoader(data, batch_size=bs, shuffle=True, generator=generator,
                                       drop_last=True)


def pretrain_rvq(model: ContrastiveModel, motion: np.ndarray, *, accelerator=None,
                 progress: bool | None = None) -> list[float]:
    """RVQ-VAE pre-training of ``model.motion_encoder``'s backbone on (N, W, 151) windows (MoMask's
    recipe, ``config.rvq``). Returns the mean loss per epoch. The decoder and codebooks are
    thrown away afterwards; the encoder keeps what it learnt."""
    cfg, seed = model.config.rvq, model.config.train.seed
    if cfg.epochs <= 0:
        return []
    accelerator = accelerator or _accelerator()
    vae = RVQVAE(model.motion_encoder, cfg, seed=seed)
    gen = torch.Generator().manual_seed(seed + 1)
    loader = _loader([motion], cfg.batch_size, gen)
    opt = torch.optim.AdamW([p for n, p in vae.named_parameters()
                             if not n.startswith("encoder.head")], lr=cfg.lr)
    vae, opt, loader = accelerator.prepare(vae, opt, loader)
    qgen = torch.Generator().manual_seed(seed + 2)                       # quantizer dropout
    losses = []
    for _ in track(range(cfg.epochs), progress, desc="RVQ pre-training"):
        vae.train()
        total = 0.0
        for (x,) in loader:
            loss, _ = vae(x, qgen)
            opt.zero_grad(set_to_none=True)
            accelerator.backward(loss)
            opt.step()
            total += loss.item()
        losses.append(total / max(1, len(loader)))
    return losses


def _accelerator():
    from accelerate import Accelerator
    return Accelerator(cpu=not torch.cuda.is_available())


def train_contrastive(config: ContrastiveConfig, train_windows, *, val_windows=None,
                      checkpoint_dir=None, resume: bool = False, progress: bool | None = None,
                      accelerator=None) -> TrainResult:
    """Train a ContrastiveModel on paired ``train_windows`` (a WindowSet).

    ``val_windows`` (optional, held-out): music->motion recall@1 on them (one window per distinct
    music) is recorded every ``config.train.log_every`` epochs. Returns a TrainResult."""
    tc = config.train
    if len(train_windows) < 2:
        raise DataError(f"train_contrastive: expected at least 2 training windows, "
                        f"found {len(train_windows)}")
    if train_windows.window != config.window_frames(train_windows.fps):
        raise DataError(f"train_contrastive: config window_s={config.window_s} means "
                        f"{config.window_frames(train_windows.fps)} frames, windows have "
                        f"{train_windows.window}")
    with fixed_threads(tc.threads):
        torch.manual_seed(tc.seed)
        model = ContrastiveModel(config)
        music, motion = music_inputs(train_windows, config), train_windows.motion
        model.fit_input_stats(music, motion)
        accelerator = accelerator or _accelerator()
        history = {"epoch": [], "loss": [], "temperature": [], "val_recall_at_1": [],
                   "rvq_loss": []}
        gen = torch.Generator().manual_seed(tc.seed)
        start_epoch = 0
        opt = torch.optim.AdamW(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
        if (resume and checkpoint_dir
                and os.path.exists(os.path.join(checkpoint_dir, CHECKPOINT_STATE))):
            start_epoch, history = load_checkpoint(checkpoint_dir, model, opt, gen)
        elif config.rvq.epochs > 0:
            history["rvq_loss"] = pretrain_rvq(model, motion, accelerator=accelerator,
                                               progress=progress)
            opt = torch.optim.AdamW(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
        same_music = (train_windows.music_id * (int(train_windows.start.max()) + 1)
                      + train_windows.start)
        loader = _loader([music, motion, same_music], tc.batch_size, gen)
        pmodel, opt, loader = accelerator.prepare(model, opt, loader)
        val = val_windows.one_per_music() if val_windows is not None else None
        for epoch in track(range(start_epoch, tc.epochs), progress, desc="contrastive training",
                           initial=start_epoch, total=tc.epochs):
            pmodel.train()
            total, n = 0.0, 0
            for m, d, same in loader:
                music_emb, motion_emb = pmodel(m, d)
                loss = info_nce(music_emb, motion_emb, model.logit_scale, same)  # Eq. (1)
                opt.zero_grad(set_to_none=True)
                accelerator.backward(loss)
                opt.step()
                clamp_logit_scale(model.logit_scale)                         # 1/tau in [1, 100]
                total, n = total + loss.item(), n + 1
            if (epoch + 1) % tc.log_every == 0 or epoch + 1 == tc.epochs:
                history["epoch"].append(epoch + 1)
                history["loss"].append(total / max(1, n))
                history["temperature"].append(temperature(model.logit_scale))
                if val is not None:
                    sims = embed_music(model, val) @ embed_motion(model, val).T
                    history["val_recall_at_1"].append(retrieval_metrics(sims).recall_at_1)
            if checkpoint_dir and accelerator.is_main_process:
                save_checkpoint(checkpoint_dir, model, opt, gen, epoch + 1, history)
        model = accelerator.unwrap_model(pmodel).eval()
    return TrainResult(model, history)


# ---- checkpoints (safetensors tensors + JSON for the rest) -----------------------------------

def save_checkpoint(folder, model: ContrastiveModel, optimizer, generator: torch.Generator,
                    epoch: int, history: dict) -> None:
    """Weights, AdamW moments, torch and shuffling RNG states -> safetensors; epoch, optimiser
    hyper-parameters, config and history -> JSON. Both written atomically."""
    os.makedirs(folder, exist_ok=True)
    tensors = {f"model/{k}": v for k, v in model.state_dict().items()}
    opt_state = optimizer.state_dict()
    for pid, st in opt_state["state"].items():
        for name, value in st.items():
            tensors[f"opt/{pid}/{name}"] = torch.as_tensor(value)
    tensors["rng/torch"] = torch.get_rng_state()
    tensors["rng/shuffle"] = generator.get_state()
    save_safetensors(os.path.join(folder, CHECKPOINT_WEIGHTS), tensors)
    atomic_write_text(os.path.join(folder, CHECKPOINT_STATE), json.dumps(
        {"epoch": epoch, "history": history, "config": model.config.to_dict(),
         "param_groups": opt_state["param_groups"]}, indent=1))


def load_checkpoint(folder, model: ContrastiveModel, optimizer, generator: torch.Generator):
    """Restore what ``save_checkpoint`` wrote into ``model``, ``optimizer`` and ``generator``;
    returns ``(epoch, history)``. The checkpoint's config must equal the model's."""
    from safetensors.torch import load_file
    try:
        saved = json.loads(open(os.path.join(folder, CHECKPOINT_STATE)).read())
        tensors = load_file(os.path.join(folder, CHECKPOINT_WEIGHTS))
    except Exception as e:
        raise ModelError(f"{folder}: could not read the training checkpoint "
                         f"({type(e).__name__}: {e})") from None
    if saved["config"] != model.config.to_dict():
        raise ModelError(f"{folder}: checkpoint was trained with another config; expected "
                         f"{model.config.to_dict()}, found {saved['config']}")
    model.load_state_dict({k[len("model/"):]: v for k, v in tensors.items()
                           if k.startswith("model/")})
    state: dict = {}
    for key, value in tensors.items():
        if key.startswith("opt/"):
            _, pid, name = key.split("/", 2)
            state.setdefault(int(pid), {})[name] = value
    optimizer.load_state_dict({"state": state, "param_groups": saved["param_groups"]})
    torch.set_rng_state(tensors["rng/torch"])
    generator.set_state(tensors["rng/shuffle"])
    return int(saved["epoch"]), saved["history"]
