# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Refine a retrieved dance with diffusion: noise, denoise, fuse four conditions
#
# Stage 2 of MotionRAG-Diff: an EDGE-style diffusion transformer, conditioned through a pairwise
# fusion of music, beats, the retrieved candidates and the music embedding, turns `motion_mg`
# into `motion_diff`, for music of any length. This notebook runs the stage 2 that the course
# ships: a light SDEdit refinement of `motion_mg` (the *course setting*), beside the paper's
# generation from pure noise.

# %% [markdown]
# ## Learning objectives
#
# - Run the forward process $q(x_t \mid x_0)$ on a dance and see what each noise level leaves.
# - Read the four training losses ($L_\text{simple}$, $L_\text{pos}$, $L_\text{vel}$,
#   $L_\text{contact}$) next to the functions that compute them.
# - Look inside the multi-condition pairwise fusion: which condition attends to which.
# - Derive the temporal Wiener filter the tiny model is built around, and read the training curve.
# - Sample with DDIM, with and without classifier-free guidance, from noise and from `motion_mg`.
# - Generate any length with EDGE's long form, and see what the half-overlap constraint does at
#   a seam.
# - Measure, step by step, what each of the four conditions changes in the prediction.
#
# ## Prerequisites
#
# - Notebooks 02 (contrastive model) and 06 (stage 1, `motion_mg`).
# - About 60 minutes; about 90 s of CPU (the course models ship with mrdlib: nothing trains).

# %% [markdown]
# ## Setup

# %%
import json
import os

import matplotlib.pyplot as plt
import numpy as np
import torch

import mrdlib
from mrdlib import audio, metrics
from mrdlib.course import zoo
from mrdlib.course.zoo import diffusion
from mrdlib.data import synth
from mrdlib.diffusion import (
    CONDITIONS,
    condition_attention_matrix,
    diffusion_loss,
    generate,
    loss_pos,
    loss_simple,
    refine,
    sample_loop,
)
from mrdlib.diffusion.longform import guidance_ramp, overlap_constraint, seam_frames
from mrdlib.diffusion.losses import joints_from_vector
from mrdlib.diffusion.refine import beats_from_music, condition_pair, root_drift
from mrdlib.diffusion.sample import ddim_timesteps, guided_x0
from mrdlib.graph.smoothing import SmoothingConfig, seam_roughness
from mrdlib.graph.stage1 import Embedder, build_graph, stage1
from mrdlib.motion import ROOT_SLICE, Motion
from mrdlib.profiles import Profile
from mrdlib.render import figures, style
from mrdlib.windows import starts_covering

profile = mrdlib.setup_notebook()
FPS = 30

# %% [markdown]
# ## 1. The course models and the two ways stage 2 runs
#
# The contrastive model of notebook 02 provides two frozen parts: the motion encoder that turns
# each retrieved candidate into tokens, and the music embedding. The diffusion model ships with
# mrdlib (`mrdlib/course/models/`, trained once on the synthetic world's training windows by
# `make course-models`) and is loaded, not trained.
#
# Stage 2 runs in one of two settings, both plain keyword sets for `refine`:
#
# - the **course setting**, `profile.refine.options()` (`mrdlib.profiles.COURSE_REFINE`):
#   noise `motion_mg` to a small step $t_s$ (SDEdit) and take a few deterministic DDIM steps back,
#   with classifier-free guidance at every step, then keep the feet `motion_mg` plants in place
#   (`plant_feet`: a root-only correction, `mrdlib.diffusion.contact`);
# - **from noise**, `Profile.paper().refine.options()`: the paper's setting, where the retrieval
#   enters only as a condition; keys it leaves out take the model's own defaults.

# %%
cm = zoo.contrastive()
model = diffusion(contrastive_model=cm)
cfg = model.cfg
T = cfg.n_train_steps
print(f"window {cfg.window} frames ({cfg.window / FPS:.1f} s), "
      f"T = {T} diffusion steps; the model's own sampling: {cfg.sample_steps} DDIM steps, "
      f"guidance w = {cfg.guidance}, eta = {cfg.eta}")
print(f"denoiser: d = {cfg.denoiser.d}, {cfg.denoiser.layers} layers; "
      f"fusion: {cfg.fusion.layers} layer, "
      f"K = {cfg.fusion.n_candidates} candidates")
print("parameters:", sum(p.numel() for p in model.parameters()))

course_opts = profile.refine.options()
from_noise = Profile.paper().refine.options()
for name, opts in (("course setting", course_opts), ("from noise", from_noise)):
    steps = opts.get("steps", cfg.sample_steps)
    print(f"{name:15s} {opts}")
    print(f"{'':15s} DDIM timesteps {ddim_timesteps(T, steps, opts['strength'])}")

# %% [markdown]
# ## 2. The forward process
#
# DDPM adds Gaussian noise in $T$ small steps; with $\bar\alpha_t = \prod_{s \le t}(1-\beta_s)$
# any step can be sampled in one go:
#
# $$x_t = \sqrt{\bar\alpha_t}\, x_0 + \sqrt{1-\bar\alpha_t}\, \epsilon, \qquad
#   \epsilon \sim \mathcal N(0, I). \tag{7.1}$$
#
# The cosine schedule $\bar\alpha_t = \cos^2\!\big(\tfrac{t/T + s}{1+s}\tfrac{\pi}{2}\big)$ keeps
# the signal for longer than a linear one. The motion is the 151-D EDGE vector, min-max normalised
# to $[-1, 1]$; below, a dance of the synthetic world noised to several $t$ of the $T = 1000$
# steps and decoded back to a skeleton (rotations are re-orthogonalised, so even pure noise is a
# body, just a wrong one). The course setting starts at $t = 3$, below the lightest noise shown.

# %%
song = synth.make_song("HO", 12.0, seed=7)
x0_raw = song.motion.to_vector()[60:60 + cfg.window]
x0 = torch.as_tensor(model.normalizer.transform(x0_raw))[None]
noise = torch.randn(x0.shape, generator=torch.Generator().manual_seed(0))
ts = [0, 8, 50, 200, 500, T - 1]
abar = model.schedule.alphas_cumprod
noised = [model.schedule.q_sample(x0, torch.tensor([t]), noise) for t in ts]
print("   t | sqrt(abar) | sqrt(1 - abar) | error to x0 (normalised units)")
for t, x in zip(ts, noised):
    print(f"{t:4d} | {abar[t].sqrt().item():10.4f} | {(1 - abar[t]).sqrt().item():14.4f} | "
          f"{((x - x0) ** 2).mean().sqrt().item():.4f}")

