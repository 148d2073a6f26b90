# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Evaluate dances as the field does: FID, diversity, beat alignment and foot contact
#
# Compute every number of MotionRAG-Diff's result tables (Sec. 4): what each metric measures, the
# quirks of the public code that every published table carries, and a table in the paper's format.

# %% [markdown]
# ## Learning objectives
#
# - Compute the **kinetic** (72-D) and **geometric** (32-D) features of a dance and say what each
#   number measures.
# - Explain **FID_k, FID_g** (distance between feature distributions) and **Div_k, Div_g**
#   (spread of a generated set), and why both are normalised by the ground-truth pool.
# - Compute the **Beat Align Score** in Bailando's direction and tell it from FACT's and LODGE's.
# - Read EDGE's **PFC** as a foot-sliding-while-accelerating score.
# - Name the **quirks** (the energy-expenditure bug, fixed 1/60 s and 1/120 s steps) and say why we
#   keep them by default.
# - Produce a table in the paper's format and put it beside the published ones.
#
# ## Prerequisites
#
# - Notebook 00 (skeleton and FK) and 01 (the data, music beats). Notebooks 02-07 are not needed.
# - About 40 minutes; about 30 s of CPU.

# %% [markdown]
# ## Setup

# %%
import os

import matplotlib.pyplot as plt
import numpy as np

import mrdlib
from mrdlib import metrics
from mrdlib.course.pipeline import course_world
from mrdlib.data import aistpp
from mrdlib.metrics.fid import prepare_sequences
from mrdlib.metrics.geometric import FEATURES
from mrdlib.skeleton import SMPL24

mrdlib.setup_notebook()
DATA = os.environ.get("MRD_DATA", os.path.join("..", "data_stubs"))
REAL = os.path.join(DATA, "aistpp_real", "motions")

# %% [markdown]
# ## 1. One protocol, two families of features
#
# FID and diversity are not computed on raw joints: every dance is first summarised by two
# feature vectors, taken from one lineage of public code (fairmotion, then aistplusplus_api,
# Bailando, LODGE). Inputs are joint positions $P \in \mathbb{R}^{T \times J \times 3}$ in metres,
# y-up, $J = 24$ (SMPL) or 22 (FineDance). First, **zero start**: subtract the first frame's root
# position from everything, $P \leftarrow P - P_{0,\text{root}}$.
#
# We use two real AIST++ dances (AIST++ dataset, Google LLC, CC BY 4.0) at 60 fps.

# %%
real = [aistpp.load_motion(os.path.join(REAL, f)) for f in sorted(os.listdir(REAL))
        if f.endswith(".pkl")]
dance = real[-1].joints()             # jazz ballet, 9.6 s
print([m.meta["name"] for m in real], [m.fps for m in real], dance.shape)

# %% [markdown]
# ## 2. Kinetic features: how much each joint moves (FID_k, Div_k)
#
# With $\Delta t = 1/60$ s and the windowed velocity
# $v_i = \frac{1}{|W_i|\,\Delta t}\sum_{k \in W_i} (P_k - P_{k-1})$ over
# $W_i = \{i-2, \dots, i+2\} \cap [1, T-1]$, each joint gets three numbers:
#
# $$KE_h = \frac{1}{T-1}\sum_{i=1}^{T-1} \lVert (v_{i,x}, v_{i,z}) \rVert^2, \qquad
#   KE_v = \frac{1}{T-1}\sum_{i=1}^{T-1} v_{i,y}^2, \qquad
#   EE = \frac{1}{T-1}\sum_{i} \Big\lVert \frac{1}{|W'_i|}\sum_{k \in W'_i} a_k \Big\rVert$$
#
# ("kinetic energy" without the $\tfrac12$ and the mass, and an "energy expenditure" from the
# acceleration $a_k$, see section 7). Joint-major order gives $3 \times 24 = 72$ numbers.

# %%
k = metrics.kinetic_features(dance).reshape(24, 3)
print("kinetic features:", metrics.kinetic_features(dance).shape)
print("KE_h, KE_v, EE of the right wrist:", np.round(k[SMPL24.index("right_wrist")], 2))

