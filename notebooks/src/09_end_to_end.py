# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Dance to a whole song: MotionRAG-Diff end to end
#
# Put a new song of two and a half minutes, with a change of style and tempo half-way, through
# the whole system: retrieval on the motion graph (stage 1), diffusion refinement (stage 2), a
# video with the music, files for Blender and for the AIST++ tools, and the paper's table.

# %% [markdown]
# ## Learning objectives
#
# - Run the whole pipeline `MotionRAGDiff` (fit, generate) on music of any length and find its
#   intermediate results: `motion_mg`, the graph path and the top-k candidates.
# - Compare stage 1 and stage 2 side by side, as frames, as a video with sound and as numbers.
# - Export a dance as BVH (Blender, MotionBuilder) and as an AIST++ motion pickle, and check that
#   the pickle reads back to the same dance.
# - Score this song's dances (BAS against a random graph walk) and the held-out songs in the
#   paper's table format (Table 1: FID_k, FID_g, Div_k, Div_g, BAS, PFC).
# - Dance to your own music file.
#
# ## Prerequisites
#
# - Notebooks 06 (stage 1), 07 (stage 2) and 08 (the metrics); 00 for the skeleton.
# - About 30 minutes; about 30 s of CPU (the course models ship with mrdlib: nothing trains,
#   on a fresh machine too).

# %% [markdown]
# ## Setup

# %%
import base64
import json
import os
import tempfile

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import HTML, display

import mrdlib
from mrdlib import audio, export, render
from mrdlib.course.evaluation import evaluate_pipeline
from mrdlib.course.pipeline import MotionRAGDiff, course_world
from mrdlib.data import aistpp, synth
from mrdlib.diffusion import ddim_timesteps
from mrdlib.errors import ModelError
from mrdlib.metrics import beat_align_score, joint_speed, music_beats, pfc
from mrdlib.motion import Motion
from mrdlib.windows import starts_covering

mrdlib.setup_notebook()
DATA = os.environ.get("MRD_DATA", os.path.join("..", "data_stubs"))
FPS = 30

# %% [markdown]
# ## 1. The system in one object
#
# `MotionRAGDiff.fit()` gathers the three artefacts of the paper's Fig. 2: the contrastive
# music-motion model (Sec. 3.1), the pruned motion graph built from the training dances of the
# course's synthetic world, every clip embedded by the motion encoder (Sec. 3.2), and the
# diffusion model (Sec. 3.3). The models and the graph ship with mrdlib
# (`mrdlib/course/models/`) and are loaded, not trained. `save(folder)` / `load(folder)` keep
# all three in one folder with a manifest of versions and checksums.
#
# How stage 2 runs at inference is part of the profile too (`pipe.profile.refine`); the cell
# prints it next to the diffusion model's own defaults.

# %%
pipe = MotionRAGDiff.fit()
cfg = pipe.diffusion.cfg
ref = pipe.profile.refine                                # how generate() runs stage 2
ts = ddim_timesteps(cfg.n_train_steps, ref.steps or cfg.sample_steps, ref.strength)
w = cfg.guidance if ref.guidance is None else ref.guidance
print(f"profile {pipe.profile.name}: graph of {len(pipe.graph)} clips of "
      f"{pipe.graph.bank.clip_len} frames; "
      f"contrastive embedding {pipe.graph.emb.shape[1]}-D")
print(f"diffusion: windows of {cfg.window} frames ({cfg.window / FPS:.0f} s), "
      f"T = {cfg.n_train_steps} training steps, "
      f"top-{cfg.fusion.n_candidates} candidates as a condition")
start = ("from pure noise" if ref.strength >= 1 else
         f"SDEdit from motion_mg noised to t_s = {ts[0]} of T = {cfg.n_train_steps}")
print(f"stage 2 as run (profile.refine): {start}, {len(ts)} DDIM steps at t = {ts} "
      f"(eta {cfg.eta if ref.eta is None else ref.eta}), guidance w = {w} "
      f"({'at every step' if ref.guidance_start == w else f'ramped from {ref.guidance_start}'}), "
      f"low-pass {ref.smooth_frames or 'none'}")
print(f"the model's own defaults (used from noise, the paper's setting): {cfg.sample_steps} DDIM "
      f"steps, guidance {cfg.guidance}")