# %%
def decode(x_norm):
    """(W, 151) normalised -> Motion."""
    return Motion.from_vector(model.normalizer.inverse_transform(x_norm.numpy()).clip(-1e3, 1e3))

figures.skeleton_grid([[decode(x[0]).joints()[30] for x in noised]], titles=[[f"t = {t}" for t in ts]],
                      suptitle="the forward process: one frame of the dance at growing noise levels "
                               "(front view)")
plt.show()

# %% [markdown]
# ## 3. The four losses
#
# The denoiser predicts $\hat x_0$ directly (EDGE), and the loss has four terms, with EDGE's
# weights ($0.636, 0.646, 2.964, 10.942$; `LossWeights` names their source):
#
# | term | equation | function |
# |---|---|---|
# | $L_\text{simple}$ | $\lVert x_0 - \hat x_0 \rVert^2$ | `loss_simple(x0_hat, x0)` |
# | $L_\text{pos}$ | $\frac1N\sum_t \lVert FK(x_0)_t - FK(\hat x_0)_t \rVert^2$ | `loss_pos(joints_hat, joints)` |
# | $L_\text{vel}$ | $\frac1{N-1}\sum_t \lVert (x_0^{t+1}-x_0^t) - (\hat x_0^{t+1}-\hat x_0^t) \rVert^2$ | `loss_vel(x0_hat, x0)` |
# | $L_\text{contact}$ | $\frac1{N-1}\sum_t \lVert (FK(\hat x_0)_{t+1} - FK(\hat x_0)_t)\cdot \hat b_t \rVert^2$ | `loss_contact(joints_hat, contact_hat)` |
#
# $FK$ runs on the *unnormalised* prediction (metres), and $\hat b_t$ marks the feet the model
# itself says are on the ground (predicted contact $> 0.95$): a foot it declares planted must not
# slide.
#
# Together, in EDGE's form (the paper's Eq. (8) has the same four terms):
#
# $$L_\text{total} = \lambda_\text{simple} L_\text{simple} + \lambda_\text{pos} L_\text{pos}
#   + \lambda_\text{vel} L_\text{vel} + \lambda_\text{contact} L_\text{contact}
#   \tag{7.2 / paper Eq. 8}$$
#
# with EDGE's constants as the $\lambda$ (`LossWeights()`). The paper prints $L_\text{simple}$
# without a weight and weights each foot's velocity in $L_\text{contact}$ by the predicted
# contact value itself instead of masking it (`LossWeights.paper()`,
# `DiffusionConfig.contact_loss="paper"`); the box before the exercise compares the two forms.
#
# Here the "prediction" is the noised dance at $t = 200$:

# %%
x_hat = noised[ts.index(200)].clamp(-1, 1)
terms = diffusion_loss(x_hat, x0, model.normalizer, cfg.loss_weights)
print({k: round(v.item(), 4) for k, v in terms.items()})
inline = ((x_hat - x0) ** 2).mean()                    # L_simple re-derived here
print("L_simple inline equals the library:", bool(torch.isclose(inline, loss_simple(x_hat, x0))))
raw_hat = model.normalizer.inverse_transform(x_hat)
print("L_pos from FK of the unnormalised vectors:",
      round(loss_pos(joints_from_vector(raw_hat),
                     joints_from_vector(model.normalizer.inverse_transform(x0))).item(), 4))

# %% [markdown]
# ## 4. The pairwise fusion of four conditions
#
# Each condition is projected to width $d$ with a learned type embedding: music features
# (T tokens), beat features (T tokens), the $K$ retrieved candidates encoded by the frozen
# motion encoder ($K \cdot T/4$ tokens; their projection starts at zero, so training starts as
# plain EDGE), and the music embedding (1 token). In each fusion layer the queries of every
# condition attend to the keys and values of *all the other* conditions:
#
# $$h_c \leftarrow h_c + \mathrm{Attn}\big(\mathrm{LN}(h_c),\ \mathrm{LN}([h_{c'}]_{c' \ne c})\big),
#   \qquad h_c \leftarrow h_c + \mathrm{FF}(\mathrm{LN}(h_c)). \tag{7.3}$$
#
# The fused tokens are the denoiser's cross-attention memory; their mean joins the FiLM vector.
# None of this depends on $t$, so it runs **once per sample**. The matrix below is the share of
# each condition's attention spent on each other condition, over the windows of a test song
# (stage 1 of notebook 06 supplies its `motion_mg` and candidates).

# %%
test_song = synth.make_song("LO", 24.0, seed=21)
feats = audio.music_features(test_song.audio, test_song.sr)
emb = Embedder.from_contrastive(cm)
train_items = synth.make_dataset(8, 12.0, seed=0).split("train")
graph = build_graph(list(train_items), emb)
s1 = stage1(feats, graph, emb)
cands = s1.candidate_motion(graph)
W = cfg.window


def windows_of(a, starts):
    """(T, ...) array -> (n, W, ...) tensor of the windows starting at ``starts``."""
    return torch.as_tensor(np.stack([a[s:s + W] for s in starts]))


def window_conds(starts):
    """The four conditions of the test song's windows at ``starts`` (as ``refine`` builds them)."""
    music = windows_of(feats, starts)
    return {"music": music, "beats": windows_of(beats_from_music(feats), starts),
            "candidates": model.encode_candidates(
                windows_of(cands, starts).permute(0, 2, 1, 3)[:, :cfg.fusion.n_candidates]),
            "music_emb": torch.as_tensor(model.music_embedder(music.numpy()))}


starts = starts_covering(len(feats), W, W)[:-1]            # back-to-back windows
win = lambda a: windows_of(a, starts)  # noqa: E731
conds = window_conds(starts)
with torch.no_grad():
    music_n = (conds["music"] - model.music_mean) / model.music_std
    out = model.fusion({**conds, "music": music_n}, return_weights=True)
mat = condition_attention_matrix(out).numpy()
print(f"{len(starts)} windows; memory tokens per window:", out.memory.shape[1],
      {c: out.segments[c].stop - out.segments[c].start for c in CONDITIONS})
print(np.round(mat, 2))

# %%
fig, ax = plt.subplots(figsize=(6.5, 5.2), layout="constrained")
im = ax.imshow(mat, cmap="magma", vmin=0, vmax=1)
ax.set_xticks(range(4), CONDITIONS, rotation=30, ha="right", fontsize=11)
ax.set_yticks(range(4), CONDITIONS, fontsize=11)
ax.set_title("pairwise fusion: share of each query's attention", fontsize=12)
ax.set_xlabel("keys and values (attended condition)", fontsize=11)
ax.set_ylabel("queries (attending condition)", fontsize=11)
ax.grid(False)
for i in range(4):
    for j in range(4):
        ax.text(j, i, f"{mat[i, j]:.2f}", ha="center", va="center", fontsize=11,
                color="w" if mat[i, j] < 0.5 else "k")
