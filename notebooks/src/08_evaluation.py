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
# - Run the **condition ablation** of stage 2 (each of the four conditions replaced by its learned
#   null) and read which conditions the trained model relies on.
#
# ## Prerequisites
#
# - Notebook 00 (skeleton and FK) and 01 (the data, music beats); notebook 07 (stage 2) for
#   sections 8-9. The course models ship with mrdlib (`mrdlib/course/models/`).
# - About 45 minutes; about a minute of CPU.

# %% [markdown]
# ## Setup

# %%
import json
import os

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import HTML, Markdown, display

import mrdlib
from mrdlib import metrics, profiles
from mrdlib.course import zoo
from mrdlib.course.pipeline import MotionRAGDiff, course_world
from mrdlib.data import aistpp
from mrdlib.diffusion import CONDITIONS, ddim_timesteps, refine
from mrdlib.metrics.evaluate import DIGITS
from mrdlib.metrics.fid import prepare_sequences
from mrdlib.metrics.geometric import FEATURES
from mrdlib.render import figures, style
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
#   EE = \frac{1}{T-1}\sum_{i} \Big\lVert \frac{1}{|W'_i|}\sum_{k \in W'_i} a_k \Big\rVert \tag{8.1}$$
#
# ("kinetic energy" without the $\tfrac12$ and the mass, and an "energy expenditure" from the
# acceleration $a_k$, see section 7). Joint-major order gives $3 \times 24 = 72$ numbers.

# %%
k = metrics.kinetic_features(dance).reshape(24, 3)
print("kinetic features:", metrics.kinetic_features(dance).shape)
print("KE_h, KE_v, EE of the right wrist:", np.round(k[SMPL24.index("right_wrist")], 2))

# %%
fig, ax = plt.subplots(figsize=(12, 4.6), layout="constrained")
x = np.arange(24)
ax.bar(x - 0.2, k[:, 0], 0.4, label="$KE_h$ (horizontal)", color=style.color("stage1"))
ax.bar(x + 0.2, k[:, 1], 0.4, label="$KE_v$ (vertical)", color=style.color("accent"))
ax.set_yscale("log")
ax.set_xticks(x, SMPL24.names, rotation=70, ha="right", rotation_mode="anchor")
ax.set_ylabel("mean squared speed (m²/s²)")
ax.set_title("Kinetic energy per joint of one AIST++ dance: hands and feet move most")
style.legend_outside(ax)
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
fig, ax = plt.subplots(figsize=(12, 10), layout="constrained")
ax.imshow(tests.T, aspect="auto", interpolation="nearest", cmap=style.CMAP_BINARY,
          extent=[0, len(tests) / 60, 32.5, 0.5])
ax.set_yticks(np.arange(1, 33), labels, fontsize=style.MIN_FONT_PT)
ax.set_xlabel("time (s)")
ax.set_title("The 32 geometric tests firing over time (black = true), one AIST++ dance")
ax.grid(False)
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
#   \mathrm{Div} = \frac{2}{N(N-1)}\sum_{a<b} \lVert F'_a - F'_b \rVert . \tag{8.2}$$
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
#   \qquad \sigma = 0.05 \text{ s (3 frames at 60 fps)}. \tag{8.3}$$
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
fig, ax = plt.subplots(figsize=(11, 3.6), layout="constrained")
ax.plot(t, speed, color=style.color("ground_truth"), lw=1.2, label="smoothed mean joint speed")
ax.plot(moves, np.interp(moves, t, speed), "o", color=style.color("motion_beats"), ms=7,
        label="motion beats (minima)")
for i, b in enumerate(music):
    ax.axvline(b, color=style.color("music_beats"), alpha=0.7, lw=1.2,
               label="music beats (librosa)" if i == 0 else None)
ax.set_xlabel("time (s)")
ax.set_ylabel("speed (m/s)")
ax.set_title("Motion beats against music beats, one synthetic song")
style.legend_outside(ax)
plt.show()