# %% [markdown]
# One folder holds the whole system; `load` checks every checksum of the manifest before it
# reads anything, so a changed or truncated file is refused with the file's name:

# %%
with tempfile.TemporaryDirectory() as tmp:
    folder = pipe.save(os.path.join(tmp, "model"))
    manifest = json.load(open(os.path.join(folder, "manifest.json")))
    print("profile:", manifest["profile"], "| files:", ", ".join(sorted(manifest["files"])))
    reloaded = MotionRAGDiff.load(folder)
    clip10 = synth.make_song("LO", 10.0, seed=9100)
    same = [p.generate(clip10.audio, clip10.sr, seed=0).motion.to_vector()
            for p in (pipe, reloaded)]
    print("reloaded system, same dance:", bool(np.allclose(same[0], same[1], atol=1e-5)))
    victim = sorted(manifest["files"])[-1]
    with open(os.path.join(folder, victim), "ab") as fh:
        fh.write(b"\0")                                    # one byte appended
    try:
        MotionRAGDiff.load(folder)
    except ModelError as e:
        print(f"after changing {victim}: ModelError:", str(e).split(": ", 1)[1])

# %% [markdown]
# ## 2. A new song with a tempo change
#
# Two songs that no model has seen, played back to back: 75 s in the style of jazz ballet (JS) at
# 90 BPM, then 75 s of house (HO) at 130 BPM. The synthetic score knows its beats exactly; the
# local tempo between consecutive beats $b_i$ is $60 / (b_{i+1} - b_i)$ BPM.
#
# The pipeline (and the BAS of the papers) finds beats with librosa's tracker, which assumes
# **one tempo for the whole song** (dynamic programming around a global tempo estimate). Across
# the change it keeps a tempo close to the first half's and taps off the new beat grid:

# %%
first = synth.make_song("JS", 75.0, seed=9101, tempo_bpm=90)
second = synth.make_song("HO", 75.0, seed=9102, tempo_bpm=130)
SR = first.sr
song = np.concatenate([first.audio, second.audio])
CHANGE_S = len(first.audio) / SR
score_beats = np.concatenate([first.beat_times, second.beat_times + CHANGE_S])
tracked_beats = music_beats(song, SR)
print(f"song: {len(song) / SR:.0f} s at {SR} Hz; style and tempo change at {CHANGE_S:.0f} s")
print("median local tempo (BPM)   before   after")
for name, b in (("score (exact)", score_beats), ("librosa tracker", tracked_beats)):
    bpm = 60.0 / np.diff(b)
    before, after = np.median(bpm[b[1:] < CHANGE_S - 2]), np.median(bpm[b[:-1] > CHANGE_S + 2])
    print(f"{name:24s} {before:8.0f} {after:7.0f}")

# %%
fig, ax = plt.subplots(figsize=(9, 3))
ax.plot(score_beats[1:], 60.0 / np.diff(score_beats), "-", lw=2, label="score (exact beats)")
ax.plot(tracked_beats[1:], 60.0 / np.diff(tracked_beats), ".", ms=3, label="librosa beat tracker")
ax.axvline(CHANGE_S, color="gray", ls="--", lw=1, label="style / tempo change")
ax.set(title="local tempo of the new song", xlabel="time (s)", ylabel="tempo (BPM)", ylim=(40, 200))
ax.legend(loc="upper left", fontsize=8)
plt.show()

# %% [markdown]
# A tempo-following tracker (e.g. a time-varying tempo estimate) would fix this; here we keep the
# course's tracker for the pipeline and score this song's dances against both beat lists.

