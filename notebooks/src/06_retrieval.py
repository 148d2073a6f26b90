# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Retrieve a dance for music of any length: search and joint-angle smoothing
#
# Score every clip of the pruned motion graph against every window of a song, find the best
# path with Viterbi or beam search, and stitch the clips into one smooth dance, `motion_mg`,
# exactly as long as the music: stage 1 of MotionRAG-Diff.

# %% [markdown]
# ## Learning objectives
#
# - Build the emission matrix $1 - \cos(\text{music}_t, \text{clip}_i)$ from contrastive
#   embeddings.
# - Find the exact minimum-cost path with Viterbi over the graph's edge arrays, and a path with
#   TANGO's repetition penalty by beam search.
# - Keep the top-k candidates per window for stage 2.
# - Stitch clips with root alignment and joint-angle smoothing, and measure the seams.
# - Compare the beat alignment (BAS) of stage 1 with a random walk on the same graph.
#
# ## Prerequisites
#
# - Notebooks 02 (the contrastive model), 04 and 05 (the graph).
# - About 40 minutes; about 60 s of CPU (plus training the contrastive model once if it is
#   not cached yet).

# %% [markdown]
# ## Setup

# %%
import os

import matplotlib.pyplot as plt
import numpy as np

import mrdlib
from mrdlib import audio, render
from mrdlib.course import zoo
from mrdlib.data import aistpp, synth
from mrdlib.graph import beam_search, emission_matrix, top_k_candidates, transition_costs, viterbi
from mrdlib.graph.search import edge_index
from mrdlib.graph.smoothing import SmoothingConfig, seam_roughness, velocity_change
from mrdlib.graph.stage1 import (
    BEAT_COLUMN,
    Embedder,
    Stage1Config,
    assemble,
    build_graph,
    music_windows,
    random_walk_motion,
    stage1,
)
from mrdlib.metrics import beat_align_score
from mrdlib.render import figures, style

mrdlib.setup_notebook()
DATA = os.environ.get("MRD_DATA", os.path.join("..", "data_stubs"))

# %% [markdown]
# ## 1. The graph and the model
#
# The database is the AIST++ stub's train and val dances; the test dances and every song below
# stay out of it. Clips are as long as the contrastive model's window (2 s), so each clip has
# one embedding from the motion encoder; music windows get theirs from the music encoder.

# %%
model = zoo.contrastive()
emb = Embedder.from_contrastive(model)
ds = aistpp.AISTDataset(os.path.join(DATA, "aistpp"))
names = ds.names("train") + ds.names("val")
graph = build_graph([ds.load(n) for n in names], emb)
s = graph.stats()
print(f"window {emb.window} frames; graph: {s.n_nodes} clips kept of {graph.stats_before.n_nodes}, "
      f"{s.n_natural} natural + {s.n_synthetic} synthetic edges; embeddings {graph.emb.shape}")

# %% [markdown]
# ## 2. The emission matrix
#
# A new song of the synthetic world (40 s) is cut into windows of 2 s. Each window's music
# embedding is compared with every clip's motion embedding:
#
# $$e[t, i] = 1 - \cos(\text{music}_t, \text{clip}_i) \in [0, 2], \tag{6.1}$$
#
# low where the clip fits the music.

# %%
song = synth.make_song("HO", 40.0, seed=101)
feats = audio.music_features(song.audio, song.sr)
windows = music_windows(feats, graph.bank.clip_len, embed_len=emb.window)
E = emission_matrix(emb.music(windows), graph.emb)
print("music frames:", len(feats), " windows:", len(windows), " emission matrix:", E.shape)
print("emission range:", E.min().round(3), "to", E.max().round(3))

# %% [markdown]
# ## 3. Viterbi over the edge arrays
#
# The cost of a path $c_1 \dots c_W$ adds the emissions and a transition cost: 0 along a natural
# edge (the recording continues), `penalty` (TANGO: 0.1) plus a small multiple of the edge's
# continuity cost along a synthetic one. Viterbi keeps, for every clip, the best cost of a path
# ending there:
#
# $$\alpha_t[j] = e[t, j] + \min_{i \to j} \big(\alpha_{t-1}[i] + c(i \to j)\big), \tag{6.2}$$
#
# one vectorised step per window over all edges (`np.minimum.reduceat` grouped by target).