style.colorbar(im, ax, "attention share (rows sum to 1)")
plt.show()

# %% [markdown]
# ## 5. Training, and the linear denoiser inside the model
#
# Training draws a window, a step $t$, noise $\epsilon$, forms $x_t$ by the forward process,
# drops each condition independently with probability 0.25 (replacing it with its learned null,
# which is what classifier-free guidance needs), and minimises the weighted sum of the four
# losses with Adan, gradient clipping at 1.0 and a warm-up EMA of the weights. The curve of the
# course model:

# %%
hist = model.meta["history"]
steps = [h["step"] for h in hist]
fig, ax = plt.subplots(figsize=(9.5, 3.8), layout="constrained")
for k in ("total", "simple", "vel", "pos", "contact"):
    y = np.convolve([h[k] for h in hist], np.ones(10) / 10, mode="valid")
    ax.plot(steps[9:], y, label=k)
ax.set(yscale="log", title="training losses of the course model (moving average of 10 steps)",
       xlabel="step", ylabel="loss")
style.legend_outside(ax, title="loss term")
plt.show()
print(f"{len(hist)} steps; total loss first 10: {np.mean([h['total'] for h in hist[:10]]):.3f}, "
      f"last 10: {np.mean([h['total'] for h in hist[-10:]]):.3f}")

# %% [markdown]
# A model trained for minutes cannot learn much of $x_0$ from scratch: a bare transformer
# learns only the first plateau of x0-prediction ("answer an average dance") and ignores $x_t$.
# The tiny model therefore predicts $x_0$ as a **linear denoiser plus a learned residual**
# (preconditioning, the idea of Karras et al. 2022):
#
# $$\hat x_0 = \hat x_0^\text{lin}(x_t, t) + F_\theta(x_t, t, c), \tag{7.4}$$
#
# where $F_\theta$ starts at zero and $\hat x_0^\text{lin}$ is the best *linear* guess of $x_0$:
# a **Wiener filter over time**, per dimension $d$ and frequency $f$ of the window. Around the
# training data's mean pose $\mu$, $x_t - \sqrt{\bar\alpha_t}\mu = \sqrt{\bar\alpha_t}(x_0 - \mu)
# + \sqrt{1-\bar\alpha_t}\,\epsilon$: a signal of power spectrum $\bar\alpha_t S_d(f)$ plus white
# noise of power $1-\bar\alpha_t$. The linear estimator with the least squared error keeps each
# frequency in proportion to its signal-to-noise ratio:
#
# $$\hat X_0^\text{lin}(f) = \frac{\sqrt{\bar\alpha_t}\,S_d(f)}
#   {\bar\alpha_t S_d(f) + 1 - \bar\alpha_t}\, X_t(f) \qquad (X_t = \mathcal F[x_t -
#   \sqrt{\bar\alpha_t}\mu],\ \hat x_0^\text{lin} = \mu + \mathcal F^{-1}[\hat X_0^\text{lin}]). \tag{7.5}$$
#
# $S_d(f)$ is the power spectrum of the normalised training windows (`fit_motion_stats`). A
# discrete Fourier transform treats the window as periodic, so the last frame would meet the
# first; both the spectrum and the filter therefore work on the **mirrored window** (the $W$
# frames followed by themselves reversed, $2W$ frames with no jump), and the filter keeps the
# first $W$ frames of the result. The gain per frequency, the median over the 151 dimensions:

# %%
psd = model.motion_psd.numpy()                         # (W + 1, 151): S_d(f), mirrored window
freq_hz = np.arange(len(psd)) * FPS / (2 * W)          # rfft bins of 2W frames at 30 fps
fig, ax = plt.subplots(figsize=(9, 3.8), layout="constrained")
print("    t | frequencies kept with gain >= 0.5 (median over dimensions)")
for t in (0, 8, 50, 200, 500):
    a = abar[t].item()
    gain = np.median(np.sqrt(a) * psd / (a * psd + 1 - a), axis=1)
    ax.plot(freq_hz, gain, label=f"t = {t}")
    kept = freq_hz[gain >= 0.5]
    print(f"{t:5d} | " + (f"0 to {kept.max():.2f} Hz" if kept.max(initial=0) > 0 else "0 Hz only"))
ax.set(title="temporal Wiener filter: gain per frequency", xlabel="frequency (Hz)",
       ylabel="gain (median over dimensions)")
style.legend_outside(ax, title="noise level")
plt.show()

# %% [markdown]
# How good is each part? The error of $\hat x_0$ on the test song's real dance, by noise level,
# next to: taking $x_t$ as it is; a **per-frame** Wiener filter (the same formula with one
# variance $s_d^2$ per dimension instead of a spectrum, so it cannot tell a slow movement from
# frame-to-frame jitter); the temporal filter alone ($F_\theta$ switched off); and always
# answering the dance's own mean pose. $s_d^2$ comes from the same spectrum (Parseval's theorem
# on the $2W$ mirrored frames).

# %%
x0_test = torch.as_tensor(model.normalizer.transform(
    win(test_song.motion.to_vector()[:len(feats)]).numpy()))
g = torch.Generator().manual_seed(0)
eps = torch.randn(x0_test.shape, generator=g)
var = torch.as_tensor((psd[0] + 2 * psd[1:-1].sum(0) + psd[-1]) / (2 * W))   # s_d^2 (Parseval)
mu = model.motion_mean
mse = lambda a: ((a - x0_test) ** 2).mean().item()  # noqa: E731
print("   t | x_t as is | per-frame filter | temporal filter | model x0_hat | mean pose")
with torch.no_grad():
    for t in (0, 8, 50, 200, 500, T - 1):
        tt = torch.full((len(x0_test),), t)
        x_t = model.schedule.q_sample(x0_test, tt, eps)
        a = abar[t].float()
        per_frame = mu + a.sqrt() * var / (a * var + 1 - a) * (x_t - a.sqrt() * mu)
        print(f"{t:4d} | {mse(x_t):9.5f} | {mse(per_frame):16.5f} | "
              f"{mse(model.linear_denoiser(x_t, tt)):15.5f} | "
              f"{mse(model(x_t, tt, conds=conds)):12.5f} | "
              f"{mse(x0_test.mean((0, 1))):.5f}")