# %% [markdown]
# ## 3. Stage 1 and stage 2
#
# `generate(music, sr, stage=2, seed=...)` runs both stages and returns a `Generation`:
#
# - stage 1: 35-D music features at 30 fps, windows, the contrastive embedding of each, a search
#   on the graph (emission $1 - \cos$ plus transition costs), stitching with joint-angle
#   smoothing: `motion_mg`, with the path and the top-k candidates in `stage1`;
# - stage 2 refines `motion_mg` by **SDEdit** (Meng et al. 2022): windows of the dance,
#   overlapping by half (EDGE's long-form windows), are noised to step $t_s$ of the model's $T$
#   training steps and denoised by a few deterministic DDIM steps, with the half-overlap
#   constraint after every step but the last. Each window is conditioned on the music, its
#   beats, the contrastive music embedding and the encoded top-k candidates (pairwise fusion),
#   with classifier-free guidance at every step,
#   $\hat{x}_0 = \hat{x}_0(x_t, t, \varnothing) + w\,\big(\hat{x}_0(x_t, t, c) -
#   \hat{x}_0(x_t, t, \varnothing)\big)$.
#   The course setting is `pipe.profile.refine` (`mrdlib.profiles.COURSE_REFINE`): a small
#   $t_s$, a few DDIM steps, the same $w$ at every step and no low-pass filter of the
#   result; section 1 printed its values, and `docs/STAGE2.md` says how they were chosen.
#
# The dance has exactly $\lfloor 30 \cdot \text{duration} \rfloor$ frames. Sampling is
# deterministic for a seed.
#
# The course's stage 2 start is not the paper's: the box before the exercise says how and why.

# %%
gen = pipe.generate(song, SR, stage=2, seed=0)
res = gen.stage1
print(f"{gen.duration:.1f} s of music -> {len(gen.motion)} frames at {gen.motion.fps:.0f} fps "
      f"(motion_mg: {len(gen.motion_mg)} frames)")
print(f"stage 1: {len(res.path)} windows on the graph, {len(np.unique(res.path))} distinct clips, "
      f"candidates {res.candidates.shape}")
print(f"stage 2: {len(starts_covering(len(gen.motion), cfg.window, cfg.window // 2))} "
      "diffusion windows "
      f"of {cfg.window} frames")
runs = [pipe.generate(song[: 20 * SR], SR, stage=2, seed=s).motion.to_vector() for s in (0, 0, 1)]
print("20 s twice with seed 0, same dance:", bool(np.array_equal(runs[0], runs[1])),
      "| seed 1, another dance:", not np.allclose(runs[0], runs[2]))

# %% [markdown]
# The joint speed shows where each dance pauses; Bailando's Beat Align Score asks whether those
# pauses (kinematic beats) fall on the music's beats. Ten seconds around the change:

# %%
a, b = int((CHANGE_S - 5) * FPS), int((CHANGE_S + 5) * FPS)
t = np.arange(a, b) / FPS
fig, ax = plt.subplots(figsize=(10, 3.4))
for label, m in (("stage 1 (motion_mg)", gen.motion_mg), ("stage 2 (refined)", gen.motion)):
    ax.plot(t, joint_speed(m.joints(), FPS)[a:b] * FPS, lw=1.2, label=label)   # m/frame -> m/s
for x in score_beats[(score_beats >= t[0]) & (score_beats <= t[-1])]:
    ax.axvline(x, color="gray", lw=0.6, alpha=0.6)
ax.axvline(CHANGE_S, color="k", ls="--", lw=1)
ax.set(title="mean joint speed around the tempo change (grey: the score's beats)",
       xlabel="time (s)", ylabel="speed (m/s)")
ax.legend(loc="upper right", fontsize=8)
plt.show()

# %% [markdown]
# ### Side by side
#
# Four seconds around the change, rendered with `render.render_panels` (one follow camera per
# dance, stage 1 left, stage 2 right). Four moments of it:

# %%
clip = (int((CHANGE_S - 2) * FPS), int((CHANGE_S + 2) * FPS))
frames = render.render_panels([gen.motion_mg.crop(*clip), gen.motion.crop(*clip)],
                              titles=["stage 1", "stage 2"], width=192, height=144)
print("rendered frames (N, H, 2 W, 3):", frames.shape)
fig, axes = plt.subplots(2, 2, figsize=(10, 4.4))
for ax, k in zip(axes.flat, np.linspace(0, len(frames) - 1, 4).round().astype(int)):
    ax.imshow(frames[k])
    ax.set_title(f"t = {(clip[0] + k) / FPS:.1f} s")
    ax.set_axis_off()
fig.suptitle("stage 1 | stage 2 around the tempo change")
fig.tight_layout()
plt.show()

# %% [markdown]
# ### Scrubbing stage 1 | stage 2
#
# `widgets.comparison_figure(sets, t)` draws frame `t` of several renders side by side at their
# native size; the widget after it, `widgets.comparison_scrubber`, redraws that same figure as
# its slider or Play button moves, so the two dances can be compared moment by moment. The two
# panels are the halves of the frames above (each panel of `render_panels` has its own camera).
# In a static view only the figure shows.