# %%
fig, ax = plt.subplots(figsize=(10, 3.5))
x = np.arange(24)
ax.bar(x - 0.2, k[:, 0], 0.4, label="$KE_h$ (horizontal)")
ax.bar(x + 0.2, k[:, 1], 0.4, label="$KE_v$ (vertical)")
ax.set_yscale("log")
ax.set_xticks(x, SMPL24.names, rotation=70, fontsize=8)
ax.set_ylabel("mean squared speed (m²/s²)")
ax.set_title("Kinetic energy per joint of one AIST++ dance: hands and feet move most")
ax.legend()
fig.tight_layout()
plt.show()

# %% [markdown]
# ## 3. Geometric features: 32 yes/no questions about the pose (FID_g, Div_g)
#
# Each frame answers 32 boolean tests (Müller et al.'s relational features): *is the right hand
# in front of the body? is the left knee bent more than 70°? is the root moving fast?* The tests
# are planes through joints, angles between bones, and velocities along a direction, with
# thresholds in multiples of template body lengths (humerus $hl$ = 0.257 m, shoulder width,
# hip width). The feature is the fraction of frames on which each test fires:
# $g_n = \frac{1}{T-1}\sum_{t=1}^{T-1} [\text{test}_n(P_t, P_{t-1})]$.

# %%
tests = metrics.geometric_tests(dance)            # (T-1, 32) booleans
g = metrics.geometric_features(dance)
print("tests:", tests.shape, " features:", g.shape, " first five:", np.round(g[:5], 3))

# %%
labels = [f"{n + 1:2d} {kind}({', '.join(names)})" for n, (kind, names, _) in enumerate(FEATURES)]
fig, ax = plt.subplots(figsize=(11, 6))
ax.imshow(tests.T, aspect="auto", interpolation="nearest", cmap="Greys",
          extent=[0, len(tests) / 60, 32.5, 0.5])
ax.set_yticks(np.arange(1, 33), labels, fontsize=6.5)
ax.set_xlabel("time (s)")
ax.set_title("The 32 geometric tests firing over time (black = true), one AIST++ dance")
fig.tight_layout()
plt.show()

# %% [markdown]
# ## 4. FID and diversity, normalised by the ground-truth pool
#
# Features of both sets are standardised with the **ground-truth pool's** mean and population
# standard deviation, $F' = (F - \mu_{gt}) / (\sigma_{gt} + 10^{-10})$. Then, with the means
# $\mu$ and covariances $\Sigma$ of the two sets,
#
# $$\mathrm{FID} = \lVert \mu_1 - \mu_2 \rVert^2
#   + \operatorname{tr}\Sigma_1 + \operatorname{tr}\Sigma_2
#   - 2 \operatorname{tr}\big(\Sigma_1 \Sigma_2\big)^{1/2}, \qquad
#   \mathrm{Div} = \frac{2}{N(N-1)}\sum_{a<b} \lVert F'_a - F'_b \rVert .$$
#
# FID is small when the generated features are distributed like the real ones; Div is the mean
# pairwise distance of the generated set (a good model is about as diverse as the ground truth).
# Two checks: a set against itself, and a set shifted by a vector $c$
# ($\mathrm{FID} = \lVert c\rVert^2$).

# %%
rng = np.random.default_rng(0)
A = rng.normal(size=(200, 5))
c = np.array([1.0, 0.0, 2.0, 0.0, 0.0])
print("FID(A, A) =", round(metrics.fid(A, A), 6) + 0.0,
      "  FID(A + c, A) =", round(metrics.fid(A + c, A), 6), "  |c|^2 =", c @ c)
print("Div of the corners of a unit square:",
      round(metrics.diversity([[0, 0], [1, 0], [0, 1], [1, 1]]), 4))

# %% [markdown]
# ## 5. Beat Align Score: do the dance's accents fall on the music's beats?
#
# **Motion beats** are the moments the body briefly slows down: strict local minima of the mean
# joint speed $s_t = \frac1J\sum_j \lVert P_{t+1,j} - P_{t,j} \rVert$, smoothed by a Gaussian of
# $\sigma = 1/12$ s. **Music beats** come from librosa's beat tracker. Bailando's score matches
# **each music beat** $b \in B_m$ to its nearest motion beat:
#
# $$\mathrm{BAS} = \frac{1}{|B_m|}\sum_{b \in B_m}
#   \exp\Big(-\frac{\min_{d \in B_d} (d - b)^2}{2\sigma^2}\Big),
#   \qquad \sigma = 0.05 \text{ s (3 frames at 60 fps)}.$$
#
# We need music, so from here on we use the synthetic dance world (notebook 01), where music and
# dance share tempo and beat phase. We take the course's own world
# (`mrdlib.course.pipeline.course_world`: 48 songs of 10 s, two dancers each, 30 fps), whose test
# songs the course models never saw, so that stage 1 and stage 2 can join the table below.

