"""Stage 2 (diffusion refinement): training and refinement speed, long-form seams, and quality of
stage 1, stage 2 and the diffusion-only baseline on held-out synthetic songs.

    python benchmarks/diffusion.py        -> benchmarks/results/diffusion.json

Figures (all measured here, one torch thread):

- ``train_seconds``: the tiny zoo model's training (data preparation +
  ``Profile.tiny().diffusion_train`` steps), what notebook 07 pays on a clean machine;
  ``train_seconds_bench``: each benchmark model (``BENCH_STEPS`` steps, the same budget for the
  retrieval model and the baseline).
- ``refine_seconds_60s``: ``refine`` of a 60-s synthetic song (stage-1 output given; music
  features, stage 1 and candidate fitting done before the clock starts), tiny sizes, CPU.
- ``seam_ratio``: the graph issue's measure (``mrdlib.smoothing.seam_roughness``: joint velocity
  change at seams over the 99th percentile inside) on the long-form output, seams at both ends of
  every crossfaded window overlap; ``seam_ratio_stage1``: stage 1's own seams on the same songs.
- On the test split (graph built on the train split), the evaluation protocol's metrics
  (mrdlib.metrics) against the ground-truth pool of all synthetic dances (bailando protocol,
  30 fps output upsampled to 60 for FID): ``fid_k_*``, ``fid_g_*``, ``bas_*``, ``pfc_*`` for
  ``stage1``, ``stage2`` (retrieval as condition, pure-noise start, the paper's setting),
  ``stage2_sdedit`` (retrieval also as a partially noised start: the course's setting
  ``SDEDIT``), ``diffusion_only`` (same model and budget, candidates dropped in training and
  inference), ``ground_truth``. Every diffusion row gets the same temporal low-pass (``SMOOTH``).
"""
from __future__ import annotations

import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

from _machine import write_result  # noqa: E402

BENCH_STEPS = int(os.environ.get("MRD_BENCH_DIFFUSION_STEPS", "1200"))
SDEDIT = {"strength": 0.08, "guidance": 1.0}   # the course stage 2 (Profile.tiny().refine)
SDEDIT_STRENGTH = SDEDIT["strength"]
SMOOTH = {"smooth_frames": 2.0}                # the same low-pass for every diffusion row
SEED = 0


def _timed(fn, *a, **k):
    t = time.perf_counter()
    out = fn(*a, **k)
    return out, time.perf_counter() - t


def _bas(motion, feats) -> float:
    from mrdlib.metrics import beat_align_score
    beats = np.flatnonzero(feats[:, -1] > 0.5) / 30.0
    return float(beat_align_score(motion.joints(), beats, 30))


def _seams(n_frames: int, window: int) -> np.ndarray:
    from mrdlib.diffusion.longform import seam_frames
    return seam_frames(n_frames, window)