# %%
from mrdlib.render import widgets

half = frames.shape[2] // 2
panels = [frames[:, :, :half], frames[:, :, half:]]
k = len(frames) // 2
display(widgets.comparison_figure(panels, k, titles=["stage 1", "stage 2"], fps=FPS))
print("panels:", [p.shape for p in panels], f" figure at t = {(clip[0] + k) / FPS:.1f} s")

# %%
# NBVAL_IGNORE_OUTPUT
widgets.comparison_scrubber(panels, titles=["stage 1", "stage 2"], fps=FPS)

# %% [markdown]
# The same four seconds as a video with the music (H.264 + AAC, embedded in the notebook):

# %%
# NBVAL_IGNORE_OUTPUT
with tempfile.TemporaryDirectory() as tmp:
    mp4 = render.write_video(frames, os.path.join(tmp, "clip.mp4"), FPS,
                             audio=song[int(clip[0] / FPS * SR):], sr=SR)
    data = open(mp4, "rb").read()
print(f"video: {len(data) / 1000:.0f} kB")
display(HTML('<video controls width="576" '
             f'src="data:video/mp4;base64,{base64.b64encode(data).decode()}">'
             "</video>"))

# %% [markdown]
# The whole song as a video takes a minute or two to render on a CPU; on the command line:
# `mrd generate song.wav --out dance/` writes `dance/dance.mp4` (stage 1 | stage 2 with the
# music), the BVH, the pickles and a contact sheet.

# %% [markdown]
# ## 4. Exports
#
# **BVH** (Biovision hierarchy) is what Blender (File > Import > Motion Capture), MotionBuilder
# and most animation tools read: the SMPL hierarchy with rest offsets, then one line of channels
# per frame (root position in metres, then Z-X-Y Euler angles in degrees per joint).
# **AIST++ pickles** (`smpl_poses` (T, 72), `smpl_trans` (T, 3), `smpl_scaling`, 60 fps) are
# read by the AIST++ API and by the public evaluation code of Bailando, EDGE and others.

# %%
with tempfile.TemporaryDirectory() as tmp:
    bvh = export.write_bvh(os.path.join(tmp, "dance.bvh"), gen.motion)
    lines = open(bvh).read().splitlines()
    pkl = export.write_aistpp_pickle(os.path.join(tmp, "dance_aistpp.pkl"), gen.motion)
    back = aistpp.load_motion(pkl)
print("\n".join(lines[:9]))
print("...")
k = lines.index("MOTION")
print("\n".join(lines[k:k + 3]))
print(f"... {len(lines) - k - 3} frame lines of {len(lines[k + 3].split())} channels")

# %%
err = np.abs(back.resample(FPS).joints() - gen.motion.joints()).max()
print(f"pickle read back: {len(back)} frames at {back.fps:.0f} fps; at 30 fps the joints match "
      f"to within 1 mm: {bool(err < 1e-3)}")

# %% [markdown]
# ## 5. This song's metrics
#
# BAS (Bailando's direction, higher is better: the dance's kinematic beats fall close to music
# beats) against the score's exact beats and against the tracker's, and PFC (EDGE's foot sliding
# while the body accelerates, lower is better), for both stages, a random walk on the same graph
# (stitched the same way, blind to the music: the paper's baseline) and the songs' own synthetic
# dances.

# %%
rows = {
    "songs' own dances": Motion.concatenate([first.motion, second.motion]),
    "random walk (seed 0)": pipe.random_walk(len(gen.motion), seed=0),
    "stage 1 (motion_mg)": gen.motion_mg,
    "stage 2 (MotionRAG-Diff)": gen.motion,
}
print(f"{'dance':26s} BAS (score) BAS (tracker)   PFC")
for name, m in rows.items():
    j = m.joints()
    print(f"{name:26s} {beat_align_score(j, score_beats, FPS):11.4f} "
          f"{beat_align_score(j, tracked_beats, FPS):13.4f} {pfc(j, FPS):7.3f}")

