"""Stage 2 (diffusion refinement): quality of stage 1, stage 2 and the diffusion-only baseline on
32 held-out synthetic songs, the condition ablation, long-form seams and refinement speed.

    python benchmarks/diffusion.py        -> benchmarks/results/diffusion.json

Models: the course models themselves (``zoo.contrastive("tiny")``, ``zoo.diffusion("tiny")``,
cached in ``$MRD_CACHE``), the diffusion-only baseline (same recipe and budget, candidates always
dropped) and a plain-concatenation fusion (``FusionConfig.layers = 0``: the condition tokens are
concatenated with no pairwise attention), same recipe and budget.

Two inference settings, every row with the same seeds:
- ``course``: ``Profile.tiny().refine`` (SDEdit from motion_mg at t_s = 3 of T = 1000, DDIM steps
  3, 0, guidance 3 at every step), chosen from ``course_setting_sweep`` (the same model at other
  start steps t_s, step counts and guidance weights);
- ``from_noise``: ``Profile.paper().refine`` (pure noise, the model's 10 DDIM steps, guidance 2
  ramped from 0; the retrieval enters only as a condition), as the paper generates.

Keys: ``{fid_k,fid_g,div_k,div_g,bas,pfc}_{stage1,stage2,stage2_from_noise,diffusion_only,
ground_truth}`` (``stage2`` = the course setting; ``diffusion_only`` from noise);
``condition_change_m``: condition -> mean joint distance (m) between the course output and the
output with that condition nulled; ``ablation``: {setting: {row: metrics + change_m}};
``train_minutes_course_model``; ``seam_ratio`` / ``seam_ratio_stage1``; ``refine_seconds_60s``;
``targets``: each target of the stage-2 issue and whether it holds.
"""
from __future__ import annotations

import dataclasses
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")   # before torch loads OpenMP (_machine.py)
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

from _heldout import held_out, mean_distance, refine_all, score  # noqa: E402
from _machine import write_result  # noqa: E402

#: (t_s, DDIM steps, guidance w) of the course-setting sweep (SDEdit from motion_mg, eta 0).
SWEEP = ((3, 2, 2.0), (3, 2, 3.0), (5, 2, 3.0), (8, 2, 3.0), (8, 3, 2.0), (8, 3, 3.0),
         (8, 3, 4.0), (12, 3, 3.0), (30, 3, 3.0))
ABLATION_ROWS = ("full", "no_music", "no_beats", "no_candidates", "no_music_emb",
                 "concat_fusion")