# %%
world = course_world()
FPS = world.items[0].motion.fps
song = world.split("test").items[0]
joints = song.motion.joints()
music = metrics.music_beats(song.audio, song.sr)
moves = metrics.motion_beats(joints, FPS)
print(f"{song.name}: {song.tempo_bpm:.1f} bpm, {len(music)} music beats, {len(moves)} motion beats")
print("BAS (bailando):", round(metrics.beat_align_score(joints, music, FPS), 4))

# %%
speed = metrics.joint_speed(joints, FPS) * FPS          # m/s
t = np.arange(len(speed)) / FPS
fig, ax = plt.subplots(figsize=(10, 3.2))
ax.plot(t, speed, color="k", lw=1, label="smoothed mean joint speed")
ax.plot(moves, np.interp(moves, t, speed), "o", color="tab:red", label="motion beats (minima)")
for i, b in enumerate(music):
    ax.axvline(b, color="tab:blue", alpha=0.5, lw=1,
               label="music beats (librosa)" if i == 0 else None)
ax.set_xlabel("time (s)")
ax.set_ylabel("speed (m/s)")
ax.set_title("Motion beats against music beats, one synthetic song")
ax.legend(loc="upper left", fontsize=8)
fig.tight_layout()
plt.show()

# %% [markdown]
# ## 6. PFC: feet that slide while the body accelerates
#
# EDGE's Physical Foot Contact score, on joints at 30 fps: the root's acceleration $a_t$ (upward
# part clamped at 0, divided by its maximum) times the slower foot joint's horizontal
# displacement of each foot, $v^L_t = \min(v^{\text{ankle}}, v^{\text{toe}})$:
#
# $$\mathrm{PFC} = 10^4 \cdot \operatorname{mean}_t \big( v^L_t \, v^R_t \, a_t \big).$$
#
# If the body accelerates, at least one foot should be planted; both sliding is implausible.
# LODGE's foot skating ratio counts frames where a toe near the floor slides faster than 0.5 m/s.

# %%
rng = np.random.default_rng(1)
jittered = joints + rng.normal(0, 0.02, joints.shape)
print("PFC ground truth:", round(metrics.pfc(joints, FPS), 3), "  with 2 cm jitter:",
      round(metrics.pfc(jittered, FPS), 3))
print("foot skating ratio:", round(metrics.foot_skating_ratio(joints, FPS), 3), " jittered:",
      round(metrics.foot_skating_ratio(jittered, FPS), 3))

# %% [markdown]
# ## 7. The quirks, and why we keep them
#
# Published numbers are only comparable if they are computed the same way, so `protocol="bailando"`
# (the default) reproduces the public code **including its mistakes**; `protocol="corrected"`
# fixes them and every table it makes says *NOT comparable*.
#
# **The energy-expenditure bug.** The public code computes the "velocity" $v_1$ as
# `P[k] - P[k-1] / dt`: only $P_{k-1}$ is divided by $\Delta t$. For a joint at rest at distance
# $r$ from the start root, $a_k = (0 - (P - 60P)) \cdot 60 = 3540\,P$: EE measures **where** a joint
# is, about $3540 \times$ its distance from the start root, not how hard it works. That is why zero
# start is part of the metric: without it, EE would depend on where the dancer stood in the studio.

# %%
still = np.repeat(dance[:1], 60, axis=0)             # the first pose, held for one second
ee = metrics.kinetic_features(still).reshape(24, 3)[:, 2]
dist = np.linalg.norm(still[0] - still[0, 0], axis=-1)
print("EE / distance from start root, motionless pose:", np.round(ee[1:6] / dist[1:6], 3))
print("corrected protocol, same pose: max EE =",
      metrics.kinetic_features(still, protocol="corrected").max())