# %% [markdown]
# ## 6. The held-out table
#
# `evaluate_pipeline` dances every held-out test song of the synthetic world and scores Ground
# Truth, the random walk, stage 1 and stage 2 against the pool of all the world's dances, in the
# format of the paper's Table 1 (Bailando protocol: FID and Div of kinetic and geometric
# features, BAS, PFC). Here the first 4 test dances, to keep the notebook short; `mrd demo`
# scores all of them. With so few sequences FID is noisy: read the ordering, not the decimals.
# Stage 2 here is the course setting, a light SDEdit refinement of stage 1 by a model trained for
# minutes on a CPU; the paper's claims are about its full-size model, sampled from noise, on real
# data (the `paper` profile).

# %%
world = course_world(pipe.profile)
held_out = evaluate_pipeline(pipe, world, seed=0, max_songs=4)
print(held_out.table.to_markdown())

# %% [markdown]
# The BAS column counts the protocol's beats (librosa's one-tempo tracker); stage 1 dances on the
# dynamic tracker's, checked against the kick drum. Where the two disagree (the house songs of
# this world, whose off-beat hi-hats pull librosa's tracker half a beat off), the column
# penalises the dance for following the true beats: notebook 08 scores both against the exact
# beats.

# %% [markdown]
# ## 7. Bring your own music
#
# Set `MY_MUSIC` to a wav, mp3, flac or ogg file of any length (a few seconds to many minutes).
# With `None`, a bundled song of the AIST++ stub is used (a held-out test song, 8 s).

# %%
MY_MUSIC = None

music_file = MY_MUSIC or os.path.join(DATA, "aistpp", "wav", "mHO2.wav")
mine = pipe.generate(music_file, stage=2, seed=0)
mine_beats = music_beats(audio.load_audio(music_file, audio.FEATURE_SR), audio.FEATURE_SR)
print(f"{os.path.basename(music_file)}: {mine.duration:.1f} s -> {len(mine.motion)} frames; "
      f"BAS stage 1 {beat_align_score(mine.motion_mg.joints(), mine_beats, FPS):.4f}, "
      f"stage 2 {beat_align_score(mine.motion.joints(), mine_beats, FPS):.4f}")
sheet = render.contact_sheet(mine.motion, n=4, cols=4, width=200, height=150)
fig, ax = plt.subplots(figsize=(10, 2.2))
ax.imshow(sheet)
ax.set_title(f"stage 2 dance to {os.path.basename(music_file)}, 4 moments")
ax.set_axis_off()
plt.show()

# %% [markdown]
# <div style="border: 2px solid #1b6ca8; border-radius: 6px; padding: 0.6em 1em;">
#
# **Where this differs from the paper**
#
# Each item: what the paper does, what this notebook does, why, and where the effect is measured
# (the list for the whole course: `docs/DEVIATIONS.md`).
#
# - **The stage 2 start.** *Paper:* samples every window of stage 2 from pure noise with its
#   full-size model. *Here:* the course starts from `motion_mg` (SDEdit at a small $t_s$, a few
#   DDIM steps: `pipe.profile.refine`, `mrdlib.profiles.COURSE_REFINE`); the paper's setting runs
#   with the same model as `pipe.generate(music, sr, stage=2,
#   **mrdlib.profiles.Profile.paper().refine.options())`. *Why:* the setting that measured best for
#   the minutes-trained tiny model (`docs/STAGE2.md`). *Measured:* notebook 08 (section 9) scores
#   both settings; section 1 here prints the course setting.
# - **Beat retiming and foot clean-up.** *Paper:* stage 1 retrieves and stitches only; stage 2 has
#   no clean-up. *Here:* the pipeline's stage 1 warps the dance onto the music's beats
#   (`mrdlib/graph/retiming.py`) and its stage 2 keeps stage 1's planted feet in place
#   (`mrdlib/diffusion/contact.py`), both ours. *Why:* on new music the retrieved dance hits the
#   beats barely more than chance, and a few denoising steps make planted feet slide. *Measured:*
#   section 5 prints this song's BAS and PFC; notebook 10 measures both on music the course never
#   saw.
# - **Data, features, sizes.** *Paper:* AIST++/FineDance, Jukebox features, full-size models.
#   *Here:* the synthetic world, EDGE's 35-D librosa features, the `tiny` profile (notebooks 01 and
#   07). *Why:* no download, no GPU, minutes of training. *Measured:* section 6 prints the held-out
#   table.
#
# </div>