# %% [markdown]
# Read the table column by column. Near $t = 0$ there is almost no noise to remove and the two
# filters barely differ; at moderate $t$ the temporal filter removes the noise above the dance's
# own frequencies (the gain curves above), which the per-frame filter lets through; at $t = T-1$
# both answer the training data's mean pose $\mu$ (the last column is the test dance's *own* mean
# pose, which no model knows). The model's column is the filter plus what $F_\theta$ learned in
# the course model's few hundred steps: compare it with the filter's column to see where the
# residual helps and where it costs. EDGE (the `paper` profile) does not precondition. Sampled
# from pure noise the tiny model's dances are poor (section 8 shows one), which is why the course
# runs stage 2 as a light SDEdit refinement of `motion_mg`.
#
# ### Training longer: the benchmark's curve
#
# Does more CPU training change that? `python benchmarks/stage2_training.py` trains one model
# with the course recipe, checkpoint after checkpoint, and scores stage 2 at each checkpoint on
# 32 held-out synthetic songs in both settings, beside stage 1 (the same metrics as notebook 08).
# Its results file:

# %%
BENCH = os.path.join("..", "benchmarks", "results", "stage2_training.json")
bench = None
if os.path.exists(BENCH):
    with open(BENCH) as f:
        bench = json.load(f)
    curve, ref = bench["curve"], bench["stage1"]
    print("measured by python benchmarks/stage2_training.py on", bench["machine"]["cpu_count"],
          "CPU cores; the course model trains", bench["course_train_steps"], "steps")
    print(" steps | minutes |   loss | course: FID_k    BAS    PFC | from noise: FID_k    BAS    PFC")
    for p in curve:
        c, n = p["course"], p["from_noise"]
        print(f"{p['steps']:6d} | {p['minutes']:7.2f} | {p['loss']:.4f} | "
              f"{c['fid_k']:13.2f} {c['bas']:6.3f} {c['pfc']:6.3f} | "
              f"{n['fid_k']:17.2f} {n['bas']:6.3f} {n['pfc']:6.3f}")
    print(f"stage 1 (motion_mg):             {ref['fid_k']:13.2f} {ref['bas']:6.3f} "
          f"{ref['pfc']:6.3f}")
else:
    print(f"{BENCH} is missing: run python benchmarks/stage2_training.py to measure the curve")

# %%
if bench is not None:
    mins = [p["minutes"] for p in curve]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.4), layout="constrained")
    for ax, key, label in zip(axes, ("fid_k", "bas", "pfc"),
                              ("FID_k (lower is better)", "BAS (higher is better)",
                               "PFC (lower is better)")):
        ax.plot(mins, [p["course"][key] for p in curve], "o-", color=style.color("stage2"),
                label="stage 2, course setting")
        ax.plot(mins, [p["from_noise"][key] for p in curve], "s--", color=style.color("from_noise"),
                label="stage 2 from noise")
        ax.axhline(ref[key], color=style.color("stage1"), lw=1.8, ls=":", label="stage 1")
        ax.set_xlabel("training minutes (CPU)", fontsize=10)
        ax.set_title(label, fontsize=11)
        if key != "bas":
            ax.set_yscale("log")
    style.legend_below(axes[1], ncol=3)
    fig.suptitle("benchmarks/stage2_training.py: 32 held-out synthetic songs")
    plt.show()

# %% [markdown]
# ## 6. The reverse process and guidance
#
# DDIM walks back along a few of the $T$ steps. At step $t$ the network predicts $\hat x_0$; the
# sample moves to the next step $t'$ by
#
# $$x_{t'} = \sqrt{\bar\alpha_{t'}}\,\hat x_0 + \sqrt{1-\bar\alpha_{t'}-\sigma^2}\,\hat\epsilon
#   + \sigma z, \tag{7.6}$$
#
# with $\sigma = 0$ for $\eta = 0$ (deterministic) and DDPM's posterior noise for $\eta = 1$.
# Classifier-free guidance mixes the conditional and unconditional predictions,
# $\hat x_0 = \hat x_0^{u} + w(\hat x_0^{c} - \hat x_0^{u})$; both passes run in one batch. We
# record $\hat x_0$ at every step for the first window, sampled from pure noise with the model's
# own steps:

# %%
one = {k: v[:1] for k, v in conds.items()}
cond, uncond = condition_pair(model, one)
traj = []

def x0_fn(x_t, t, i):
    x0_hat = guided_x0(model.predict_x0, x_t, t, cond, uncond, cfg.guidance)
    traj.append(x0_hat.clamp(-1, 1)[0])
    return x0_hat

noise_ts = ddim_timesteps(T, cfg.sample_steps)
gen = torch.Generator().manual_seed(0)
with torch.no_grad():
    x = sample_loop(x0_fn, torch.randn((1, W, 151), generator=gen), model.schedule, noise_ts,
                    eta=0.0, progress=False)
wrist = [decode(x0h).joints()[:, 21, 1] for x0h in traj]
fig, ax = plt.subplots(figsize=(9.5, 3.8), layout="constrained")
for i in range(0, len(wrist), 3):
    ax.plot(np.arange(W) / FPS, wrist[i], label=f"step {i + 1}, t = {noise_ts[i]}",
            alpha=0.4 + 0.6 * i / len(wrist))
ax.set(title="predicted x0 during DDIM from noise: right wrist height", xlabel="time (s)",
       ylabel="height (m)")
style.legend_outside(ax, title="DDIM step")
plt.show()
print(f"{len(traj)} DDIM steps at t = {noise_ts}; change of x0_hat between the last two steps: "
      f"{(traj[-1] - traj[-2]).abs().mean().item():.4f}")

# %%
def motion_energy(m):
    """Mean joint speed, m/s."""
    j = m.joints()
    return float(np.linalg.norm(np.diff(j, axis=0), axis=-1).mean() * FPS)

print("guidance w | mean joint speed (m/s) | distance to w = 2 (m)")
outs = {}
for w in (0.0, 1.0, 2.0, 4.0):
    xs = generate(model, one, eta=0.0, guidance=w, seed=0)
    outs[w] = decode(xs[0])
for w, m in outs.items():
    d = np.linalg.norm(m.joints() - outs[2.0].joints(), axis=-1).mean()
    print(f"{w:10.1f} | {motion_energy(m):22.2f} | {d:.3f}")

