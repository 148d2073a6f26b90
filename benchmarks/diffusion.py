"""Stage 2 (diffusion refinement) against what it must beat, with noise bands: 32 held-out
synthetic songs, every trained row with three training seeds.

    python benchmarks/diffusion.py        -> benchmarks/results/diffusion.json

Models: the shipped course models (seed 0: ``zoo.diffusion("tiny")``, the diffusion-only baseline
and the concatenation-fusion ablation) and the same recipes with training seeds 1 and 2 (trained
into ``$MRD_CACHE`` on the first run, about a minute each on 2 cores). One more model, the course
recipe with the other candidate rule (``training_data(exclude="dance")``: the other dancer of the
same music may be a training candidate), measures whether that rule informs more
(``informativeness``).

Inference settings:
- ``course``: ``Profile.tiny().refine`` (SDEdit from motion_mg at a small start step t_s, a few
  deterministic DDIM steps, guidance at every step, feet planted by IK afterwards), chosen on the
  course world's **validation** songs (``course_setting_sweep``), never on the test songs;
- ``from_noise``: ``Profile.paper().refine`` (pure noise, 10 DDIM steps, guidance 2 ramped from
  0; the retrieval enters only as a condition), as the paper generates.

Keys:
- ``rows``: name -> ``{fid_k, fid_k_seeds, fid_g, div_k, bas, pfc, change_mm}`` (means over the
  seeds; ``change_mm``: mean joint distance to stage 1). Rows: ``ground_truth``, ``stage1``,
  ``stage1_ik`` (stage 1 with the IK foot clean-up, no network), ``wiener_ik`` (the course
  setting with the network's output set to 0: the preconditioner's linear denoiser and the IK),
  ``stage2`` (the course setting), ``stage2_mismatched`` (another song's music, beats and
  candidates), ``stage2_no_<condition>``, ``stage2_from_noise``,
  ``stage2_from_noise_no_candidates``, ``diffusion_only`` (from noise), ``concat_fusion``
  (course setting).
- ``fid_k_band``: the half-width of the 95% band of a FID_k difference between two rows on these
  songs (per-song swap test, ``_heldout.fid_k_band``; the largest of the pairs in
  ``fid_k_bands``, each target is read with its own pair's); a difference inside it is a tie.
- ``informativeness``: held-out reconstruction error of x0 (normalised space) at each noise
  level with the window's own candidates, with none, with another song's, and with another
  song's four conditions (``mrdlib.diffusion.diagnostics``), for the course model and the
  other-rule model, candidates from the training windows or from the other dancer; ``oracle``:
  how far a candidate's pose is from its target, beside the mean pose.
- ``course_setting_sweep`` (on validation), ``ablation`` ({setting: {row: metrics +
  change_m}}, seed 0), ``condition_change_m``, ``seam_ratio`` / ``seam_ratio_stage1``,
  ``refine_seconds_60s``, ``train_minutes``, ``targets`` (the stage-2 issue's four, each beyond
  the band).

Reproduction: the seed-0 rows use the shipped models and agree on another CPU to about the
printed digits; the seed-1/2 models are trained on the machine that runs this, so their rows move
within the seed spread there. Times depend on the machine and its load.
"""
from __future__ import annotations

import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")   # before torch loads OpenMP (_machine.py)
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

from _heldout import (  # noqa: E402
    NetworkSilenced,
    fid_k_band,
    held_out,
    ik_only,
    mean_distance,
    other_song,
    refine_all,
    score,
)
from _machine import write_result  # noqa: E402

SEEDS = (0, 1, 2)
#: (t_s, DDIM steps, guidance w) of the course-setting sweep (SDEdit from motion_mg, eta 0).
SWEEP = ((3, 2, 3.0), (10, 2, 1.0), (10, 2, 3.0), (30, 2, 1.0), (30, 2, 3.0), (30, 3, 2.0),
         (60, 3, 1.0), (60, 3, 2.0), (100, 3, 1.0), (100, 4, 2.0), (200, 4, 1.0))
NOISE_LEVELS = (1, 3, 10, 30, 60, 100, 200, 400, 700, 999)

def summarise(per_seed: list, reference: list | None = None) -> dict:
    """Rows of one method over seeds ([(metrics, joints)]) -> the mean metrics and FID_k per seed
    (``change_mm`` to ``reference``: mean joint distance in mm)."""
    m = {k: float(np.mean([s[k] for s, _ in per_seed]))
         for k in ("fid_k", "fid_g", "div_k", "div_g", "bas", "pfc")}
    m["fid_k_seeds"] = [float(s["fid_k"]) for s, _ in per_seed]
    if reference is not None:
        m["change_mm"] = 1000 * float(np.mean([mean_distance(j, reference)
                                               for _, j in per_seed]))
    return m