# %%
trans = transition_costs(graph.edges, penalty=0.1, continuity_weight=0.1)
best = viterbi(E, graph.edges, trans)
greedy = E.argmin(axis=1)
nat = graph.natural_next()
print("Viterbi path:", best.path.tolist())
print(f"cost {best.cost:.3f}; natural transitions: "
      f"{int((nat[best.path[:-1]] == best.path[1:]).sum())} "
      f"of {len(best.path) - 1}")
missing = int((edge_index(graph.edges, len(graph), greedy[:-1], greedy[1:]) < 0).sum())
print(f"greedy per-window best: emission {E[np.arange(len(E)), greedy].sum():.3f}, but {missing} "
      f"of its {len(greedy) - 1} steps are not edges of the graph")

# %%
figures.viterbi_figure(E, best.path, greedy, xlabel="music window (2 s each)",
                       title="emission 1 - cos(music window, clip), with the Viterbi path")
plt.show()

# %% [markdown]
# ## 4. Beam search with the repetition penalty
#
# Exact Viterbi happily reuses the clip that fits best, again and again. TANGO adds a penalty
# $0.1\, e^{\text{visits}}$ each time a path steps on a clip it has already used. The penalty
# depends on the whole path, so dynamic programming no longer applies; beam search keeps the 16
# best partial paths instead. On a 2-minute song:

# %%
long_song = synth.make_song("JS", 120.0, seed=102)
long_feats = audio.music_features(long_song.audio, long_song.sr)
lw = music_windows(long_feats, graph.bank.clip_len, embed_len=emb.window)
E_long = emission_matrix(emb.music(lw), graph.emb)
v = viterbi(E_long, graph.edges, trans)
print("search        cost   distinct clips   most uses of one clip")
for name, res in (("viterbi", v),
                  ("beam, no penalty",
                   beam_search(E_long, graph.edges, trans, width=16, repetition=0.0)),
                  ("beam, 0.1 exp(v)",
                   beam_search(E_long, graph.edges, trans, width=16, repetition=0.1))):
    print(f"{name:16s} {res.cost:6.2f} {len(np.unique(res.path)):10d} "
          f"{np.bincount(res.path).max():14d}")

# %% [markdown]
# ## 5. Top-k candidates for stage 2
#
# Stage 2 is conditioned on the $k$ best alternatives of every window. We rank clips by the cost
# of the best *whole* path through them at that window (a forward and a backward pass:
# min-marginals); the chosen path's clip comes first.

# %%
cand = top_k_candidates(E, graph.edges, trans, k=4, path=best.path)
print("window | candidates (graph clips) | their emissions")
for t in range(3):
    print(f"{t:6d} | {cand[t].tolist()} | {E[t, cand[t]].round(3).tolist()}")

# %% [markdown]
# ## 6. Stitching and joint-angle smoothing
#
# At a synthetic seam the next clip is first turned and moved so that its heading and horizontal
# position continue the previous clip (height kept). Its local joint rotations are then blended
# over 0.2 s: either a decaying offset $q'_k = \mathrm{slerp}(1, d, w_k)\, q_k$, with
# $d = q_{\text{pred}}\, q_{\text{first}}^{-1}$ and $w_k$ falling from 1 to 0 by smoothstep, or a
# slerp crossfade from the previous clip continued at constant angular velocity. Natural seams
# are copied as recorded. Below: the right wrist's height and the largest joint velocity change
# around the first synthetic seam.

# %%
seam_windows = np.flatnonzero(nat[best.path[:-1]] != best.path[1:]) + 1
seam = int(windows.bounds[seam_windows[0], 0])
versions = {m: assemble(graph, best.path, windows.bounds, SmoothingConfig(method=m)).motion.joints()
            for m in ("none", "offset", "crossfade")}
span = np.arange(seam - 12, seam + 14)
fig, ax = plt.subplots(1, 2, figsize=(12, 4), layout="constrained")
for m, j in versions.items():
    ax[0].plot(span / 30, j[span, 21, 1], ".-", label=m)
    ax[1].plot(span / 30, velocity_change(j)[span], ".-", label=m)
for a in ax:
    a.axvline(seam / 30, color="gray", ls="--", lw=1)
ax[0].set(title="right wrist height at a seam", xlabel="time (s)", ylabel="height (m)")
ax[1].set(title="largest joint velocity change", xlabel="time (s)", ylabel="m / frame$^2$")
style.legend_outside(ax[1], title="smoothing")
plt.show()
blend = SmoothingConfig().blend_frames(30)
for m, j in versions.items():
    seams = windows.bounds[seam_windows, 0]
    r = seam_roughness(j, seams, blend)
    print(f"{m:9s} seam / inside-clip 99th percentile: mean {r.ratio_mean:.2f}, "
          f"max {r.ratio_max:.2f}")

