"""The paper profile on one GPU: training speed and memory of both models, sampling time per minute.

    python benchmarks/gpu.py                          # CUDA: writes benchmarks/results/gpu.json
    python benchmarks/gpu.py --device cpu --tiny-smoke --out /tmp/gpu.json   # the code path, CPU

Figures (``Profile.paper()`` sizes and batches, random inputs of the right shapes: speed and
memory do not depend on what the numbers are):

- ``contrastive_train_steps_per_s``, ``contrastive_peak_memory_gb``: InfoNCE steps (both
  encoders forward and backward, AdamW) at the paper's batch;
- ``diffusion_train_steps_per_s``, ``diffusion_peak_memory_gb``: stage-2 steps
  (``mrdlib.diffusion.train.train``: the four losses, Adan, EMA) at the paper's batch; measured
  as the difference of two runs, so the set-up (EMA copy, statistics) cancels;
- ``stage1_network_s_per_music_min``: the contrastive music encoder over the windows of one
  minute of music (the network part of stage 1; the graph search runs on the CPU and is timed
  by ``benchmarks/pipeline.py``);
- ``stage2_network_s_per_music_min``: stage 2's network work for one minute: the fusion once,
  then ``sample_steps`` guided denoiser calls (conditional and unconditional batched) over all
  the half-overlapping windows at once; the DDIM arithmetic and stitching are left out.

Peak memory: ``torch.cuda.max_memory_allocated`` (GB = 1e9 bytes), None on the CPU.
Without a CUDA device it writes ``{"skipped": "no CUDA device"}`` and exits 0 (a stored result
measured on a GPU is kept). ``--tiny-smoke``: the tiny profile's sizes and a few steps, to run the
code path anywhere in seconds (prints, writes only to ``--out``).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")   # before torch loads OpenMP (_machine.py)
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))
from _machine import machine_info, write_result  # noqa: E402

SKIPPED = "no CUDA device"
MUSIC_MINUTE_FRAMES = 60 * 30


def _sync(device):
    import torch
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _reset_peak(device):
    import torch
    if device.type == "cuda":
        torch.cuda.empty_cache()
        torch.cuda.reset_peak_memory_stats(device)


def _peak_gb(device):
    import torch
    return torch.cuda.max_memory_allocated(device) / 1e9 if device.type == "cuda" else None


def _music_input(cm, n, gen):
    """(n, W, 35) features or (n, S) 16 kHz audio, whichever the music encoder reads."""
    import torch

    from mrdlib.audio import SPECTROGRAM_SR
    cfg = cm.config
    if cm.music_input == "spectrogram":
        return 0.1 * torch.randn(n, int(round(cfg.window_s * SPECTROGRAM_SR)), generator=gen)
    return torch.randn(n, cfg.window_frames(), 35, generator=gen)


def contrastive_figures(prof, device, steps: int) -> tuple[dict, object]:
    import torch

    from mrdlib.contrastive import ContrastiveModel, clamp_logit_scale, info_nce
    cfg = prof.contrastive
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(0)
    cm = ContrastiveModel(cfg).to(device)
    B = cfg.train.batch_size
    music = _music_input(cm, B, gen).to(device)
    motion = torch.randn(B, cfg.window_frames(), 151, generator=gen).to(device)
    opt = torch.optim.AdamW(cm.parameters(), lr=cfg.train.lr, weight_decay=cfg.train.weight_decay)

    def step():
        m, d = cm(music, motion)
        loss = info_nce(m, d, cm.logit_scale)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        clamp_logit_scale(cm.logit_scale)

    cm.train()
    step()                                         # warm-up (allocations, kernels)
    _sync(device)
    _reset_peak(device)
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    _sync(device)
    dt = time.perf_counter() - t0
    figures = {"contrastive_train_steps_per_s": steps / dt,
               "contrastive_peak_memory_gb": _peak_gb(device),
               "contrastive_batch": B}
    # stage 1's network part: the music windows of one minute (hop = the graph's clips: the
    # window here, the coarsest choice; finer hops scale it linearly)
    cm.eval()
    n = max(1, MUSIC_MINUTE_FRAMES // cfg.window_frames())
    windows = _music_input(cm, n, gen).to(device)
    with torch.no_grad():
        cm.music_encoder(windows)
        _sync(device)
        t0 = time.perf_counter()
        cm.music_encoder(windows)
        _sync(device)
    figures["stage1_network_s_per_music_min"] = time.perf_counter() - t0
    figures["stage1_windows_per_music_min"] = n
    return figures, cm


def _diffusion_model(prof, cm, device):
    import numpy as np
    import torch

    from mrdlib.course.zoo import diffusion_config
    from mrdlib.diffusion.model import seeded_model
    from mrdlib.motion import MotionNormalizer
    cfg = diffusion_config(prof, cm, prof.diffusion.window)
    rng = np.random.default_rng(0)
    norm = MotionNormalizer().fit(rng.normal(size=(512, 151)).astype(np.float32))
    model = seeded_model(0, cfg, norm, music_mean=np.zeros(35), music_std=np.ones(35))
    encoder = cm.motion_encoder
    model.attach(encoder, None)
    return model.to(device), torch.Generator().manual_seed(1)


def _training_data(model, cm, n, gen):
    import torch

    from mrdlib.diffusion.train import TrainingData
    cfg = model.cfg
    W, K = cfg.window, cfg.fusion.n_candidates
    device = next(model.parameters()).device
    with torch.no_grad():
        cand = torch.randn(n * K, W, 151, generator=gen).to(device)
        tok = cm.motion_encoder.encode_tokens(cand).cpu()
    return TrainingData(torch.rand(n, W, 151, generator=gen) * 2 - 1,
                        torch.randn(n, W, 35, generator=gen), torch.rand(n, W, 3, generator=gen),
                        tok.reshape(n, K, tok.shape[1], tok.shape[2]),
                        torch.randn(n, cfg.fusion.emb_dim, generator=gen))


def diffusion_figures(prof, cm, device, steps: int) -> dict:
    import torch

    from mrdlib.diffusion.sample import guided_x0
    from mrdlib.diffusion.train import train
    model, gen = _diffusion_model(prof, cm, device)
    tcfg = prof.diffusion_train
    data = _training_data(model, cm, 2 * tcfg.batch_size, gen)
    accelerator = None
    if device.type == "cuda":
        from accelerate import Accelerator
        accelerator = Accelerator()
    times = []
    for n in (1, 1 + steps):
        run = dataclasses.replace(tcfg, steps=n, epochs=None, checkpoint_every=0)
        fresh, _ = _diffusion_model(prof, cm, device)
        _sync(device)
        _reset_peak(device)
        t0 = time.perf_counter()
        train(fresh, data, run, accelerator=accelerator, progress=False)
        _sync(device)
        times.append(time.perf_counter() - t0)
    figures = {"diffusion_train_steps_per_s": steps / max(times[1] - times[0], 1e-9),
               "diffusion_peak_memory_gb": _peak_gb(device),
               "diffusion_batch": tcfg.batch_size}
    # stage 2's network work for one minute of music: all half-overlapping windows at once
    cfg = model.cfg
    W = cfg.window
    n = max(1, -(-(MUSIC_MINUTE_FRAMES - W) // (W // 2)) + 1)
    eval_data = _training_data(model, cm, n, gen)
    conds = {k: None if v is None else v.to(device)
             for k, v in eval_data.conds(torch.arange(n)).items()}
    from mrdlib.diffusion.refine import condition_pair
    model.eval()
    x = torch.randn(n, W, 151, generator=gen).to(device)
    ts = torch.linspace(cfg.n_train_steps - 1, 0, cfg.sample_steps).long()

    def sample():
        cond, uncond = condition_pair(model, conds)
        y = x
        for t in ts:
            y = guided_x0(model.predict_x0, y, torch.full((n,), int(t), device=device), cond,
                          uncond, cfg.guidance)
        return y

    with torch.no_grad():
        sample()
        _sync(device)
        _reset_peak(device)
        t0 = time.perf_counter()
        sample()
        _sync(device)
    figures.update({"stage2_network_s_per_music_min": time.perf_counter() - t0,
                    "stage2_windows_per_music_min": n, "stage2_sample_steps": cfg.sample_steps,
                    "stage2_peak_memory_gb": _peak_gb(device)})
    return figures


def smoke_profile():
    """The tiny profile's sizes with small batches (the code path in seconds on a CPU)."""
    from mrdlib.profiles import Profile
    tiny = Profile.tiny()
    contrastive = tiny.contrastive.replace(train={"batch_size": 8})
    train = dataclasses.replace(tiny.diffusion_train, batch_size=4, ema_update_after=0)
    diffusion = dataclasses.replace(tiny.diffusion, sample_steps=2)
    return tiny.replace(contrastive=contrastive, diffusion_train=train, diffusion=diffusion)