# %% [markdown]
# ## 6. PFC: feet that slide while the body accelerates
#
# EDGE's Physical Foot Contact score, on joints at 30 fps: the root's acceleration $a_t$ (upward
# part clamped at 0, divided by its maximum) times the slower foot joint's horizontal
# displacement of each foot, $v^L_t = \min(v^{\text{ankle}}, v^{\text{toe}})$:
#
# $$\mathrm{PFC} = 10^4 \cdot \operatorname{mean}_t \big( v^L_t \, v^R_t \, a_t \big). \tag{8.4}$$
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
fig, ax = plt.subplots(figsize=(8, 4.4), layout="constrained")
ax.plot(mean_dist, k_all[:, 2], "o", color=style.color("stage1"), label="joints of a real dance")
ax.plot([0, mean_dist.max()], [0, 3540 * mean_dist.max()], "--", color=style.color("neutral"),
        label="3540 x distance")
ax.set_xlabel("mean distance from the start root (m)")
ax.set_ylabel("EE feature")
ax.set_title("The EE quirk: EE tracks position")
style.legend_outside(ax)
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
# The methods join the table, each dancing every test song once:
#
# - a **random walk** on the pruned motion graph (stitched like stage 1, blind to the music);
# - **Stage 1** (`motion_mg`, retrieval on the graph);
# - **Stage 2** (`motion_diff`) at the **course setting** `pipe.profile.refine`
#   (`mrdlib.profiles.Profile.tiny().refine`): SDEdit, i.e. `motion_mg` noised to step $t_s$ of
#   the model's $T$ training steps and denoised by a few deterministic DDIM steps with
#   classifier-free guidance, all four conditions fused (`docs/STAGE2.md`);
# - the **diffusion-only** baseline: the same denoiser recipe and training budget without the
#   retrieved candidates, sampled **from pure noise** with the paper's setting
#   (`Profile.paper().refine`), the comparison the paper makes against EDGE.
#
# The cell prints both settings and the timesteps they run.

# %%
pipe = MotionRAGDiff.fit()                          # the course models (zoo cache)
only = zoo.diffusion(retrieval=False)               # the diffusion-only baseline
COURSE = pipe.profile.refine                        # Stage 2 in the table
PAPER = profiles.Profile.paper().refine             # how the diffusion-only baseline samples
T_TRAIN, STEPS = pipe.diffusion.cfg.n_train_steps, pipe.diffusion.cfg.sample_steps
print("Stage 2 (course):       ", COURSE.options())
print("   timesteps:", ddim_timesteps(T_TRAIN, COURSE.steps, COURSE.strength), "of T =", T_TRAIN)
print("Diffusion only (paper): ", PAPER.options())
print("   timesteps:", ddim_timesteps(T_TRAIN, STEPS, PAPER.strength))


def method_rows(test_songs):
    """Generated rows of the methods, {name: list of (T, 24, 3) joints}, one per test song."""
    out = {"Random walk": [], "Stage 1": [], "Stage 2": [], "Diffusion only": []}
    for i, s in enumerate(test_songs):
        g = pipe.generate(s.audio, s.sr, stage=2, seed=i)
        out["Random walk"].append(pipe.random_walk(len(g.motion), seed=i).joints())
        out["Stage 1"].append(g.motion_mg.joints())
        out["Stage 2"].append(g.motion.joints())
        out["Diffusion only"].append(refine(None, g.music_features, None, only, seed=i,
                                            use_retrieval=False, **PAPER.options()).joints())
    return out


rows.update(method_rows(test))
table = metrics.evaluate(rows, pool, music_beats=beats, fps=FPS,
                         caption="Synthetic world, 16 test dances (tiny profile).")
print(table.to_markdown())

# %% [markdown]
# **Which beats BAS counts.** The protocol scores BAS against librosa's one-tempo tracker
# (`metrics.music_beats`). The pipeline retimes stage 1 onto another tracker's beats, a local
# tempo per frame checked against the kick drum (`Music.dance_beats`, notebook 10). The synthetic
# world knows its exact beats, so the next cell scores the protocol's tracker against them and
# each row's BAS against both.

# %%
import mir_eval  # noqa: E402