# %% [markdown]
# ## 7. `motion_mg` for a long song
#
# `stage1` does all of the above in one call. The windows tile the music exactly; the last
# window's clip is cut, so the dance has exactly `floor(duration * 30)` frames, here for the
# 2-minute song, a song shorter than one clip, and two songs of different tempi played back to
# back.

# %%
res = stage1(long_feats, graph, emb, config=Stage1Config(search="beam"))
print(f"2-minute song: {len(long_feats)} music frames -> motion_mg {len(res.motion_mg)} frames at "
      f"{res.motion_mg.fps:.0f} fps; candidates {res.candidates.shape}")
short = stage1(long_feats[:25], graph, emb)
print("0.83 s of music ->", len(short.motion_mg), "frames")
slow, fast = (synth.make_song("LO", 10.0, seed=7, tempo_bpm=90),
              synth.make_song("LO", 10.0, seed=8, tempo_bpm=150))
both = np.concatenate([audio.music_features(slow.audio, slow.sr),
                       audio.music_features(fast.audio, fast.sr)])
print("90 bpm then 150 bpm,", len(both), "frames ->", len(stage1(both, graph, emb).motion_mg),
      "frames")

# %%
sheet = render.contact_sheet(res.motion_mg, n=8, cols=4, width=240, height=180)
fig, ax = plt.subplots(figsize=(10, 3.9))
ax.imshow(sheet)
ax.set_title("motion_mg for a 2-minute song, 8 moments")
ax.set_axis_off()
plt.show()

# %% [markdown]
# ## 8. Beat-aligned clips, and beat alignment against a random walk
#
# The Beat Align Score (Bailando's direction) asks whether the body slows down on the music's
# beats. A random walk on the same graph, stitched the same way, dances just as smoothly but
# ignores the music; retrieval should beat it.
#
# Fixed 2 s windows leave the beat *phase* to the embeddings. Cutting clips at the beats of their
# own music (4 beats each) and the new music at its beats, then retiming each clip to its window,
# puts the clip's accents on the music's beats by construction, and also follows tempo changes.

# %%
def bas(motion, features):
    beats = np.flatnonzero(features[:, BEAT_COLUMN] > 0.5) / 30.0
    return beat_align_score(motion.joints(), beats, 30)


take_beats = [audio.beat_track(ds.music_path(n), audio.FEATURE_SR)[0] for n in names]
graph_beats = build_graph([ds.load(n) for n in names], emb, beats=take_beats, beats_per_clip=4)
res_beats = stage1(long_feats, graph_beats, emb)
print(f"beat-aligned graph: {len(graph_beats)} clips; "
      f"windows of {np.diff(res_beats.windows)[:, 0].min()}"
      f"-{np.diff(res_beats.windows)[:, 0].max()} frames; "
      f"motion_mg {len(res_beats.motion_mg)} frames")
rand = np.mean([bas(random_walk_motion(graph, len(long_feats), seed), long_feats)
                for seed in range(3)])
print("BAS on the 2-minute song (Bailando's direction):")
print(f"  stage 1, fixed 2 s windows  {bas(res.motion_mg, long_feats):.3f}")
print(f"  stage 1, beat-aligned clips {bas(res_beats.motion_mg, long_feats):.3f}")
print(f"  random walk (mean of 3)     {rand:.3f}")
print(f"  the song's own dance        {bas(long_song.motion, long_feats):.3f}")