def measure(device_name: str, tiny_smoke: bool, steps: int) -> dict:
    import torch

    from mrdlib.profiles import Profile
    device = torch.device(device_name)
    prof = smoke_profile() if tiny_smoke else Profile.paper()
    figures = {"profile": "tiny-smoke" if tiny_smoke else prof.name, "device": str(device),
               "timed_steps": steps}
    if device.type == "cuda":
        figures["gpu"] = torch.cuda.get_device_name(device)
    c, cm = contrastive_figures(prof, device, steps)
    figures.update(c)
    figures.update(diffusion_figures(prof, cm, device, steps))
    return figures


def _stored_is_measured(path: str) -> bool:
    try:
        with open(path) as fh:
            return "skipped" not in json.load(fh)
    except (OSError, ValueError):
        return False


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default=None, help="torch device (default: cuda; skip without)")
    p.add_argument("--tiny-smoke", action="store_true",
                   help="tiny sizes, a few steps: the code path, not the figures")
    p.add_argument("--steps", type=int, default=None, help="timed steps (default 20; smoke 2)")
    p.add_argument("--out", default=None, help="write the JSON here instead of benchmarks/results")
    args = p.parse_args(argv)
    import torch
    steps = args.steps or (2 if args.tiny_smoke else 20)
    stored = os.path.join(HERE, "results", "gpu.json")
    device = args.device or "cuda"
    if device.startswith("cuda") and not torch.cuda.is_available():
        figures = {"skipped": SKIPPED}
        if args.out:
            _write(args.out, figures)
        elif _stored_is_measured(stored):
            print(f"{SKIPPED}: kept the GPU figures in {stored}")
            return 0
        else:
            write_result("gpu", figures)
        print(f"{SKIPPED}: skipped")
        return 0
    figures = measure(device, args.tiny_smoke, steps)
    print(json.dumps(figures, indent=2))
    if args.out:
        _write(args.out, figures)
    elif not args.tiny_smoke:
        print("wrote", write_result("gpu", figures))
    return 0


def _write(path: str, figures: dict) -> None:
    from mrdlib.io_utils import atomic_write_text
    atomic_write_text(path, json.dumps({**figures, "machine": machine_info()}, indent=2) + "\n")


if __name__ == "__main__":
    raise SystemExit(main())