# %% [markdown]
# ## 7. Any length: EDGE's long form
#
# `refine` cuts the song into windows of $W$ frames every $H = W/2$, denoises them all together
# and, after **every** step, overwrites the first half of window $i$ with the second half of
# window $i-1$ (`overlap_constraint`), so neighbours agree where they overlap; from noise,
# guidance ramps up over the first half of the steps; the clean windows are stitched by a
# crossfade of the root and a slerp of the rotations (after the last step neighbours' predictions
# of a shared half differ slightly, so they are crossfaded rather than overwritten). Windows are
# processed in chunks (memory bounded by the chunk, not the song).
#
# What the constraint buys is agreement. Below, the half-overlapping windows of the test song
# from noise (`from_noise`), with the constraint as a `generate(..., after_step=...)` hook and
# without it, and the distance between the two predictions of every shared half before stitching:

# %%
H = W // 2
starts_h = starts_covering(len(feats), W, H)
conds_h = window_conds(starts_h)
# refine's post-processing (smooth_frames, plant_feet) is not the sampler's: generate takes the rest
gen_kw = {k: v for k, v in from_noise.items() if k not in ("smooth_frames", "plant_feet")}
with_c = generate(model, conds_h, seed=0, **gen_kw,
                  after_step=lambda x, i, t_next: overlap_constraint(x, H) if t_next >= 0 else x)
without_c = generate(model, conds_h, seed=0, **gen_kw)


def shared_halves(x):
    """Joints (n - 1, H, 24, 3) of window i-1's second half and of window i's first half."""
    j = np.stack([decode(w).joints() for w in x])
    return j[:-1, H:], j[1:, :H]


print(f"{len(starts_h)} windows every {H} frames; distance between neighbours' predictions of "
      "their shared half (mm):")
halves = {}
for name, x in (("with the constraint", with_c), ("independent windows", without_c)):
    halves[name] = prev, nxt = shared_halves(x)
    print(f"  {name:20s} {1000 * np.linalg.norm(prev - nxt, axis=-1).mean():7.1f}")

# %%
i = 4                                          # the overlap of windows 4 and 5
t_ax = (starts_h[i + 1] + np.arange(H)) / FPS
fig, axes = plt.subplots(1, 2, figsize=(12, 4.4), sharey=True, layout="constrained")
for ax, (name, (prev, nxt)) in zip(axes, halves.items()):
    ax.plot(t_ax, prev[i, :, 21, 1], label=f"window {i}, second half")
    ax.plot(t_ax, nxt[i, :, 21, 1], "--", label=f"window {i + 1}, first half")
    ax.set(title=f"{name}: right wrist height in a shared half", xlabel="time in the song (s)")
    style.legend_below(ax, ncol=1)
axes[0].set_ylabel("height (m)")
plt.show()

# %% [markdown]
# `refine` runs the same on the whole song. After stitching, the crossfade hides much of any
# disagreement, by averaging two dances where they differ; the seam roughness (the largest joint
# velocity change at the seams over the 99th percentile inside windows, as in notebook 06) of the
# two outputs, beside stage 1's:

# %%
diff = refine(s1.motion_mg, feats, cands, model, seed=0, **from_noise)
loose = refine(s1.motion_mg, feats, cands, model, seed=0, constrain=False, **from_noise)
seams = seam_frames(len(feats), W)
blend = SmoothingConfig().blend_frames(FPS)
for name, m in (("joint (constraint)", diff), ("independent windows", loose),
                ("stage 1 motion_mg", s1.motion_mg)):
    sm = seams if m is not s1.motion_mg else s1.stitch.seams
    print(f"{name:20s} {len(m)} frames, seam / inside 99th percentile: "
          f"{seam_roughness(m.joints(), sm, blend).ratio_mean:.2f}")

# %% [markdown]
# Read these numbers with the agreement above: a smooth seam does not mean that the neighbours
# agreed. Without the constraint, what lies between two seams is a crossfade of two different
# dances (the right panel above); with it, the two windows dance the same shared half and the
# crossfade only removes their last small difference.

# %% [markdown]
# ## 8. `motion_diff` next to `motion_mg`: course setting and from noise
#
# The course setting starts from `motion_mg` noised to $t_s$ (SDEdit) and keeps the music and the
# retrieved candidates as conditions, so the refined dance keeps the retrieved layout and the
# model only repairs it; from noise, the retrieval is a condition only. The metrics of notebook
# 08 on this one song (BAS against the tracked music beats, PFC), the mean joint distance to
# `motion_mg`, and the song's own dance as a reference. (`benchmarks/diffusion.py` measures the
# same over 32 held-out songs.)

# %%
course = refine(s1.motion_mg, feats, cands, model, seed=0, **course_opts)
music_beats = metrics.music_beats(test_song.audio, test_song.sr)
rows = {"stage 1 motion_mg": s1.motion_mg, "stage 2 course setting": course,
        "stage 2 from noise": diff, "the song's own dance": test_song.motion}
dist_mm = {}
print(f"{'':24s} |    BAS |    PFC | mean joint distance to motion_mg (mm)")
for name, m in rows.items():
    j = m.joints()[:len(feats)]
    dist_mm[name] = 1000 * np.linalg.norm(j - s1.motion_mg.joints(), axis=-1).mean()
    print(f"{name:24s} | {metrics.beat_align_score(j, music_beats, FPS):6.3f} | "
          f"{metrics.pfc(j, FPS):6.3f} | {dist_mm[name]:8.1f}")
print("the course setting stays closer to motion_mg than from noise:",
      bool(dist_mm["stage 2 course setting"] < dist_mm["stage 2 from noise"]))

# %%
frames = [60, 240, 420, 600]
shown = list(rows.items())[:3]
figures.skeleton_grid([[m.joints()[f] for f in frames] for _, m in shown],
                      titles=[[f"{f / FPS:.0f} s" for f in frames] for _ in shown],
                      row_labels=[name.replace("stage 2 ", "stage 2\n") for name, _ in shown],
                      suptitle="the same moments, front view: stage 1 (top), stage 2 in the course "
                               "setting (middle), stage 2 from noise (bottom)")
plt.show()

# %% [markdown]
# ## 9. The conditioned denoising, step by step
#
# What does each condition do while the course setting runs? We run its three DDIM steps on the
# test song's windows (those of section 4) exactly as `refine` does inside a chunk: `motion_mg`
# in `refine`'s drift-free frame (the slow horizontal path of the root moved to the centre of the
# training data), normalised, noised to $t_s$ by the forward process; at each step the guided
# prediction $\hat x_0 = \hat x_0^u + w(\hat x_0^c - \hat x_0^u)$. The conditional branch
# $\hat x_0^c$ sees all four conditions, or all but one: `condition_pair(model, conds,
# nulled=(c,))` replaces condition $c$ by its learned null there (nothing is retrained; it is the
# same network with one input taken away). The same start noise is used in every run, so any
# difference comes from the missing condition.