def main() -> int:
    import torch
    torch.set_num_threads(1)
    from mrdlib import audio, profiles
    from mrdlib.course import zoo
    from mrdlib.data import synth
    from mrdlib.diffusion import refine
    from mrdlib.diffusion.fusion import CONDITIONS
    from mrdlib.diffusion.longform import seam_frames
    from mrdlib.graph.smoothing import SmoothingConfig, seam_roughness
    from mrdlib.graph.stage1 import stage1

    prof = profiles.Profile.tiny()
    course = prof.refine.options()
    from_noise = profiles.Profile.paper().refine.options()
    figures = {"load_average_at_start": list(os.getloadavg()),
               "course_setting": course, "from_noise_setting": from_noise}
    cm = zoo.contrastive(prof, progress=False)
    model = zoo.diffusion(prof, progress=False, contrastive_model=cm)
    base = zoo.diffusion(prof, retrieval=False, progress=False, contrastive_model=cm)
    concat_cfg = dataclasses.replace(prof.diffusion,
                                     fusion=dataclasses.replace(prof.diffusion.fusion, layers=0))
    concat = zoo.diffusion(prof, config=concat_cfg, progress=False, contrastive_model=cm)
    figures["train_minutes_course_model"] = model.meta["train_seconds"] / 60
    figures["train_steps_course_model"] = len(model.meta["history"])
    figures["train_minutes"] = {"diffusion_only": base.meta["train_seconds"] / 60,
                                "concat_fusion": concat.meta["train_seconds"] / 60}
    figures["final_loss"] = {name: float(np.mean([h["total"] for h in m.meta["history"][-50:]]))
                             for name, m in (("course", model), ("diffusion_only", base),
                                             ("concat_fusion", concat))}

    held = held_out(prof, cm)
    figures["n_test_songs"] = len(held.songs)
    t0 = time.perf_counter()
    runs = {"stage1": [s.stage1.motion_mg.joints() for s in held.songs],
            "ground_truth": [s.item.motion.joints()[:len(s.features)] for s in held.songs],
            "stage2": refine_all(model, held, course),
            "stage2_from_noise": refine_all(model, held, from_noise),
            "diffusion_only": refine_all(base, held, from_noise, retrieval=False)}
    for row, seqs in runs.items():
        for k, v in score(seqs, held).items():
            figures[f"{k}_{row}"] = v
    figures["mean_joint_distance_to_motion_mg"] = {
        row: mean_distance(runs[row], runs["stage1"])
        for row in ("stage2", "stage2_from_noise", "diffusion_only")}

    # -- the course setting, chosen from a sweep of the same model -----------------------------
    T = model.cfg.n_train_steps
    figures["course_setting_sweep"] = [
        {"t_start": ts, "steps": n, "guidance": w,
         **score(refine_all(model, held, {"strength": ts / (T - 1), "steps": n, "guidance": w,
                                          "guidance_start": w, "eta": 0.0,
                                          "plant_feet": course["plant_feet"]}), held)}
        for ts, n, w in SWEEP]

    # -- the condition ablation (inference-time nulls; the concatenation model is retrained) ----
    ablation = {}
    for setting, options in (("course", course), ("from_noise", from_noise)):
        full = runs["stage2"] if setting == "course" else runs["stage2_from_noise"]
        rows = {}
        for row in ABLATION_ROWS:
            if row == "full":
                seqs = full
            elif row == "concat_fusion":
                seqs = refine_all(concat, held, options)
            else:
                seqs = refine_all(model, held, {**options, "nulled": (row[3:],)})
            rows[row] = {**score(seqs, held), "change_m": mean_distance(seqs, full)}
        ablation[setting] = rows
    figures["ablation"] = ablation
    figures["condition_change_m"] = {c: ablation["course"][f"no_{c}"]["change_m"]
                                     for c in CONDITIONS}
    figures["eval_seconds"] = time.perf_counter() - t0

    # -- long form: seams and speed on 60 s ---------------------------------------------------
    W, blend = model.cfg.window, SmoothingConfig().blend_frames(30)
    song = synth.make_song("HO", 60.0, 11, sr=22050)
    feats = audio.music_features(song.audio, song.sr)
    s1 = stage1(feats, held.graph, held.embedder, config=prof.stage1)
    cands = s1.candidate_motion(held.graph)
    t = time.perf_counter()
    out = refine(s1.motion_mg, feats, cands, model, seed=0, progress=False, **course)
    figures["refine_seconds_60s"] = time.perf_counter() - t
    seam2 = [seam_roughness(out.joints(), seam_frames(len(out), W), blend).ratio_mean]
    seam1 = [seam_roughness(s1.motion_mg.joints(), s1.stitch.seams, blend).ratio_mean]
    for s, j in zip(held.songs, runs["stage2"]):
        seam2.append(seam_roughness(j, seam_frames(len(j), W), blend).ratio_mean)
        seam1.append(seam_roughness(s.stage1.motion_mg.joints(), s.stage1.stitch.seams,
                                    blend).ratio_mean)
    figures["seam_ratio"] = float(np.nanmean(seam2))
    figures["seam_ratio_stage1"] = float(np.nanmean(seam1))

    f = figures
    figures["targets"] = {
        "course_fid_k_below_stage1": f["fid_k_stage2"] < f["fid_k_stage1"],
        "course_pfc_no_worse_than_stage1": f["pfc_stage2"] <= f["pfc_stage1"],
        "course_bas_at_least_0.95_stage1": f["bas_stage2"] >= 0.95 * f["bas_stage1"],
        "from_noise_fid_k_below_diffusion_only":
            f["fid_k_stage2_from_noise"] < f["fid_k_diffusion_only"],
        "from_noise_fid_g_below_diffusion_only":
            f["fid_g_stage2_from_noise"] < f["fid_g_diffusion_only"],
        "from_noise_pfc_below_diffusion_only":
            f["pfc_stage2_from_noise"] < f["pfc_diffusion_only"],
        "seams_at_least_as_smooth_as_stage1": f["seam_ratio"] <= f["seam_ratio_stage1"],
        "every_condition_moves_the_course_output":
            min(f["condition_change_m"].values()) > 0}
    figures["load_average_at_end"] = list(os.getloadavg())
    path = write_result("diffusion", figures)
    print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in figures.items()
           if k != "ablation"})
    print("wrote", path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