exact = [np.asarray(s.beat_times) for s in test]
tracker_f = [mir_eval.beat.f_measure(mir_eval.beat.trim_beats(e), mir_eval.beat.trim_beats(b))
             for e, b in zip(exact, beats)]
off = [s.name for s, f in zip(test, tracker_f) if f < 0.5]
print(f"{'row':14s} BAS (protocol beats)  BAS (exact beats)")
bas_pair = {}
for name in ("Ground Truth", "Stage 1", "Stage 2"):
    bas_pair[name] = [float(np.mean([metrics.beat_align_score(j, b, FPS)
                                     for j, b in zip(rows[name], bb)])) for bb in (beats, exact)]
    print(f"{name:14s} {bas_pair[name][0]:20.4f} {bas_pair[name][1]:18.4f}")
display(Markdown(
    f"The protocol's tracker is off the exact beats (F-measure under 0.5) on {len(off)} of "
    f"{len(test)} test songs ({', '.join(sorted({n.split('_')[0] for n in off})) or 'none'}). "
    f"Against the exact beats stage 1 scores {bas_pair['Stage 1'][1]:.4f}, against the "
    f"protocol's {bas_pair['Stage 1'][0]:.4f}: where the two trackers disagree, the table's BAS "
    f"penalises a dance for following the true beats."))

# %% [markdown]
# How to read the method rows. The comparisons below are written by the next cell from the
# table's own numbers (a change under 1 % counts as tied), so they always match the table above.
# With 16 dances and a minutes-trained tiny model, treat them as a lesson in reading the format,
# not as evidence about the paper.

# %%
#: +1: higher is better; -1: lower is better (Div is "closer to the ground truth", left out).
SENSE = {"FID_k": -1, "FID_g": -1, "BAS": +1, "PFC": -1}


def verdict(col, new, ref, tol=0.01):
    """'better', 'worse' or 'tied' for ``new`` against ``ref`` on metric ``col``."""
    gain = SENSE[col] * (new - ref) / max(abs(ref), 1e-12)
    return "better" if gain > tol else "worse" if gain < -tol else "tied"


def versus(a, b, cols, get):
    """'FID_k 37.27 against 20.89 (worse), ...': row ``a`` against row ``b``."""
    return ", ".join(f"{c} {get(a, c):.{DIGITS[c]}f} against {get(b, c):.{DIGITS[c]}f} "
                     f"({verdict(c, get(a, c), get(b, c))})" for c in cols)


v = table.value
s2_vs_s1 = [verdict(c, v("Stage 2", c), v("Stage 1", c)) for c in ("FID_k", "BAS", "PFC")]
display(Markdown("\n".join([
    f"- **Stage 1 against the random walk**: "
    f"{versus('Stage 1', 'Random walk', ['BAS', 'FID_k'], v)}."
    + (" The walk samples clips uniformly, so its kinetic statistics resemble the pool's, while "
       "retrieval concentrates on the clips that match the music (compare Div_k)."
       if verdict("FID_k", v("Stage 1", "FID_k"), v("Random walk", "FID_k")) == "worse" else ""),
    f"- **Stage 2 against stage 1**: {versus('Stage 2', 'Stage 1', ['FID_k', 'BAS', 'PFC'], v)}."
    f" The paper's \"stage 2 improves on stage 1\" holds here on {s2_vs_s1.count('better')} of "
    "these 3 metrics.",
    f"- **Stage 2 against diffusion only**: "
    f"{versus('Stage 2', 'Diffusion only', ['FID_k', 'BAS', 'PFC'], v)}. These two rows differ "
    "in two ways (retrieval, and SDEdit against sampling from noise); section 9 separates them.",
])))