# %%
mg_vec = s1.motion_mg.to_vector()
centre = (model.normalizer.min_ + model.normalizer.max_) / 2
xz = [ROOT_SLICE.start, ROOT_SLICE.start + 2]                 # root x and z (y is the height)
mg_vec[:, xz] -= root_drift(mg_vec) - centre[xz]               # refine's drift-free frame
x_mg = model.normalizer.transform(win(mg_vec))                 # (n, W, 151) normalised
n_win = len(starts)
VARIANTS = {"all": (), **{c: (c,) for c in CONDITIONS}, "all four": CONDITIONS}


def run_steps(opts, nulled=(), seed=0):
    """Timesteps, guidance weights and the x0 prediction at each step of one ``refine`` setting
    on the windows ``x_mg`` (what ``generate`` runs, with every prediction kept)."""
    n_steps = opts.get("steps", cfg.sample_steps)
    w, eta = opts.get("guidance", cfg.guidance), opts.get("eta", cfg.eta)
    ts_run = ddim_timesteps(T, n_steps, opts["strength"])
    cond, uncond = condition_pair(model, conds, nulled=nulled)
    gen = torch.Generator().manual_seed(seed)
    x = torch.randn(x_mg.shape, generator=gen)
    if opts["strength"] < 1:                                   # SDEdit: start from x_mg at t_s
        x = model.schedule.q_sample(x_mg, torch.full((n_win,), ts_run[0]), x)
    ws, preds = [], []

    def x0_fn(x_t, t, i):
        ws.append(guidance_ramp(i, len(ts_run), w, opts.get("guidance_start", 0.0)))
        preds.append(guided_x0(model.predict_x0, x_t, t, cond, uncond, ws[-1]).clamp(-1, 1))
        return preds[-1]

    with torch.no_grad():
        sample_loop(x0_fn, x, model.schedule, ts_run, eta=eta, generator=gen, progress=False)
    return ts_run, ws, preds


def joints_of(x):
    """(n, W, 151) normalised windows -> (n W, 24, 3) joints in metres."""
    return decode(x.reshape(-1, x.shape[-1])).joints()


def step_table(opts, show=None):
    """Mean joint distance (mm) between the full and each nulled x0 prediction, per step."""
    runs = {name: run_steps(opts, nulled) for name, nulled in VARIANTS.items()}
    ts_run, ws, _ = runs["all"]
    joints = {name: [joints_of(p) for p in r[2]] for name, r in runs.items()}
    table = np.array([[1000 * np.linalg.norm(joints[name][i] - joints["all"][i], axis=-1).mean()
                       for name in list(VARIANTS)[1:]] for i in range(len(ts_run))])
    print("step |   t |   w | " + " | ".join(f"{c:>10s}" for c in list(VARIANTS)[1:]))
    for i in (range(len(ts_run)) if show is None else show):
        print(f"{i + 1:4d} | {ts_run[i]:3d} | {ws[i]:3.1f} | "
              + " | ".join(f"{v:10.2f}" for v in table[i]))
    return ts_run, table, runs


print("course setting: mean joint distance (mm) of x0_hat without a condition to x0_hat with all")
course_ts, course_table, course_runs = step_table(course_opts)
same = generate(model, conds, x_start=x_mg, seed=0,
                **{k: v for k, v in course_opts.items() if k not in ("smooth_frames", "plant_feet")})
print("the last prediction equals generate(...) with the course options:",
      bool(torch.equal(same, course_runs["all"][2][-1])))

# %% [markdown]
# The column "all four" nulls every condition in the conditional branch too, so the guided
# prediction is the unconditional one: the reference for how far the conditions move it together.
# Because DDIM with $\eta = 0$ carries each prediction into the next step, a missing condition's
# effect accumulates from step to step. The same table from noise, at a few of its ten steps; there
# the guidance weight $w$ ramps up from 0 (printed), and at $w = 0$ the prediction is the
# unconditional one whatever the conditions:

# %%
print("from noise: mean joint distance (mm) of x0_hat without a condition to x0_hat with all")
noise_steps = ddim_timesteps(T, cfg.sample_steps)
noise_ts_run, noise_table, noise_runs = step_table(
    from_noise, show=[0, 2, 5, len(noise_steps) - 1])

# %% [markdown]
# And the final outputs of the whole song: `refine(..., nulled=(c,))` with the course options
# (long form and stitching included), each compared with the course output of section 8:

# %%
print(f"{'nulled':11s} | distance to the course output (mm) |    BAS |    PFC")
final_mm = {}
for c in CONDITIONS:
    m = refine(s1.motion_mg, feats, cands, model, seed=0, nulled=(c,), **course_opts)
    j = m.joints()
    final_mm[c] = 1000 * np.linalg.norm(j - course.joints(), axis=-1).mean()
    print(f"{c:11s} | {final_mm[c]:34.2f} | {metrics.beat_align_score(j, music_beats, FPS):6.3f} | "
          f"{metrics.pfc(j, FPS):6.3f}")
print(f"{'(none)':11s} | {0.0:34.2f} | "
      f"{metrics.beat_align_score(course.joints(), music_beats, FPS):6.3f} | "
      f"{metrics.pfc(course.joints(), FPS):6.3f}")

# %%
names = list(VARIANTS)[1:]
fig, axes = plt.subplots(1, 3, figsize=(15, 5.2), layout="constrained")
for ax, table, ts_run, rows_shown, title in (
        (axes[0], course_table, course_ts, range(len(course_ts)), "course setting, each step"),
        (axes[1], noise_table, noise_ts_run, [2, 5, len(noise_ts_run) - 1],
         "from noise, three of its steps")):
    width = 0.8 / len(rows_shown)
    for k, i in enumerate(rows_shown):
        ax.bar(np.arange(len(names)) + (k - (len(rows_shown) - 1) / 2) * width, table[i],
               width, label=f"t = {ts_run[i]}")
    ax.set_xticks(range(len(names)), names, rotation=20, fontsize=10)
    ax.set_ylabel("mean joint distance (mm)", fontsize=10)
    ax.set_title(f"{title}: x0_hat without - with", fontsize=11)
    style.legend_below(ax, ncol=3)
k = 3                                                           # one window of the song
frame = np.arange(k * W, (k + 1) * W)
full = joints_of(course_runs["all"][2][-1])[frame, 21, 1]
for name in names:
    other = joints_of(course_runs[name][2][-1])[frame, 21, 1]
    axes[2].plot((starts[k] + np.arange(W)) / FPS, 1000 * (other - full), label=name)