# %%
k_all = metrics.kinetic_features(dance).reshape(24, 3)
mean_dist = np.linalg.norm(dance - dance[:1, :1], axis=-1).mean(axis=0)
fig, ax = plt.subplots(figsize=(5, 4))
ax.plot(mean_dist, k_all[:, 2], "o", label="joints of a real dance")
ax.plot([0, mean_dist.max()], [0, 3540 * mean_dist.max()], "--", color="gray",
        label="3540 x distance")
ax.set_xlabel("mean distance from the start root (m)")
ax.set_ylabel("EE feature")
ax.set_title("The EE quirk: EE tracks position")
ax.legend(fontsize=8)
fig.tight_layout()
plt.show()

# %% [markdown]
# **Fixed time steps.** Kinetic features use $\Delta t = 1/60$ s and geometric velocity tests
# $1/120$ s *whatever the data's frame rate*: at 60 fps every geometric "fast" threshold is met at
# half the physical speed. LODGE evaluates FineDance at 30 fps with the same constants. Corrected
# features use $1/\text{fps}$:

# %%
for proto in ("bailando", "corrected"):
    g_ = metrics.geometric_features(dance, fps=60, protocol=proto)
    k_ = metrics.kinetic_features(dance, fps=60, protocol=proto)
    print(f"{proto:9s} fast(root) fires on {g_[31]:.3f} of frames; "
          f"mean EE = {k_[2::3].mean():9.1f};"
          f"  {metrics.get_protocol(proto).label}")

# %% [markdown]
# **Three BAS variants.** Bailando matches music beats to motion beats; FACT (AI Choreographer)
# matches each motion beat to its nearest music beat, which punishes a dance with extra accents;
# LODGE runs Bailando's code on 30 fps frames, so its $\sigma$ of 3 frames is 0.1 s (and its
# smoothing 1/6 s). A table must say which one it uses.
#
# **Ground-truth BAS: 0.2374 or 0.2247?** Bailando's paper reports 0.2374 for the AIST++ ground
# truth; recomputing it with the released code and data gives 0.2247 (and slightly different
# FID/Div, 17.16 / 10.66 / 8.17 / 7.49 against 17.10 / 10.60 / 8.19 / 7.45). Small differences in
# the music beats (librosa versions) and in the sets move the numbers: compare methods within one
# table, computed one way, rather than across papers to the third decimal.

# %%
for variant in metrics.BAS_VARIANTS:
    print(f"{variant:9s} BAS = {metrics.beat_align_score(joints, music, FPS, variant=variant):.4f}"
          f"   ({metrics.BAS_VARIANTS[variant].description})")

# %% [markdown]
# ## 8. The table in the paper's format
#
# The ground-truth **pool** is every dance of the synthetic world (it normalises the features and
# is the reference of FID); the rows are sets of dances for the **test songs**, scored against the
# music beats of those songs:
#
# - **Ground Truth**: the real (synthetic-world) dances of the test songs;
# - **Jittered**: the same dances with 2 cm of Gaussian noise on every joint and frame;
# - **Time-shuffled**: the same dances cut into 1 s blocks played in a random order (right poses,
#   wrong timing);
# - **Noise**: a random walk of every joint around the rest pose (no dance at all).
#
# Sets this small (16 dances) make FID large and noisy: it is the *format and the trends* we compare
# with the paper, not the values.

# %%
def block_shuffle(j, block, rng):
    """Frames of ``j`` cut into blocks of ``block`` frames, played in a random order."""
    blocks = [j[s:s + block] for s in range(0, len(j), block)]
    return np.concatenate([blocks[i] for i in rng.permutation(len(blocks))])


def random_walk(n_frames, rng):
    rest = SMPL24.rest_joints() + np.array([0.0, 0.95, 0.0])
    return rest + np.cumsum(rng.normal(0, 0.01, (n_frames, 24, 3)), axis=0)


test = world.split("test").items
pool = [s.motion.joints() for s in world.items]
gt = [s.motion.joints() for s in test]
beats = [metrics.music_beats(s.audio, s.sr) for s in test]
rng = np.random.default_rng(8)
rows = {
    "Ground Truth": gt,
    "Jittered": [j + rng.normal(0, 0.02, j.shape) for j in gt],
    "Time-shuffled": [block_shuffle(j, int(FPS), rng) for j in gt],
    "Noise": [random_walk(len(j), rng) for j in gt],
}
print(len(pool), "dances in the pool;", len(gt), "test dances of",
      len({s.latents["song"] for s in test}), "songs")