# %% [markdown]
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
# ### Tables 1 and 2 in the paper's format
#
# `metrics.paper_table` prints a table as the paper does: the columns grouped under *Motion
# Quality* (FID_k, FID_g) and *Motion Diversity* (Div_k, Div_g), then BAS and PFC; an arrow beside
# each metric (↓ lower is better, ↑ higher is better, → closer to the ground truth is better);
# the best value of a column in bold and the runner-up underlined. The published rows are the
# constants `metrics.TABLE1_AISTPP` and `metrics.TABLE2_FINEDANCE`, each row with its source; a
# cell we have no source for stays empty, and the notes under the table list those cells.
#
# Our rows (the methods of the table above, on the synthetic world) sit in a block of their own.
# They come from different data, so they are **never ranked together with the published rows**:
# the bold and underlined marks are given within the published block and within ours, each block
# measuring Div against its own Ground Truth row (which is not ranked). The controls (jittered,
# time-shuffled, noise) stay in the table above. The course computes no FineDance rows, so
# Table 2 holds the published block only.

# %%
OURS = ["Ground Truth", "Random walk", "Stage 1", "Stage 2", "Diffusion only"]
table1 = metrics.paper_table(metrics.TABLE1_AISTPP, table, ours_rows=OURS)
table2 = metrics.paper_table(metrics.TABLE2_FINEDANCE)
display(HTML(table1.to_html()))
display(HTML(table2.to_html()))

# %% [markdown]
# The same tables as markdown (what `mrd evaluate` users paste into a report), and which cells
# were not transcribed:

# %%
print(table1.to_markdown(), end="\n\n")
for t_ in (metrics.TABLE1_AISTPP, metrics.TABLE2_FINEDANCE):
    empty = t_.not_transcribed()
    print(f"{t_.title}: {len(empty)} empty published cells of "
          f"{len(t_.rows) * len(metrics.PAPER_COLUMNS)}")

# %%
names = list(table.rows)
figures.metric_bars({col: {n: table.value(n, col) for n in names} for col in ("FID_k", "BAS", "PFC")},
                    better={"FID_k": "lower", "BAS": "higher", "PFC": "lower"},
                    units={"FID_k": "Fréchet distance (kinetic features)",
                           "BAS": "beat align score (0 to 1)", "PFC": "PFC (EDGE's scale, 10⁴ ×)"},
                    title="Each metric sees something else (the table above, one bar per row)")
plt.show()

# %% [markdown]
# The JSON form keeps the protocol and the BAS variant beside the numbers:

# %%
d = table.to_dict()
print({k: d[k] for k in ("columns", "protocol", "comparable", "bas_variant")})

# %% [markdown]
# ## 9. The condition ablation
#
# Stage 2 fuses four conditions (`mrdlib.diffusion.CONDITIONS`): the music features, the beat
# features, the retrieved top-K candidates and the contrastive music embedding. Which of them does
# the trained model actually use? The model was trained with each condition dropped to its
# **learned null** $\varnothing_i$ independently (the condition dropout that classifier-free
# guidance needs), so one condition can be taken away at inference:
# `refine(..., nulled=("music",))` replaces it by its null in the *conditional* branch,
#
# $$\hat{x}_0 = \hat{x}_0(x_t, t, \varnothing) + w \big(\hat{x}_0(x_t, t, c_{-i}) -
#   \hat{x}_0(x_t, t, \varnothing)\big), \qquad
#   c_{-i} = c \text{ with condition } i \text{ replaced by } \varnothing_i , \tag{8.5}$$
#
# and `pipe.generate(..., nulled=(c,))` passes it through. Nothing is retrained: it is the same
# network with one input taken away. A condition **helps** if taking it away makes the dance
# worse.
#
# First, live, on the 16 test songs at the course setting. Besides the table's metrics, the last
# column is the mean joint distance of each row to the full output, in millimetres: how far
# taking the condition away moves the dance at all.

# %%
def change_mm(seqs, ref):
    """Mean joint distance (mm) between two lists of (T, J, 3) dances."""
    return 1000 * float(np.mean([np.linalg.norm(a - b, axis=-1).mean() for a, b in zip(seqs, ref)]))


CHANGE = "to full (mm)"
ablated = {"full": rows["Stage 2"]}                   # the table's Stage 2: nothing nulled
for c in CONDITIONS:
    ablated[f"no {c}"] = [pipe.generate(s.audio, s.sr, stage=2, seed=i, nulled=(c,)).motion.joints()
                          for i, s in enumerate(test)]