axes[2].axhline(0, color="k", lw=0.8)
axes[2].set_title("course setting, last step: right wrist height,\nwithout minus with (mm)",
                  fontsize=11)
axes[2].set_xlabel("time in the song (s)", fontsize=10)
axes[2].set_ylabel("mm", fontsize=10)
style.legend_below(axes[2], ncol=2)
plt.show()

# %% [markdown]
# ### Do the retrieved candidates tell the model anything?
#
# A condition moving the output shows only that the network reads it. Whether it *informs* is a
# different question: does the model reconstruct a held-out dance better with it? We take the
# validation songs' windows (both dancers of every song; no model trained on them), give each the
# candidates stage 1 would find for it (the top $K$ training windows for its music), noise it to
# step $t$ by Eq. (4) and compare the model's $\hat x_0$ with the truth (mean squared error in
# the normalised space of $L_\text{simple}$), under four settings sharing every $x_t$:
# the window's own conditions; its candidates replaced by their learned null; another song's
# candidates; another song's four conditions (`mrdlib.diffusion.diagnostics`).

# %%
from mrdlib.data.windows import paired_windows
from mrdlib.diffusion.data import training_data
from mrdlib.diffusion.diagnostics import CANDIDATE_SETTINGS, reconstruction_errors

val_windows = paired_windows(zoo.course_world(profile).split("val"),
                             profile.contrastive.window_s, profile.contrastive.window_s)
val_data, *_ = training_data(val_windows, cm, model.cfg.fusion.n_candidates,
                             normalizer=model.normalizer,
                             bank=zoo.contrastive_data(profile).train)
LEVELS = [3, 10, 30, 100, 300, 700, 999]
recon = reconstruction_errors(model, val_data, LEVELS, song=np.asarray(val_windows.music_id))
print(f"{len(val_data)} held-out windows; mean squared error of x0_hat (normalised space)")
print("    t |" + "".join(f"{name:>15s}" for name in CANDIDATE_SETTINGS))
for j, t in enumerate(LEVELS):
    print(f"{t:5d} |" + "".join(f"{recon[name][j]:15.4f}" for name in CANDIDATE_SETTINGS))
rel = {name: [100 * (recon[name][j] / recon["matched"][j] - 1) for j in range(len(LEVELS))]
       for name in CANDIDATE_SETTINGS[1:]}
print("largest gain from the window's own candidates over none: "
      f"{max(rel['none']):.1f}% of the error; over another song's: {max(rel['mismatched']):.1f}%;"
      f" own four conditions over another song's: {min(rel['mismatched_all']):.0f}% or more")

# %%
with style.style():
    fig, ax = plt.subplots(figsize=(9, 5), layout="constrained")
    for name, marker in zip(CANDIDATE_SETTINGS, "osD^"):
        ax.plot(LEVELS, recon[name], marker=marker, label=name.replace("_", " "))
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("noise level t (of T = 1000)")
    ax.set_ylabel("reconstruction error of x0 (MSE)")
    ax.set_title("held-out windows: which conditions inform the model")
    style.legend_below(ax, ncol=4)
    plt.show()

# %% [markdown]
# Read the printed table, not the picture alone. The music, the beats and the music embedding
# inform: another song's four conditions raise the error at every noise level. The candidates do
# not: removing them changes the error by a fraction of a percent, and another song's candidates
# only cost something once the motion is mostly noise. The reason lies in the synthetic world:
# even the best candidate there, another dancer's dance to the *same* music, is further from the
# target than the mean pose is (`benchmarks/diffusion.py` measures both, `informativeness`), so
# there is nothing in a candidate's pose for the model to take. The paper's premise is that
# retrieved dances carry such information on real data; in this world they carry timing, and the
# music already gives that.

# %% [markdown]
# ## 10. The course next to the paper's sizes
#
# The `paper` profile holds the published sizes (for real AIST++/FineDance on a GPU); the course
# runs the `tiny` one. Side by side:

# %%
paper = Profile.paper()
print(f"{'':30s} | {'tiny (course)':>14s} | {'paper':>8s}")
for label, get in (
        ("window (frames at 30 fps)", lambda p: p.diffusion.window),
        ("diffusion steps T", lambda p: p.diffusion.n_train_steps),
        ("denoiser width d", lambda p: p.diffusion.denoiser.d),
        ("denoiser layers", lambda p: p.diffusion.denoiser.layers),
        ("candidates K", lambda p: p.diffusion.fusion.n_candidates),
        ("linear-denoiser precondition", lambda p: p.diffusion.precondition),
        ("training steps", lambda p: p.diffusion_train.steps),
        ("refine: strength", lambda p: p.refine.strength),
        ("refine: DDIM steps", lambda p: p.refine.steps or p.diffusion.sample_steps),
        ("refine: guidance w", lambda p: p.refine.guidance or p.diffusion.guidance),
        ("refine: w at the first step", lambda p: p.refine.guidance_start)):
    print(f"{label:30s} | {str(get(profile)):>14s} | {str(get(paper)):>8s}")