# %% [markdown]
# <div style="border: 2px solid #1b6ca8; border-radius: 6px; padding: 0.6em 1em;">
#
# **Where this differs from the paper**
#
# Each item: what the paper does, what this notebook does, why, and where the effect is measured
# (the list for the whole course: `docs/DEVIATIONS.md`).
#
# - **The search.** *Paper:* searches the graph for the clip path whose embeddings best match the
#   music. *Here:* exact Viterbi over the edge arrays by default; TANGO's beam search with its
#   repetition penalty as an option (`Stage1Config(search="beam")`, the `paper` profile's choice);
#   the transition term (a penalty per jump plus the edge's continuity cost) is ours after TANGO.
#   *Why:* Viterbi is exact and teachable; the repetition penalty needs a beam. *Measured:*
#   sections 3 and 4 print both costs and the number of distinct clips.
# - **Stitching.** *Paper:* names joint-angle smoothing without its details. *Here:* root alignment
#   (yaw and horizontal position) at every jump, then a short blend of joint rotations
#   (`SmoothingConfig`, ours); natural seams are copied untouched. *Why:* the paper leaves the form
#   open; the blend is the standard one for motion graphs. *Measured:* section 6 prints seam
#   roughness against the inside of clips.
# - **Beat-aligned clips and beat retiming.** *Paper:* retrieves and stitches only. *Here:* section
#   8 cuts clips at their music's beats; the course pipeline (`Stage1Config.tiny()`, notebooks 09
#   and 10) also warps the stitched dance so its kinematic beats land on the music's beats
#   (`mrdlib/graph/retiming.py`, ours). *Why:* fixed windows leave the beat phase to the
#   embeddings, and on new music the dance then hits the beats barely more often than chance.
#   *Measured:* section 8 prints BAS of both kinds of clips against a random walk; notebook 10
#   measures the retiming on music the course never saw.
# - **Energy term.** *Paper:* has none. *Here:* an optional term in the emission that lets loud
#   windows prefer the livelier of the clips that fit and quiet ones the calmer (`energy_weight`,
#   ours), off in every profile. *Why:* on real music the retrieved dance ignores the loudness;
#   the term costs the course world's BAS and foot contact. *Measured:* notebook 10, section 6,
#   and `benchmarks/energy.py`.
#
# </div>

# %% [markdown]
# ## Exercise
#
# Write the emission matrix yourself: `music` is (W, E), `clips` is (n, E), neither is
# normalised. Return the (W, n) matrix of $1 - \cos$. The checker compares with
# `emission_matrix`.

# %%
from mrdlib.course.exercises import attempt, check_emission


def my_emission(music, clips):
    # your code here
    return None


attempt(check_emission, my_emission)

# %% [markdown]
# <details><summary>Solution</summary>
#
# ```python
# def my_emission(music, clips):
#     m = music / np.linalg.norm(music, axis=1, keepdims=True)
#     c = clips / np.linalg.norm(clips, axis=1, keepdims=True)
#     return 1 - m @ c.T
# ```
# </details>

# %% [markdown]
# ## Summary
#
# - Stage 1 turns music of any length into `motion_mg`: windows, emissions from the contrastive
#   space, a search over the pruned graph, and stitching.
# - Viterbi is exact for costs that depend on consecutive clips only; the repetition penalty
#   needs beam search, and spreads the dance over more clips at a small cost.
# - The top-k candidates per window (min-marginals) are stage 2's retrieved motions.
# - Root alignment plus a 0.2 s joint-angle blend makes seams about as smooth as the inside of
#   clips; natural seams stay as recorded.
# - Beat-aligned clips, retimed to the music's own beats, put the dance's accents on the beat and
#   follow tempo changes.
#
# ## Recall questions
#
# Answer each from this notebook alone (fastbook's questionnaire style):
#
# 1. What is the emission $e[t, i]$ (Eq. (6.1)) and what range does it take?
# 2. Write the Viterbi recursion (Eq. (6.2)); which costs can it handle exactly?
# 3. Why does the repetition penalty need beam search?
# 4. What are the top-k candidates, and which stage uses them?
# 5. What does stitching do at a non-natural edge, and what does it leave untouched?
# 6. Why do beat-aligned clips put the dance's accents on the music's beats?
#
# ### Open project
#
# Add a stage 1 cost for the dance's energy against the music's loudness (the library's
# `energy_weight` is one form), choose its weight on one song, and check on held-out songs whether
# BAS, FID_k and the number of distinct clips improve.
#
#
# ## What's next
#
# Notebook 07 refines `motion_mg` with the diffusion model, conditioned on the music, its beats,
# the top-k candidates and the contrastive embedding.
#
# ## References
#
# - Huang, Zhang, Zhang, *MotionRAG-Diff*, 2025 (Sec. 3.2).
# - Liu et al., *TANGO*, 2024 (graph search, repetition penalty $0.1\,e^{\text{visits}}$).
# - Viterbi, *Error bounds for convolutional codes and an asymptotically optimum decoding
#   algorithm*, IEEE Trans. Information Theory, 1967.
# - Bollo, *Inertialization: High-Performance Animation Transitions in Gears of War*, GDC 2018.
# - Li et al., *AI Choreographer* (AIST++), ICCV 2021; Siyao et al., *Bailando*, CVPR 2022 (BAS).