live = metrics.evaluate(ablated, pool, music_beats=beats, fps=FPS, caption="Condition ablation, "
                        "course setting, 16 test dances (tiny profile).")
for name, seqs in ablated.items():
    live.rows[name][CHANGE] = change_mm(seqs, ablated["full"])
live.columns = metrics.COLUMNS + (CHANGE,)
print(live.to_markdown())


# %%
def ablation_verdict(get, conditions, cols=("FID_k", "BAS", "PFC")):
    """Markdown lines: for each condition, what taking it away does to ``cols`` (``get(row,
    col)``), and the lists of conditions that help, hurt or are mixed."""
    lines, groups = [], {"help": [], "hurt": [], "are mixed or have no clear effect": []}
    for c in conditions:
        says = [verdict(col, get(f"no {c}", col), get("full", col)) for col in cols]
        helps, hurts = says.count("worse"), says.count("better")   # the dance without c is ...
        group = ("help" if helps > hurts else "hurt" if hurts > helps
                 else "are mixed or have no clear effect")
        groups[group].append(f"**{c}**")
        lines.append(f"- without **{c}**: " + ", ".join(
            f"{col} {get('full', col):.{DIGITS[col]}f} → {get(f'no {c}', col):.{DIGITS[col]}f} "
            f"({v_})"
            for col, v_ in zip(cols, says))
            + f"; the dance moves by {get(f'no {c}', CHANGE):.1f} mm.")
    summary = "; ".join(f"conditions that {k}: {', '.join(v) if v else 'none'}"
                        for k, v in groups.items())
    return lines + [f"- A condition helps when taking it away worsens more of {', '.join(cols)} "
                    f"than it improves. Here: {summary}."]


display(Markdown("Live, course setting (taking a condition away and the metric got worse = "
                 "the condition helps; a change under 1 % is tied):\n\n"
                 + "\n".join(ablation_verdict(live.value, CONDITIONS))))

# %% [markdown]
# ### The benchmark: 32 held-out songs, three training seeds, and the noise band
#
# Sixteen songs and one trained model give noisy numbers, and a difference is only an effect if
# it is larger than that noise. `python benchmarks/diffusion.py` scores 32 held-out songs and
# trains every trained row with three seeds (the shipped models are seed 0). It measures the
# noise band of a FID_k difference between two rows by a **per-song swap test**: for each song
# the two rows' dances are swapped with probability one half, and the difference of the two
# FID_k is recorded; repeated, that is how large the difference is when nothing differs. A
# difference inside the band (its 95% quantile) is a tie. The rows include what stage 2 must
# beat to earn its place: stage 1 with the same IK foot clean-up (`stage1_ik`), and stage 2 with
# its network's output set to zero (`wiener_ik`: the linear denoiser inside the model and the
# IK). It writes `benchmarks/results/diffusion.json`; this cell only reads the file.

# %%
with open(os.path.join("..", "benchmarks", "results", "diffusion.json")) as fh:
    bench = json.load(fh)
bands = {"course": bench["fid_k_bands"]["stage2_vs_stage1_ik"]["band"],
         "from noise": bench["fid_k_bands"]["from_noise_vs_diffusion_only"]["band"]}
ROWS = ["ground_truth", "stage1", "stage1_ik", "wiener_ik", "stage2", "stage2_mismatched",
        *[f"stage2_no_{c}" for c in CONDITIONS], "concat_fusion", "stage2_from_noise",
        "stage2_from_noise_no_candidates", "diffusion_only"]
print(f"{bench['n_test_songs']} held-out songs; FID_k noise band (95%, per-song swap test): "
      f"+-{bands['course']:.1f} between course rows, +-{bands['from noise']:.1f} between "
      f"from-noise rows")
print(f"{'row':32s} {'FID_k':>7s} {'seeds':>20s} {'FID_g':>9s} {'BAS':>6s} {'PFC':>7s} "
      f"{'to stage 1':>11s}")