# %% [markdown]
# ## Exercise
#
# Find the tempo change yourself. Given beat times (seconds, increasing), return the time (s) of
# the beat where the local tempo $60 / (b_{i+1} - b_i)$ changes the most between two
# consecutive intervals, i.e. the beat $b_{i+1}$ between the intervals $i$ and $i + 1$ whose
# tempi differ most. A median filter over 5 intervals first makes it robust to the odd missed
# beat (`scipy.ndimage.median_filter(x, 5, mode="nearest")`). The checker tries beat grids
# that speed up or slow down (100 to 140 BPM, one with a beat missing, ...), and then the
# score's beats of the song of section 2.

# %%
from mrdlib.course.exercises import attempt, check_tempo_change


def tempo_change_time(beat_times):
    # your code here
    return None


attempt(check_tempo_change, tempo_change_time, score_beats)

# %% [markdown]
# <details><summary>Solution</summary>
#
# ```python
# def tempo_change_time(beat_times):
#     from scipy.ndimage import median_filter
#     b = np.asarray(beat_times)
#     tempo = median_filter(60 / np.diff(b), 5, mode="nearest")
#     return float(b[np.argmax(np.abs(np.diff(tempo))) + 1])
# ```
# </details>

# %% [markdown]
# ## Summary
#
# - `MotionRAGDiff` is three artefacts: the contrastive model, the pruned motion graph with clip
#   embeddings, and the diffusion model; `generate` works for music of any length and keeps stage
#   1's `motion_mg`, path and candidates.
# - Stage 1 gives a dance made of real clips that follows the music's structure; stage 2 refines
#   it window by window (in the course: SDEdit from `motion_mg` at a small $t_s$, a few DDIM
#   steps with guidance), conditioned on music, beats, the music embedding and the retrieved
#   candidates, with the half-overlap constraint joining the windows.
# - The exports are ordinary files: BVH for animation tools, AIST++ pickles for the field's
#   evaluation code.
# - The tiny course models are trained for minutes on synthetic data: compare the rows of the
#   table with each other, not with the paper's numbers (notebook 08 shows those).
#
# ## Recall questions
#
# Answer each from this notebook alone (fastbook's questionnaire style):
#
# 1. Which objects does `MotionRAGDiff` hold, and what does saving it write?
# 2. How many frames does a generated dance have for a song of a given duration?
# 3. What does stage 1 produce for a song, and what does stage 2 do with it in the course setting?
# 4. Which files does `mrd generate` write?
# 5. How does the system follow a tempo change in the music?
# 6. Which metrics does the held-out table report for each row?
#
# ### Open project
#
# Bring your own music: run `mrd generate` on three songs of different genres and tempi, look at
# the tempo and beat lines it prints, and compare stage 1 and stage 2 on BAS and PFC; explain which
# songs work worst and why.
#
#
# ## What's next
#
# Run `mrd demo` for the same pipeline on the command line (video with sound, BVH, pickle,
# contact sheet and table in `mrd_out/`), `mrd generate your_song.mp3 --out dance/` for your
# music, and the README's section on real AIST++/FineDance data and the `paper` profile to train
# the full-size models.
#
# ## References
#
# - Huang, Zhang, Zhang, *MotionRAG-Diff: A Retrieval-Augmented Diffusion Framework for
#   Long-Term Music-to-Dance Generation*, 2025 (Fig. 2, Sec. 3, Table 1).
# - Tseng, Castellon, Liu, *EDGE: Editable Dance Generation from Music*, CVPR 2023 (long-form
#   sampling, PFC).
# - Siyao et al., *Bailando*, CVPR 2022 (BAS, FID_k, FID_g).
# - Li et al., *AI Choreographer* (AIST++), ICCV 2021.
# - Meredith, Maddock, *Motion capture file formats explained* (BVH), 2001.
# - Meng et al., *SDEdit: Guided Image Synthesis and Editing with Stochastic Differential
#   Equations*, ICLR 2022 (the course's stage-2 start); Ho, Salimans, *Classifier-Free Diffusion
#   Guidance*, 2022; Song, Meng, Ermon, *Denoising Diffusion Implicit Models*, ICLR 2021.