# %% [markdown]
# <div style="border: 2px solid #1b6ca8; border-radius: 6px; padding: 0.6em 1em;">
#
# **Where this differs from the paper**
#
# Each item: what the paper does, what this notebook does, why, and where the effect is measured
# (the list for the whole course: `docs/DEVIATIONS.md`).
#
# - **Sizes.** *Paper:* EDGE's full denoiser, long windows, long training. *Here:* $T = 1000$ steps
#   and the cosine schedule as EDGE; the network, the window and the training are tiny. *Why:* the
#   course trains in minutes on a CPU. *Measured:* the table of section 10 prints the course and
#   paper sizes side by side.
# - **The stage 2 start.** *Paper:* samples every window from pure noise, EDGE's 50 DDIM steps and
#   $w = 2$; the retrieval enters only as a condition. *Here:* the course refines `motion_mg` by
#   SDEdit: noised to a small step $t_s$, then a few deterministic DDIM steps with a constant
#   guidance (`mrdlib.profiles.COURSE_REFINE`); `Profile.paper().refine` is the from-noise setting.
#   *Why:* a model trained for minutes, started from noise, dances worse than the retrieval it
#   should refine. *Measured:* section 8 compares both starts on one song; the table of section 10
#   prints the refine settings; `docs/STAGE2.md` and `benchmarks/diffusion.py` measure them on
#   held-out songs.
# - **$L_\text{contact}$ and $L_\text{total}$.** *Paper:* Eq. (8) prints $L_\text{simple}$
#   unweighted and $L_\text{contact}$ weighted by the predicted contact value, summed over the
#   feet. *Here:* EDGE's code by default (Eq. (7.2) with its weights; $L_\text{contact}$ masked
#   where the predicted contact passes its threshold, a mean over every element); the printed form
#   is `DiffusionConfig.contact_loss="paper"` with `LossWeights.paper()`, which `Profile.paper()`
#   uses (`mrdlib/diffusion/losses.py`). *Why:* EDGE's constants are the ones known to train; the
#   printed form is kept to be compared. *Measured:* section 3 prints the four terms;
#   `tests/test_contact_loss.py` pins both forms; no benchmark has compared the trained models yet.
# - **Wiener-filter preconditioning.** *Paper:* none (nor EDGE). *Here:* the tiny model predicts a
#   residual on top of a temporal linear denoiser (`precondition`, ours); the `paper` profile
#   switches it off. *Why:* a model trained for minutes needs a better start than "answer the
#   average dance". *Measured:* section 5 prints the error of each filter and of the model against
#   $t$.
# - **The fusion layer.** *Paper:* describes a multi-condition pairwise fusion without an
#   architecture. *Here:* each condition's tokens attend to all the other conditions' tokens, with
#   a zero-initialised candidate projection, computed once per sample (section 4, ours). *Why:* our
#   reading of the description; zero-initialised, training starts as plain EDGE. *Measured:*
#   notebook 08 (section 9) compares it with a retrained plain concatenation.
# - **Foot clean-up.** *Paper:* none. *Here:* after the last step the feet stage 1 plants stay in
#   place (the root moves against their slide) and frames below the floor are lifted
#   (`mrdlib/diffusion/contact.py`, `plant_feet`, ours). *Why:* a few denoising steps leave small
#   leg changes that read as sliding feet. *Measured:* `docs/STAGE2.md` gives its measured effect;
#   notebook 10 prints foot sliding of stage 1 and stage 2.
# - **Music features.** *Paper:* Jukebox embeddings. *Here:* EDGE's 35-D librosa features (notebook
#   01). *Why:* Jukebox needs a multi-gigabyte model and a GPU. *Measured:* not measured against
#   Jukebox.
#
# </div>

# %% [markdown]
# ## Exercise
#
# Write the forward process yourself: `my_q_sample(x0, t, noise)` must return
# $\sqrt{\bar\alpha_t}\,x_0 + \sqrt{1-\bar\alpha_t}\,\epsilon$ using `model.schedule.alphas_cumprod`
# (a float64 tensor of length $T$). The checker compares it with the library at several $t$.

# %%
from mrdlib.course.exercises import attempt, check_q_sample


def my_q_sample(x0, t, noise):
    # your code here: replace the line below
    return x0


attempt(check_q_sample, my_q_sample, model.schedule)

# %% [markdown]
# <details><summary>Solution</summary>
#
# ```python
# def my_q_sample(x0, t, noise):
#     abar = model.schedule.alphas_cumprod[t].float().view(-1, *([1] * (x0.dim() - 1)))
#     return abar.sqrt() * x0 + (1 - abar).sqrt() * noise
# ```
# </details>

# %% [markdown]
# ## Summary
#
# - The forward process is one line, $x_t = \sqrt{\bar\alpha_t}x_0 + \sqrt{1-\bar\alpha_t}\epsilon$;
#   the network predicts $x_0$ and is trained with four losses, two of them in metres after FK.
# - The tiny model predicts a residual on top of a temporal Wiener filter, which keeps each
#   frequency of the window in proportion to its signal-to-noise ratio; the mirrored window spares
#   it a jump at the window's edges.
# - The pairwise fusion lets each condition read the others before the denoiser reads them all;
#   it runs once per sample, and the candidate branch starts closed.
# - DDIM with $\eta = 0$ is deterministic; classifier-free guidance costs one batched pass.
# - EDGE's long form makes any length from fixed windows: the half-overlap constraint after
#   every step is what keeps the seams smooth.
# - The course setting refines `motion_mg` by SDEdit; section 8 measures how close it stays to
#   `motion_mg`, beside generation from noise; nulling one condition in the conditional branch measures what that condition changes,
#   step by step and in the final dance.
#
# ## Recall questions
#
# Answer each from this notebook alone (fastbook's questionnaire style):
#
# 1. Write the forward process (Eq. (7.1)); what does $\bar\alpha_t$ stand for?
# 2. What does the denoiser predict, and what are the four terms of Eq. (7.2)?
# 3. Why does FK run on the unnormalised prediction?
# 4. What are the four conditions, and what does the pairwise fusion layer (Eq. (7.3)) let each of
#    them do?
# 5. What does classifier-free guidance combine, and how are conditions dropped in training?
# 6. How does EDGE's long form make a dance of any length from fixed windows?
# 7. How does the course start stage 2, and how does that differ from the paper's start?
#
# ### Open project
#
# Train the tiny diffusion model with the paper's printed $L_\text{contact}$
# (`DiffusionConfig(contact_loss="paper")`) and compare planted-foot sliding and FID_k with EDGE's
# form, at the course setting and from noise.
#
#
# ## What's next
#
# Notebook 08 evaluates stage 1 and stage 2 with the field's metrics (FID_k, FID_g, BAS, PFC),
# including the condition ablation over held-out songs; notebook 09 runs the whole system on new
# music.
#
# ## References
#
# - Huang, Zhang, Zhang (2025). A Retrieval-Augmented Diffusion Framework for Long-Term
#   Music-to-Dance Generation (MotionRAG-Diff), Sec. 3.3.
# - Tseng, Castellon, Liu (2023). EDGE: Editable Dance Generation from Music. CVPR.
# - Ho, Jain, Abbeel (2020). Denoising Diffusion Probabilistic Models. NeurIPS.
# - Song, Meng, Ermon (2021). Denoising Diffusion Implicit Models. ICLR.
# - Nichol, Dhariwal (2021). Improved Denoising Diffusion Probabilistic Models. ICML.
# - Ho, Salimans (2022). Classifier-Free Diffusion Guidance.
# - Meng et al. (2022). SDEdit: Guided Image Synthesis and Editing with SDEs. ICLR.
# - Karras, Aittala, Aila, Laine (2022). Elucidating the Design Space of Diffusion-Based
#   Generative Models. NeurIPS.
# - Wiener (1949). Extrapolation, Interpolation, and Smoothing of Stationary Time Series. MIT Press.
# - Xie et al. (2022). Adan: Adaptive Nesterov Momentum Algorithm.