def main() -> int:
    import torch
    torch.set_num_threads(1)
    from mrdlib import audio
    from mrdlib.course import zoo
    from mrdlib.course.zoo import diffusion
    from mrdlib.data import synth
    from mrdlib.diffusion import refine
    from mrdlib.graph.smoothing import SmoothingConfig, seam_roughness
    from mrdlib.graph.stage1 import Embedder, build_graph, stage1
    from mrdlib.metrics import pfc, quality_metrics

    figures = {"load_average_at_start": list(os.getloadavg()), "bench_steps": BENCH_STEPS,
               "sdedit_strength": SDEDIT_STRENGTH}
    from mrdlib.contrastive import ContrastiveConfig
    # the tiny contrastive model trained on one thread (faster on the shared 2-core machine)
    cm = zoo.contrastive("tiny", config=ContrastiveConfig.tiny().replace(train={"threads": 1}),
                         progress=False)
    tiny = diffusion("tiny", progress=False, contrastive_model=cm)
    figures["train_seconds"] = tiny.meta.get("train_seconds")
    figures["train_steps_tiny"] = len(tiny.meta.get("history", []))
    t0 = time.perf_counter()
    model = diffusion("tiny", steps=BENCH_STEPS, progress=False, contrastive_model=cm)
    base = diffusion("tiny", steps=BENCH_STEPS, retrieval=False, progress=False,
                     contrastive_model=cm)
    figures["train_seconds_bench"] = {"retrieval": model.meta.get("train_seconds"),
                                      "diffusion_only": base.meta.get("train_seconds")}
    figures["final_loss_bench"] = {
        "retrieval": float(np.mean([h["total"] for h in model.meta["history"][-50:]])),
        "diffusion_only": float(np.mean([h["total"] for h in base.meta["history"][-50:]]))}
    print("models ready", round(time.perf_counter() - t0, 1), "s", flush=True)

    prof = __import__("mrdlib").profiles.get("tiny")
    ds = synth.make_dataset(prof.n_synth_songs, prof.synth_seconds, prof.seed)
    emb = Embedder.from_contrastive(cm)
    graph = build_graph(list(ds.split("train")), emb)
    W = model.cfg.window
    blend = SmoothingConfig().blend_frames(30)

    # -- 60 s of music ---------------------------------------------------------------------------
    song = synth.make_song("HO", 60.0, 11, sr=22050)
    feats = audio.music_features(song.audio, song.sr)
    s1 = stage1(feats, graph, emb)
    cands = s1.candidate_motion(graph)
    out, t_ref = _timed(refine, s1.motion_mg, feats, cands, model, seed=SEED)
    figures["refine_seconds_60s"] = t_ref
    figures["refine_frames_60s"] = len(out)
    seam_s2 = [seam_roughness(out.joints(), _seams(len(out), W), blend).ratio_mean]
    seam_s1 = [seam_roughness(s1.motion_mg.joints(), s1.stitch.seams, blend).ratio_mean]

    # -- held-out songs ----------------------------------------------------------------------------
    runs = {"stage1": [], "stage2": [], "stage2_sdedit": [], "diffusion_only": [],
            "ground_truth": []}
    bas = {k: [] for k in runs}
    dist_to_mg = {"stage2": [], "stage2_sdedit": [], "diffusion_only": []}
    t_songs = time.perf_counter()
    for i, it in enumerate(ds.split("test")):
        f = audio.music_features(it.audio, it.sr)
        r1 = stage1(f, graph, emb)
        c = r1.candidate_motion(graph)
        outs = {"stage1": r1.motion_mg,
                "ground_truth": it.motion.crop(0, min(len(it.motion), len(f))),
                "stage2": refine(r1.motion_mg, f, c, model, seed=SEED + i, **SMOOTH),
                "stage2_sdedit": refine(r1.motion_mg, f, c, model, seed=SEED + i, **SDEDIT,
                                        **SMOOTH),
                "diffusion_only": refine(r1.motion_mg, f, None, base, seed=SEED + i,
                                         use_retrieval=False, **SMOOTH)}
        for k, mo in outs.items():
            runs[k].append(mo.joints())
            bas[k].append(_bas(mo, f))
        for k in dist_to_mg:
            dist_to_mg[k].append(float(np.linalg.norm(outs[k].joints() - r1.motion_mg.joints(),
                                                      axis=-1).mean()))
        seam_s2.append(seam_roughness(outs["stage2"].joints(), _seams(len(f), W), blend).ratio_mean)
        seam_s1.append(seam_roughness(r1.motion_mg.joints(), r1.stitch.seams, blend).ratio_mean)
    figures["eval_seconds"] = time.perf_counter() - t_songs
    figures["n_test_songs"] = len(runs["stage1"])
    figures["seam_ratio"] = float(np.nanmean(seam_s2))
    figures["seam_ratio_stage1"] = float(np.nanmean(seam_s1))

    pool = [it.motion.joints() for it in ds]
    for k, seqs in runs.items():
        up = [_upsample(j) for j in seqs]
        q = quality_metrics(up, [_upsample(p) for p in pool], fps=60)
        figures[f"fid_k_{k}"], figures[f"fid_g_{k}"] = q["FID_k"], q["FID_g"]
        figures[f"div_k_{k}"], figures[f"div_g_{k}"] = q["Div_k"], q["Div_g"]
        figures[f"bas_{k}"] = float(np.mean(bas[k]))
        figures[f"pfc_{k}"] = float(np.mean([pfc(j, fps=30) for j in seqs]))
    for k, v in dist_to_mg.items():
        figures[f"mean_joint_distance_to_motion_mg_{k}"] = float(np.mean(v))
    figures["retrieval_beats_diffusion_only"] = {
        "fid_k": figures["fid_k_stage2"] < figures["fid_k_diffusion_only"],
        "pfc": figures["pfc_stage2"] < figures["pfc_diffusion_only"]}
    figures["load_average_at_end"] = list(os.getloadavg())
    path = write_result("diffusion", figures)
    print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in figures.items()})
    print("wrote", path)
    return 0


def _upsample(joints: np.ndarray) -> np.ndarray:
    """30 -> 60 fps by linear interpolation of joint positions.

    The evaluation protocol upsamples first.
    """
    T = len(joints)
    t = np.arange(2 * T - 1) / 2
    i0 = np.floor(t).astype(int)
    i1 = np.minimum(i0 + 1, T - 1)
    w = (t - i0)[:, None, None]
    return joints[i0] * (1 - w) + joints[i1] * w


if __name__ == "__main__":
    raise SystemExit(main())
