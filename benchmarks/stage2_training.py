"""How good the course diffusion model gets per minute of CPU training: the stage-2 metrics on the
32 held-out synthetic songs of ``_heldout.py`` at checkpoints of one training run (the course
recipe, ``Profile.tiny()``, resumed from checkpoint to checkpoint, so the curve is one run).

    python benchmarks/stage2_training.py   -> benchmarks/results/stage2_training.json (+ .png)

Per checkpoint: ``steps``; ``minutes`` (cumulative CPU time of training, all threads) and
``wall_minutes`` (both stretch on a shared machine, so the plot's axis is the step count;
``benchmarks/diffusion.py`` times the course model's 400 steps alone); the final loss; and the
``course`` / ``from_noise`` metrics (FID_k, FID_g, BAS, PFC). Stage 1's metrics are the
reference line. The course model's ``profiles.COURSE_TRAIN_STEPS`` was read from this curve.
The run trains on one thread (the course model on the profile's two), so its weights are the
same recipe's, not bit-identical to the course model's. ``size_curve``: the same metrics against
the denoiser's size (``SIZES``) at the course budget of 400 steps.
"""
from __future__ import annotations

import dataclasses
import os
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")   # before torch loads OpenMP (_machine.py)
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

from _heldout import held_out, refine_all, score  # noqa: E402
from _machine import write_result  # noqa: E402

CHECKPOINTS = (50, 100, 200, 400, 800, 1200)


def main() -> int:
    import torch
    torch.set_num_threads(1)
    from mrdlib import profiles
    from mrdlib.course import zoo
    from mrdlib.diffusion.data import contrastive_music_embedder, training_data
    from mrdlib.diffusion.model import seeded_model
    from mrdlib.diffusion.train import train

    prof = profiles.Profile.tiny()
    course = prof.refine.options()
    from_noise = profiles.Profile.paper().refine.options()
    cm = zoo.contrastive(prof, progress=False)
    cdata = zoo.contrastive_data(prof)
    cfg = zoo.diffusion_config(prof, cm, cdata.train.window)
    held = held_out(prof, cm)
    stage1 = score([s.stage1.motion_mg.joints() for s in held.songs], held)
    t0 = time.process_time()
    data, norm, mu, sd = training_data(cdata.train, cm, cfg.fusion.n_candidates)
    prep_minutes = (time.process_time() - t0) / 60
    model = seeded_model(prof.diffusion_train.seed, cfg, norm, music_mean=mu, music_std=sd)
    model.attach(cm.motion_encoder, contrastive_music_embedder(cm))
    curve, minutes, wall = [], prep_minutes, 0.0
    with tempfile.TemporaryDirectory() as out_dir:
        for steps in CHECKPOINTS:
            # one thread: two OpenMP threads on a shared 2-core machine stall at every barrier
            # (measured: 100 steps took 8 CPU-minutes beside a busy process instead of 0.2)
            tcfg = dataclasses.replace(prof.diffusion_train, steps=steps, threads=1)
            t, w = time.process_time(), time.perf_counter()
            result = train(model, data, tcfg, out_dir=out_dir, resume=True, progress=False)
            minutes += (time.process_time() - t) / 60
            wall += (time.perf_counter() - w) / 60
            ema = result.model
            point = {"steps": steps, "minutes": minutes, "wall_minutes": wall,
                     "loss": float(np.mean([h["total"] for h in result.history[-50:]])),
                     "course": score(refine_all(ema, held, course), held),
                     "from_noise": score(refine_all(ema, held, from_noise), held)}
            curve.append(point)
            print(steps, round(minutes, 2), {k: round(v, 3) for k, v in point["course"].items()},
                  {k: round(v, 3) for k, v in point["from_noise"].items()}, flush=True)
    figures = {"checkpoints": list(CHECKPOINTS), "course_train_steps": prof.diffusion_train.steps,
               "data_minutes": prep_minutes, "stage1": stage1, "curve": curve,
               "size_curve": size_curve(prof, cfg, data, norm, mu, sd, cm, held, course,
                                        from_noise)}
    path = write_result("stage2_training", figures)
    _plot(figures, path[:-5] + ".png")
    print("wrote", path)
    return 0


#: Denoiser sizes of the size curve (the course model is ``d64``), each trained with the course
#: recipe's 400 steps.
SIZES = {"d32": {"d": 32, "ff": 64}, "d64": {}, "d128": {"d": 128, "ff": 256},
         "d128_4layers": {"d": 128, "ff": 256, "layers": 4}}


def size_curve(prof, cfg, data, norm, mu, sd, cm, held, course, from_noise) -> list:
    """Stage 2's metrics against the denoiser's size at the course budget (400 steps, one
    thread): name, parameters, training CPU-minutes, course and from-noise scores."""
    from mrdlib.diffusion.data import contrastive_music_embedder
    from mrdlib.diffusion.model import seeded_model
    from mrdlib.diffusion.train import train
    out = []
    for name, change in SIZES.items():
        width = change.get("d", cfg.denoiser.d)           # the fusion's tokens are as wide
        sized = dataclasses.replace(cfg, denoiser=dataclasses.replace(cfg.denoiser, **change),
                                    fusion=dataclasses.replace(cfg.fusion, d=width))
        model = seeded_model(prof.diffusion_train.seed, sized, norm, music_mean=mu, music_std=sd)
        n_params = sum(p.numel() for p in model.parameters())
        tcfg = dataclasses.replace(prof.diffusion_train, threads=1)
        t = time.process_time()
        ema = train(model, data, tcfg, progress=False).model
        minutes = (time.process_time() - t) / 60
        ema.attach(cm.motion_encoder, contrastive_music_embedder(cm))
        point = {"name": name, "parameters": int(n_params), "minutes": minutes,
                 "course": score(refine_all(ema, held, course), held),
                 "from_noise": score(refine_all(ema, held, from_noise), held)}
        out.append(point)
        print(name, n_params, round(minutes, 2), round(point["course"]["fid_k"], 2),
              round(point["from_noise"]["fid_k"], 2), flush=True)
    return out


def replot(json_path: str) -> None:
    """Redraw the PNG from a stored JSON (``python -c "import stage2_training as s;
    s.replot('results/stage2_training.json')"`` from ``benchmarks/``)."""
    import json
    _plot(json.load(open(json_path)), json_path[:-5] + ".png")


def _plot(figures: dict, png: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    curve = figures["curve"]
    mins = [p["steps"] for p in curve]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), dpi=120)
    for ax, key, label in zip(axes, ("fid_k", "bas", "pfc"), ("FID_k (lower is better)",
                                                              "BAS (higher is better)",
                                                              "PFC (lower is better)")):
        ax.plot(mins, [p["course"][key] for p in curve], "o-", color="#1b6ca8",
                label="stage 2, course setting")
        ax.plot(mins, [p["from_noise"][key] for p in curve], "s--", color="#c0392b",
                label="stage 2 from noise")
        ax.axhline(figures["stage1"][key], color="#555", lw=1.5, ls=":", label="stage 1")
        ax.set_xlabel("training steps (400 = 0.6 min on 2 quiet cores)")
        ax.set_xscale("log")
        ax.set_title(label, fontsize=11)
        if key != "bas":
            ax.set_yscale("log")
    axes[0].legend(fontsize=9)
    fig.tight_layout()
    fig.savefig(png)


if __name__ == "__main__":
    raise SystemExit(main())