def informativeness(windows, cm, model, candidates_from: str) -> dict:
    """Reconstruction errors by noise level on the validation windows (``validation_windows``:
    both dancers of each song). ``candidates_from``: "training" (the top-k training windows for
    each window's music, as stage 1 finds them for held-out music) or "other_dancer" (retrieval
    within the split, own dance excluded: mostly the other dancer of the same music, the best
    case)."""
    from mrdlib.diffusion.data import training_data
    from mrdlib.diffusion.diagnostics import reconstruction_errors
    val, train_windows = windows
    kw = {"bank": train_windows} if candidates_from == "training" else {"exclude": "dance"}
    data, *_ = training_data(val, cm, model.cfg.fusion.n_candidates,
                             normalizer=model.normalizer, **kw)
    return reconstruction_errors(model, data, NOISE_LEVELS, song=np.asarray(val.music_id))


def validation_windows(prof):
    """(validation windows of the course world, both dancers of each song; training windows)."""
    from mrdlib.course import zoo
    from mrdlib.data.windows import paired_windows
    world = zoo.course_world(prof)
    val = paired_windows(world.split("val"), prof.contrastive.window_s,
                         prof.contrastive.window_s)
    return val, zoo.contrastive_data(prof).train


def candidate_oracle(windows, cm, normalizer) -> dict:
    """How close a candidate's pose is to its target (mean squared difference, normalised
    space) on the validation windows: the best training-window candidate, the other dancer of
    the same music at the same time, and, for scale, the mean pose (predicting 0 change)."""
    from mrdlib.contrastive import embed_motion, retrieve
    from mrdlib.diffusion.data import contrastive_music_embedder
    val, train_windows = windows
    x = np.asarray(normalizer.transform(np.asarray(val.motion, np.float32)))
    bank = np.asarray(train_windows.motion, np.float32)
    xb = np.asarray(normalizer.transform(bank))
    emb = contrastive_music_embedder(cm)(np.asarray(val.music, np.float32))
    idx, _ = retrieve(emb, embed_motion(cm, bank), 1)
    song, seq, start = (np.asarray(a) for a in (val.music_id, val.seq, val.start))
    partner = [np.flatnonzero((song == song[i]) & (seq != seq[i]) & (start == start[i]))
               for i in range(len(x))]
    pairs = [(i, j[0]) for i, j in enumerate(partner) if len(j)]
    return {"mean_pose": float(((x - x.mean(axis=(0, 1))) ** 2).mean()),
            "top1_training_window": float(((xb[idx[:, 0]] - x) ** 2).mean()),
            "other_dancer_same_time": float(np.mean([((x[j] - x[i]) ** 2).mean()
                                                     for i, j in pairs])),
            "n_windows": int(len(x))}