# %% [markdown]
# The methods join the table: a **random walk** on the pruned motion graph (stitched like stage 1),
# **Stage 1** (`motion_mg`), **Stage 2** (`motion_diff`, the course setting of
# `mrdlib.profiles.Profile.tiny().refine`) and the **diffusion-only** baseline (the same denoiser
# trained with the same budget but without the retrieved candidates, sampled from noise): the
# comparison the paper makes against EDGE. Each dances every test song once.

# %%
def method_rows(test_songs):
    """Generated rows of the methods, {name: list of (T, 24, 3) joints}, one per test song."""
    from mrdlib.course import zoo
    from mrdlib.course.pipeline import MotionRAGDiff
    from mrdlib.diffusion.refine import refine

    pipe = MotionRAGDiff.fit()                      # the course models (zoo cache)
    only = zoo.diffusion(retrieval=False)           # the diffusion-only baseline
    out = {"Random walk": [], "Stage 1": [], "Stage 2": [], "Diffusion only": []}
    for i, s in enumerate(test_songs):
        g = pipe.generate(s.audio, s.sr, stage=2, seed=i)
        out["Random walk"].append(pipe.random_walk(len(g.motion), seed=i).joints())
        out["Stage 1"].append(g.motion_mg.joints())
        out["Stage 2"].append(g.motion.joints())
        out["Diffusion only"].append(refine(None, g.music_features, None, only, seed=i,
                                            use_retrieval=False, smooth_frames=2.0).joints())
    return out


rows.update(method_rows(test))
table = metrics.evaluate(rows, pool, music_beats=beats, fps=FPS,
                         caption="Synthetic world, 16 test dances (tiny profile).")
print(table.to_markdown())

# %% [markdown]
# How to read the method rows (the stored run; re-run and compare). Stage 1 beats the random walk
# on BAS: the contrastive emissions pick clips whose beats fit the music. The random walk can
# still score a *lower* FID_k: it samples clips uniformly, so its kinetic statistics resemble the
# pool's, while retrieval concentrates on the clips that match (see Div_k). Stage 2, the course's
# light SDEdit refinement with a minutes-trained tiny model, trails stage 1, so the paper's
# "stage 2 improves on stage 1" is **not** reproduced at this budget; the retrieval-conditioned
# model does beat the diffusion-only baseline on FID_k and PFC, the comparison the paper makes
# against EDGE. Treat all of it as a lesson in reading the format, not as evidence about the paper.
#
# **Why is FID_g astronomically large for some rows?** Another property of the protocol: the
# features are divided by the pool's standard deviation plus $10^{-10}$. A geometric test that
# never fires on any ground-truth dance has $\sigma = 0$, so a generated set on which it fires even
# once gets a normalised feature of order $10^{9}$. The synthetic dancers never move a joint as fast
# as the jitter does, never lie down, and so on:

# %%
pool_60, _ = prepare_sequences(pool, "pool", FPS)       # the 60 fps view the table used
G_pool = metrics.feature_matrix(pool_60, "geometric")
print("geometric tests that never vary in the pool:",
      (np.flatnonzero(G_pool.std(axis=0) == 0) + 1).tolist())
print("the same tests in the jittered set, mean firing rate:",
      np.round(metrics.feature_matrix(prepare_sequences(rows["Jittered"], "j", FPS)[0], "geometric")
               [:, G_pool.std(axis=0) == 0].mean(axis=0), 3).tolist())

# %% [markdown]
# The published FID_g values are finite, so on the real AIST++ pool every test varies. The lesson
# for small or synthetic pools: read FID_g together with the list above. (PFC is exactly 0 for
# the synthetic ground truth because its dancers keep one foot perfectly planted.)
#
# The published tables, for comparison of format and trends (stored in `mrdlib.metrics.evaluate`;
# see References):

# %%
print(metrics.PUBLISHED_AISTPP.to_markdown())
print()
print(metrics.PUBLISHED_FINEDANCE.to_markdown())

# %%
fig, axes = plt.subplots(1, 3, figsize=(11, 3.2))
names = list(table.rows)
for ax, col in zip(axes, ("FID_k", "BAS", "PFC")):
    ax.bar(names, [table.value(n, col) for n in names], color="tab:gray")
    ax.set_title(col + (" (lower is better)" if col != "BAS" else " (higher is better)"))
    ax.tick_params(axis="x", rotation=30, labelsize=8)