for name in ROWS:
    r = bench["rows"][name]
    seeds = " ".join(f"{v:.1f}" for v in r["fid_k_seeds"]) if len(r["fid_k_seeds"]) > 1 else ""
    print(f"{name:32s} {r['fid_k']:7.1f} {seeds:>20s} {r['fid_g']:9.3g} {r['bas']:6.3f} "
          f"{r['pfc']:7.4f} {r['change_mm']:8.1f} mm")


# %%
def against(a, b):
    """Row ``a`` against row ``b`` on FID_k, read with its setting's band: 'better', 'worse' or
    'tied'."""
    d = bench["rows"][a]["fid_k"] - bench["rows"][b]["fid_k"]
    band = bands["from noise" if "from_noise" in a else "course"]
    return "tied" if abs(d) <= band else ("better" if d < 0 else "worse")


COMPARE = [("stage2", "stage1_ik", "the course stage 2 against stage 1 with the IK clean-up"),
           ("stage2", "wiener_ik", "the network against its linear denoiser alone (+ IK)"),
           ("stage2", "stage2_mismatched", "own conditions against another song's"),
           *[("stage2", f"stage2_no_{c}", f"with {c} against without") for c in CONDITIONS],
           ("stage2", "concat_fusion", "pairwise fusion against plain concatenation"),
           ("stage2_from_noise", "stage2_from_noise_no_candidates",
            "from noise, with candidates against without"),
           ("stage2_from_noise", "diffusion_only",
            "from noise, retrieval-conditioned against the diffusion-only model")]
lines = [f"- {text}: FID_k {bench['rows'][a]['fid_k']:.1f} against "
         f"{bench['rows'][b]['fid_k']:.1f}, **{against(a, b)}**" for a, b, text in COMPARE]
display(Markdown(f"FID_k read with the bands (course rows +-{bands['course']:.1f}, from-noise "
                 f"rows +-{bands['from noise']:.1f}):\n\n" + "\n".join(lines)))

# %%
with style.style():
    fig, ax = plt.subplots(figsize=(13, 5.2), layout="constrained")
    ref = bench["rows"]["stage1_ik"]["fid_k"]
    ax.axhspan(ref - bands["course"], ref + bands["course"], color="0.88", zorder=0,
               label="stage1_ik +- the course rows' noise band")
    for i, name in enumerate(ROWS[1:]):
        r = bench["rows"][name]
        ax.scatter(np.full(len(r["fid_k_seeds"]), i), r["fid_k_seeds"], color="0.35", s=22,
                   zorder=3)
        ax.bar(i, r["fid_k"], color=style.CYCLE[i % len(style.CYCLE)], alpha=0.75)
    ax.set_xticks(range(len(ROWS) - 1), [n.replace("stage2_", "s2 ").replace("_", " ")
                                          for n in ROWS[1:]], rotation=35, ha="right")
    ax.set_yscale("log")
    ax.set_ylabel("FID_k (bars: mean over seeds; dots: each seed)")
    ax.set_title("benchmarks/diffusion.py: 32 held-out songs")
    ax.legend(loc="upper left")
    plt.show()

# %% [markdown]
# Read the lines above, not the bars alone: a bar outside the grey band is not yet an effect;
# the printed verdict is. Most differences among the course rows are ties: stage 2's network
# has not been shown to do anything the linear denoiser and the IK do not. Notebook 07
# (section 9) shows why the candidates cannot help in this world: on held-out windows, removing
# them leaves the reconstruction error where it was.