def dance_rule_model(prof, cm):
    """The course recipe trained with the other candidate rule: only the window's own dance
    excluded, so the other dancer of the same music is a training candidate."""
    from mrdlib.contrastive.train import fixed_threads
    from mrdlib.course import zoo
    from mrdlib.diffusion.data import training_data
    from mrdlib.diffusion.model import seeded_model
    from mrdlib.diffusion.train import train
    cdata = zoo.contrastive_data(prof)
    cfg = zoo.diffusion_config(prof, cm, cdata.train.window)
    with fixed_threads(prof.diffusion_train.threads):
        data, norm, mu, sd = training_data(cdata.train, cm, cfg.fusion.n_candidates,
                                           exclude="dance")
    model = seeded_model(prof.diffusion_train.seed, cfg, norm, music_mean=mu, music_std=sd)
    return train(model, data, prof.diffusion_train, progress=False).model.attach(
        cm.motion_encoder)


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
    figures = {"load_average_at_start": list(os.getloadavg()), "seeds": list(SEEDS),
               "course_setting": course, "from_noise_setting": from_noise}
    cm = zoo.contrastive(prof, progress=False)
    t0 = time.perf_counter()
    concat_cfg = zoo.concat_fusion_config(prof)
    models = {s: zoo.diffusion(prof, seed=s, progress=False, contrastive_model=cm) for s in SEEDS}
    bases = {s: zoo.diffusion(prof, retrieval=False, seed=s, progress=False,
                              contrastive_model=cm) for s in SEEDS}
    concats = {s: zoo.diffusion(prof, config=concat_cfg, seed=s, progress=False,
                                contrastive_model=cm) for s in SEEDS}
    figures["train_minutes"] = {
        name: [m.meta["train_seconds"] / 60 for m in group.values()]
        for name, group in (("stage2", models), ("diffusion_only", bases),
                            ("concat_fusion", concats))}
    figures["models_seconds"] = time.perf_counter() - t0

    # -- how informative the candidates are -----------------------------------------------
    t0 = time.perf_counter()
    other_rule = dance_rule_model(prof, cm)
    windows = validation_windows(prof)
    figures["informativeness"] = {
        "noise_levels": list(NOISE_LEVELS),
        **{f"{label}{suffix}": informativeness(windows, cm, m, source)
           for label, m in (("course_model", models[0]), ("dance_rule_model", other_rule))
           for suffix, source in (("", "training"), ("_other_dancer", "other_dancer"))},
        "oracle": candidate_oracle(windows, cm, models[0].normalizer)}
    figures["informativeness_seconds"] = time.perf_counter() - t0

    # -- the course setting, chosen on the validation songs --------------------------------
    T = models[0].cfg.n_train_steps
    val = held_out(prof, cm, split="val")
    sweep = []
    for ts, n, w in SWEEP:
        opts = {"strength": ts / (T - 1), "steps": n, "guidance": w, "guidance_start": w,
                "eta": 0.0, "plant_feet": True}
        sweep.append({"t_start": ts, "steps": n, "guidance": w,
                      **score(refine_all(models[0], val, opts), val)})
    val_ik = score(ik_only(val), val)
    figures["course_setting_sweep"] = sweep
    figures["validation_stage1_ik"] = val_ik
    best = min(sweep, key=lambda r: r["fid_k"])
    figures["validation_choice"] = {k: best[k] for k in ("t_start", "steps", "guidance")}
    figures["course_setting_t_start"] = int(round(course["strength"] * (T - 1)))

    # -- every row on the test songs --------------------------------------------------------
    held = held_out(prof, cm)
    figures["n_test_songs"] = len(held.songs)
    t0 = time.perf_counter()
    stage1_j = [s.stage1.motion_mg.joints() for s in held.songs]
    gt_j = [s.item.motion.joints()[:len(s.features)] for s in held.songs]
    runs = {}

    def run(name, make, seeds=SEEDS):
        runs[name] = [(score(j, held), j) for j in (make(s) for s in seeds)]

    run("ground_truth", lambda s: gt_j, seeds=(0,))
    run("stage1", lambda s: stage1_j, seeds=(0,))
    run("stage1_ik", lambda s: ik_only(held), seeds=(0,))

    def silenced(s):
        with NetworkSilenced(models[0]) as m:
            return refine_all(m, held, course)
    run("wiener_ik", silenced, seeds=(0,))
    run("stage2", lambda s: refine_all(models[s], held, course))
    pick = other_song(held)
    run("stage2_mismatched", lambda s: refine_all(models[s], held, course, conditions_of=pick))
    for c in CONDITIONS:
        run(f"stage2_no_{c}", lambda s, c=c: refine_all(models[s], held,
                                                        {**course, "nulled": (c,)}))
    run("stage2_from_noise", lambda s: refine_all(models[s], held, from_noise))
    run("stage2_from_noise_no_candidates",
        lambda s: refine_all(models[s], held, {**from_noise, "nulled": ("candidates",)}))
    run("diffusion_only", lambda s: refine_all(bases[s], held, from_noise, retrieval=False))
    run("concat_fusion", lambda s: refine_all(concats[s], held, course))
    figures["rows"] = {name: summarise(r, stage1_j) for name, r in runs.items()}
    figures["eval_seconds"] = time.perf_counter() - t0

    # -- noise bands (seed 0 rows, per-song swap test) -----------------------------------------
    j0 = {name: r[0][1] for name, r in runs.items()}
    pairs = {"stage2_vs_stage1_ik": ("stage2", "stage1_ik"),
             "stage2_vs_mismatched": ("stage2", "stage2_mismatched"),
             "from_noise_vs_no_candidates": ("stage2_from_noise",
                                             "stage2_from_noise_no_candidates"),
             "from_noise_vs_diffusion_only": ("stage2_from_noise", "diffusion_only")}
    bands = {k: fid_k_band(j0[a], j0[b], held, seed=i) for i, (k, (a, b)) in
             enumerate(pairs.items())}
    for k, (a, b) in pairs.items():          # the band's features are the table's features
        table = runs[a][0][0]["fid_k"] - runs[b][0][0]["fid_k"]
        if abs(bands[k]["difference"] - table) > 1e-6 * max(1.0, abs(table)):
            raise RuntimeError(f"fid_k_band {k}: {bands[k]['difference']} != {table}")
    figures["fid_k_bands"] = bands
    band = max(b["band"] for b in bands.values())
    figures["fid_k_band"] = band
    figures["fid_k_seed_std"] = {name: float(np.std(r["fid_k_seeds"], ddof=1))
                                 for name, r in figures["rows"].items()
                                 if len(r["fid_k_seeds"]) > 1}

    # -- the condition ablation of seed 0 (the shape notebook 08 reads) -------------------------
    ablation_runs = {
        "course": {"full": "stage2", **{f"no_{c}": f"stage2_no_{c}" for c in CONDITIONS},
                   "concat_fusion": "concat_fusion"},
        "from_noise": {"full": "stage2_from_noise",
                       "no_candidates": "stage2_from_noise_no_candidates"}}
    ablation = {}
    for setting, names in ablation_runs.items():
        full = j0[names["full"]]
        ablation[setting] = {row: {**runs[name][0][0], "change_m": mean_distance(j0[name], full)}
                             for row, name in names.items()}
    figures["ablation"] = ablation
    figures["condition_change_m"] = {c: ablation["course"][f"no_{c}"]["change_m"]
                                     for c in CONDITIONS}
    figures["sdedit_noise_change_m"] = mean_distance(
        j0["stage2"],
        [refine(s.stage1.motion_mg, s.features, s.candidates, models[0], seed=1000 + i,
                progress=False, **course).joints() for i, s in enumerate(held.songs)])

    # -- long form: seams and speed on 60 s ---------------------------------------------------
    model = models[0]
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
    for s, j in zip(held.songs, j0["stage2"]):
        seam2.append(seam_roughness(j, seam_frames(len(j), W), blend).ratio_mean)
        seam1.append(seam_roughness(s.stage1.motion_mg.joints(), s.stage1.stitch.seams,
                                    blend).ratio_mean)
    figures["seam_ratio"] = float(np.nanmean(seam2))
    figures["seam_ratio_stage1"] = float(np.nanmean(seam1))

    r = figures["rows"]
    s2, ik = r["stage2"], r["stage1_ik"]
    fn, fn_nc, do = r["stage2_from_noise"], r["stage2_from_noise_no_candidates"], \
        r["diffusion_only"]
    pb = {k: v["band"] for k, v in bands.items()}          # each target read with its pair's
    figures["targets"] = {
        "1_course_beats_stage1_ik": {
            "fid_k_beyond_band": s2["fid_k"] < ik["fid_k"] - pb["stage2_vs_stage1_ik"],
            "fid_g_at_most_1.2x": s2["fid_g"] <= 1.2 * ik["fid_g"],
            "bas_at_least_0.95x": s2["bas"] >= 0.95 * ik["bas"],
            "pfc_no_worse": s2["pfc"] <= ik["pfc"]},
        "2_matched_beats_mismatched":
            r["stage2_mismatched"]["fid_k"] - s2["fid_k"] > pb["stage2_vs_mismatched"],
        "3_from_noise_candidates_help":
            fn_nc["fid_k"] - fn["fid_k"] > pb["from_noise_vs_no_candidates"],
        "4_from_noise_beats_diffusion_only_every_seed": {
            "fid_k": all(a < b - pb["from_noise_vs_diffusion_only"]
                         for a, b in zip(fn["fid_k_seeds"], do["fid_k_seeds"])),
            "pfc": all(runs["stage2_from_noise"][i][0]["pfc"] < runs["diffusion_only"][i][0]["pfc"]
                       for i in range(len(SEEDS)))},
        "course_setting_is_the_validation_choice":
            figures["validation_choice"]["t_start"] == figures["course_setting_t_start"]}
    figures["load_average_at_end"] = list(os.getloadavg())
    path = write_result("diffusion", figures)
    print({k: figures[k] for k in ("fid_k_band", "targets", "validation_choice")})
    for name, m in r.items():
        print(f"{name:34s} FID_k {m['fid_k']:7.2f} {[round(x, 2) for x in m['fid_k_seeds']]} "
              f"FID_g {m['fid_g']:8.2f} BAS {m['bas']:.3f} PFC {m['pfc']:.4f} "
              f"change {m.get('change_mm', 0):5.1f} mm")
    print("wrote", path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