fig.suptitle("Each metric sees something else: shuffling hurts FID_k and BAS, "
             "jitter and cuts hurt PFC")
fig.tight_layout()
plt.show()

# %% [markdown]
# The JSON form keeps the protocol and the BAS variant beside the numbers:

# %%
d = table.to_dict()
print({k: d[k] for k in ("columns", "protocol", "comparable", "bas_variant")})

# %% [markdown]
# ## Exercise
#
# Implement Bailando's BAS for one sequence from its beat times: for every music beat, find the
# nearest motion beat, score $\exp(-\Delta^2 / 2\sigma^2)$ with $\sigma = 0.05$ s, and average
# over the music beats. Use music beats before the last motion frame only, as the library does
# (here they already are). The checker compares your number with `metrics.beat_align_score`.

# %%
def my_bas(motion_beats_s, music_beats_s, sigma_s=0.05):
    """Bailando's Beat Align Score from beat times in seconds. Replace the line below."""
    return 0.0


def check_exercise():
    ex_song = world.split("test").items[1]
    ex_joints = ex_song.motion.joints()
    ex_music = metrics.music_beats(ex_song.audio, ex_song.sr)
    ex_music = ex_music[ex_music < (len(ex_joints) - 1) / FPS]
    expected = metrics.beat_align_score(ex_joints, ex_music, FPS)
    got = my_bas(metrics.motion_beats(ex_joints, FPS), ex_music)
    if abs(got - expected) < 1e-9:
        print("Exercise: correct, your BAS equals the library's.")
    else:
        print(f"Exercise: not yet (your function returns {got:.4f}); "
              "see the equation in section 5.")


check_exercise()

# %% [markdown]
# <details><summary>Solution</summary>
#
# ```python
# def my_bas(motion_beats_s, music_beats_s, sigma_s=0.05):
#     d = np.asarray(motion_beats_s)[None, :] - np.asarray(music_beats_s)[:, None]
#     return float(np.exp(-(d ** 2).min(axis=1) / (2 * sigma_s ** 2)).mean())
# ```
# </details>

# %% [markdown]
# ## Summary
#
# - Kinetic features (72-D) measure how much each joint moves; geometric features (32-D) how often
#   32 pose relations hold. FID compares their distributions, Div their spread; both are
#   normalised by the ground-truth pool.
# - BAS rewards motion beats on music beats (Bailando: each music beat looks for a motion beat);
#   PFC penalises both feet sliding while the body accelerates.
# - The default protocol keeps the public code's quirks (EE bug, 1/60 and 1/120 s) so our numbers
#   mean what the papers' numbers mean; the corrected protocol is for teaching only.
# - Small sets give large, noisy FIDs; compare methods within one table and one protocol.
#
# ## What's next
#
# Notebook 09 runs the whole system on new music of any length and scores stage 1 and stage 2
# with these metrics; `mrd evaluate` writes the same table as markdown and JSON.
#
# ## References
#
# - Huang, Zhang, Zhang. *A Retrieval-Augmented Diffusion Framework for Long-Term Music-to-Dance
#   Generation* (MotionRAG-Diff), 2025: Sec. 4, Tables 1 and 2.
# - Siyao et al. *Bailando: 3D Dance Generation by Actor-Critic GPT with Choreographic Memory*,
#   CVPR 2022 (FID_k/g, Div_k/g, BAS as used here); Bailando++, TPAMI 2023.
# - Li, Yang, Ross, Kanazawa. *AI Choreographer: Music Conditioned 3D Dance Generation with AIST++*
#   (FACT), ICCV 2021: the features' lineage, FACT's BAS direction.
# - Tseng, Castellon, Liu. *EDGE: Editable Dance Generation from Music*, CVPR 2023 (PFC).
# - Li et al. *Lodge: A Coarse to Fine Diffusion Network for Long Dance Generation*, CVPR 2024;
#   Lodge++, 2025 (FineDance protocol, foot skating ratio).
# - Müller, Röder, Clausen. *Efficient Content-Based Retrieval of Motion Capture Data*,
#   SIGGRAPH 2005 (relational geometric features).
# - AIST++ dataset, Google LLC, CC BY 4.0, https://google.github.io/aistplusplus_dataset/