# %% [markdown]
# <div style="border: 2px solid #1b6ca8; border-radius: 6px; padding: 0.6em 1em;">
#
# **Where this differs from the paper**
#
# Each item: what the paper does, what this notebook does, why, and where the effect is measured
# (the list for the whole course: `docs/DEVIATIONS.md`).
#
# - **Test set.** *Paper:* scores the AIST++ and FineDance test sets. *Here:* held-out songs of the
#   synthetic world; sections 2 to 6 illustrate the features on two real AIST++ takes. *Why:* the
#   course's data (notebook 01). *Measured:* section 8 prints the table; `benchmarks/diffusion.py`
#   scores 32 held-out songs.
# - **Stage 2.** *Paper:* samples every window from pure noise; the retrieval enters only as a
#   condition. *Here:* the course's stage 2 starts from `motion_mg` (SDEdit at a small $t_s$, a few
#   deterministic DDIM steps, constant guidance: `Profile.tiny().refine`); the benchmark's
#   from-noise rows are the paper's setting with the same model. *Why:* that setting measured best
#   for the minutes-trained tiny model (`docs/STAGE2.md`). *Measured:* the last line of section 9
#   compares stage 1 with stage 2 from noise.
# - **The ablation.** *Paper:* compares separately trained variants. *Here:* each condition is
#   nulled at inference in the one trained model (`nulled=(...)`), three training seeds each;
#   only the plain-concatenation row is a retrained model. *Why:* one training run per variant
#   does not fit the course's time. *Measured:* section 9 prints the ablation with its noise
#   band; it measures how much the model relies on a condition, not what a model trained
#   without it would learn.
# - **Protocol quirks.** *Paper:* reports numbers computed with the public code. *Here:* the same
#   quirks by default (section 7); a corrected protocol for teaching only. *Why:* so that our
#   numbers mean what the papers' numbers mean. *Measured:* section 7 prints both protocols on the
#   same dances.
# - **Foot clean-up and retiming.** *Paper:* none. *Here:* the course's stage 1 is beat-retimed and
#   its stage 2 has the foot clean-up (notebooks 06 and 07); both change BAS and PFC. *Why:* see
#   notebooks 06 and 07. *Measured:* notebook 10 measures both on new music.
#
# </div>

# %% [markdown]
# ## Exercise
#
# Implement Bailando's BAS for one sequence from its beat times: for every music beat, find the
# nearest motion beat, score $\exp(-\Delta^2 / 2\sigma^2)$ with $\sigma = 0.05$ s, and average
# over the music beats. Use music beats before the last motion frame only, as the library does
# (here they already are). The checker compares your number with the library's on random beats.

# %%
from mrdlib.course.exercises import attempt, check_bas


def my_bas(motion_beats_s, music_beats_s, sigma_s=0.05):
    """Bailando's Beat Align Score from beat times in seconds. Replace the line below."""
    return 0.0


attempt(check_bas, my_bas)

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
# - Tables in the paper's format group the metrics, print which way is better, and mark the best
#   and runner-up within a block of rows computed on the same data, never across data sets.
# - The condition ablation nulls one condition at inference (`nulled=(...)`) and scores the
#   result; the benchmark (`benchmarks/diffusion.py`) repeats it on 32 songs at the course
#   setting and from noise, with a retrained plain-concatenation fusion beside it.
#
# ## Recall questions
#
# Answer each from this notebook alone (fastbook's questionnaire style):
#
# 1. What do the 72 kinetic features and the 32 geometric features describe?
# 2. How are FID and Div normalised, and by which pool?
# 3. In BAS (Eq. (8.3)), which beats look for which, and why does the direction matter?
# 4. What does PFC (Eq. (8.4)) multiply, and why does it penalise both feet sliding while the body
#    accelerates?
# 5. Which quirks of the public code does the default protocol keep, and why?
# 6. Why are FIDs on small sets large and noisy?
# 7. What does nulling a condition at inference measure, and what does it not?
# 8. In the paper-format tables, what do the arrows say, and why are the published rows and ours
#    marked best and runner-up separately?
#
# ### Open project
#
# Measure how FID_k and FID_g shrink with the size of the generated set: score stage 1 on held-out
# songs with growing numbers of songs and plot the mean and spread of each metric; from how many
# songs on do two methods' differences become trustworthy?
#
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
# - Meng et al. *SDEdit: Guided Image Synthesis and Editing with Stochastic Differential
#   Equations*, ICLR 2022 (the course's stage-2 setting); Ho, Salimans. *Classifier-Free Diffusion
#   Guidance*, 2022 (the learned nulls the condition ablation uses).
# - AIST++ dataset, Google LLC, CC BY 4.0, https://google.github.io/aistplusplus_dataset/
