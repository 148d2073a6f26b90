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
# into `motion_diff`, for music of any length.

# %% [markdown]
# ## Learning objectives
#
# - Run the forward process $q(x_t \mid x_0)$ on a dance and see what each noise level leaves.
# - Read the four training losses ($L_\text{simple}$, $L_\text{pos}$, $L_\text{vel}$,
#   $L_\text{contact}$) next to the functions that compute them.
# - Look inside the multi-condition pairwise fusion: which condition attends to which.
# - Sample with DDIM, with and without classifier-free guidance.
# - Generate any length with EDGE's long form, and see what the half-overlap constraint does at
#   a seam.
#
# ## Prerequisites
#
# - Notebooks 02 (contrastive model) and 06 (stage 1, `motion_mg`).
# - About 45 minutes; about 60 s of CPU when the course models are cached (the tiny diffusion
#   model trains in well under a minute when they are not).

# %% [markdown]
# ## Setup

# %%
import matplotlib.pyplot as plt
import numpy as np
import torch

import mrdlib
from mrdlib import audio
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
from mrdlib.diffusion.longform import seam_frames
from mrdlib.diffusion.losses import joints_from_vector
from mrdlib.diffusion.refine import beats_from_music, condition_pair
from mrdlib.diffusion.sample import ddim_timesteps, guided_x0
from mrdlib.graph.smoothing import SmoothingConfig, seam_roughness, velocity_change
from mrdlib.graph.stage1 import Embedder, build_graph, stage1
from mrdlib.motion import Motion
from mrdlib.render.mpl import plot_skeleton
from mrdlib.windows import starts_covering

profile = mrdlib.setup_notebook()

# %% [markdown]
# ## 1. The course models
#
# The contrastive model of notebook 02 provides two frozen parts: the motion encoder that turns
# each retrieved candidate into tokens, and the music embedding. The diffusion model is loaded
# from the cache, or trained deterministically on the synthetic world's training windows.

# %%
cm = zoo.contrastive()
model = diffusion(contrastive_model=cm)
cfg = model.cfg
print(f"window {cfg.window} frames ({cfg.window / 30:.1f} s), "
      f"T = {cfg.n_train_steps} diffusion steps, "
      f"{cfg.sample_steps} DDIM steps, guidance w = {cfg.guidance}")
print(f"denoiser: d = {cfg.denoiser.d}, {cfg.denoiser.layers} layers; "
      f"fusion: {cfg.fusion.layers} layer, "
      f"K = {cfg.fusion.n_candidates} candidates")
print("parameters:", sum(p.numel() for p in model.parameters()))

# %% [markdown]
# ## 2. The forward process
#
# DDPM adds Gaussian noise in $T$ small steps; with $\bar\alpha_t = \prod_{s \le t}(1-\beta_s)$
# any step can be sampled in one go:
#
# $$x_t = \sqrt{\bar\alpha_t}\, x_0 + \sqrt{1-\bar\alpha_t}\, \epsilon, \qquad
#   \epsilon \sim \mathcal N(0, I). \tag{forward}$$
#
# The cosine schedule $\bar\alpha_t = \cos^2\!\big(\tfrac{t/T + s}{1+s}\tfrac{\pi}{2}\big)$ keeps
# the signal for longer than a linear one. The motion is the 151-D EDGE vector, min-max normalised
# to $[-1, 1]$; below, a dance of the synthetic world noised to several $t$ and decoded back to a
# skeleton (rotations are re-orthogonalised, so even pure noise is a body, just a wrong one).

# %%
song = synth.make_song("HO", 12.0, seed=7)
x0_raw = song.motion.to_vector()[60:60 + cfg.window]
x0 = torch.as_tensor(model.normalizer.transform(x0_raw))[None]
noise = torch.randn(x0.shape, generator=torch.Generator().manual_seed(0))
ts = [0, 10, 25, 40, cfg.n_train_steps - 1]
abar = model.schedule.alphas_cumprod
noised = [model.schedule.q_sample(x0, torch.tensor([t]), noise) for t in ts]
for t, x in zip(ts, noised):
    print(f"t = {t:2d}: sqrt(abar) = {abar[t].sqrt().item():.3f}, "
          f"error to x0 (normalised units) {((x - x0) ** 2).mean().sqrt().item():.3f}")

# %%
def decode(x_norm):
    """(W, 151) normalised -> Motion."""
    return Motion.from_vector(model.normalizer.inverse_transform(x_norm.numpy()).clip(-1e3, 1e3))

fig = plt.figure(figsize=(12, 3))
for i, (t, x) in enumerate(zip(ts, noised)):
    ax = fig.add_subplot(1, len(ts), i + 1, projection="3d")
    plot_skeleton(decode(x[0]).joints()[30], ax=ax, title=f"t = {t}")
fig.suptitle("the forward process: one frame of the dance at growing noise levels")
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
# slide. Here the "prediction" is the noised dance at $t = 10$:

# %%
x_hat = noised[1].clamp(-1, 1)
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
#   \qquad h_c \leftarrow h_c + \mathrm{FF}(\mathrm{LN}(h_c)).$$
#
# The fused tokens are the denoiser's cross-attention memory; their mean joins the FiLM vector.
# None of this depends on $t$, so it runs **once per sample**. The matrix below is the share of
# each condition's attention spent on each other condition, over a batch of test windows.

# %%
test_song = synth.make_song("LO", 24.0, seed=21)
feats = audio.music_features(test_song.audio, test_song.sr)
emb = Embedder.from_contrastive(cm)
train_items = synth.make_dataset(8, 12.0, seed=0).split("train")
graph = build_graph(list(train_items), emb)
s1 = stage1(feats, graph, emb)
cands = s1.candidate_motion(graph)
W = cfg.window
starts = starts_covering(len(feats), W, W)[:-1]
win = lambda a: torch.as_tensor(np.stack([a[s:s + W] for s in starts]))  # noqa: E731

conds = {"music": win(feats), "beats": win(beats_from_music(feats)),
         "candidates": model.encode_candidates(
             win(cands).permute(0, 2, 1, 3)[:, :cfg.fusion.n_candidates]),
         "music_emb": torch.as_tensor(model.music_embedder(win(feats).numpy()))}
with torch.no_grad():
    music_n = (conds["music"] - model.music_mean) / model.music_std
    out = model.fusion({**conds, "music": music_n}, return_weights=True)
mat = condition_attention_matrix(out).numpy()
print("memory tokens per window:", out.memory.shape[1],
      {c: out.segments[c].stop - out.segments[c].start for c in CONDITIONS})
print(np.round(mat, 2))

# %%
fig, ax = plt.subplots(figsize=(4.8, 4))
im = ax.imshow(mat, cmap="magma", vmin=0, vmax=1)
ax.set_xticks(range(4), CONDITIONS, rotation=30)
ax.set_yticks(range(4), CONDITIONS)
ax.set(title="pairwise fusion: attention share", xlabel="keys (attended condition)",
       ylabel="queries")
for i in range(4):
    for j in range(4):
        ax.text(j, i, f"{mat[i, j]:.2f}", ha="center", va="center",
                color="w" if mat[i, j] < 0.5 else "k")
fig.colorbar(im, ax=ax)
plt.show()

# %% [markdown]
# ## 5. Training
#
# Training draws a window, a step $t$, noise $\epsilon$, forms $x_t$ by the forward process,
# drops each condition independently with probability 0.25 (replacing it with its learned null,
# which is what classifier-free guidance needs), and minimises the weighted sum of the four
# losses with Adan, gradient clipping at 1.0 and a warm-up EMA of the weights. The curve of the
# course model:

# %%
hist = model.meta["history"]
steps = [h["step"] for h in hist]
fig, ax = plt.subplots(figsize=(8, 3.2))
for k in ("total", "simple", "vel", "pos", "contact"):
    y = np.convolve([h[k] for h in hist], np.ones(10) / 10, mode="valid")
    ax.plot(steps[9:], y, label=k)
ax.set(yscale="log", title="training losses (moving average of 10 steps)", xlabel="step",
       ylabel="loss")
ax.legend(fontsize=8, ncol=5)
plt.show()
print(f"{len(hist)} steps; total loss first 10: {np.mean([h['total'] for h in hist[:10]]):.3f}, "
      f"last 10: {np.mean([h['total'] for h in hist[-10:]]):.3f}")

# %% [markdown]
# How far has this short training got? A denoiser should recover $x_0$ almost exactly from a
# lightly noised $x_t$ (small $t$) and fall back to an average dance only when $x_t$ is mostly
# noise. The error of $\hat x_0$ on the test song's real dance, by noise level, next to the error
# of always answering that dance's own mean pose:

# %%
x0_test = torch.as_tensor(model.normalizer.transform(
    win(test_song.motion.to_vector()[:len(feats)]).numpy()))
g = torch.Generator().manual_seed(0)
eps = torch.randn(x0_test.shape, generator=g)
print("   t | x0_hat error | linear denoiser alone | error of the mean pose")
with torch.no_grad():
    for t in (0, 5, 15, 30, 45):
        tt = torch.full((len(x0_test),), t)
        x_t = model.schedule.q_sample(x0_test, tt, eps)
        err = ((model(x_t, tt, conds=conds) - x0_test) ** 2).mean()
        lin = ((model.linear_denoiser(x_t, tt) - x0_test) ** 2).mean()
        print(f"{t:4d} | {err.item():12.4f} | {lin.item():21.4f} | "
              f"{((x0_test - x0_test.mean((0, 1))) ** 2).mean().item():.4f}")

# %% [markdown]
# Read the table honestly. A bare transformer trained for half a minute learns only the first
# plateau of x0-prediction ("answer an average dance") and ignores $x_t$; we measured exactly
# that before adding **preconditioning** (the idea of Karras et al. 2022): the model predicts
#
# $$\hat x_0 = \underbrace{\mu + k_t\,(x_t - \sqrt{\bar\alpha_t}\,\mu)}_{\text{linear denoiser}}
#   + F_\theta(x_t, t, c), \qquad
#   k_t = \frac{\sqrt{\bar\alpha_t}\,s^2}{\bar\alpha_t s^2 + 1 - \bar\alpha_t},$$
#
# the best per-dimension linear guess of $x_0$ (a Wiener filter with the training data's mean $\mu$
# and variance $s^2$) plus a learned residual $F_\theta$ that starts at zero. Near $t = 0$ the
# filter is the identity, at $t = T$ the mean pose, so the tiny model is never worse than it and the
# network spends its few steps on what the filter cannot know (compare the two error columns). EDGE
# (the `paper` profile) does not precondition. The tiny model is still far from EDGE's days of GPU
# training: sampled from pure noise its dances are poor, which is why the course runs stage 2 as a
# light SDEdit refinement of `motion_mg` (`mrdlib.profiles.Profile.tiny().refine`).

# %% [markdown]
# ## 6. The reverse process and guidance
#
# DDIM walks back along a few of the $T$ steps. At step $t$ the network predicts $\hat x_0$; the
# sample moves to the next step $t'$ by
#
# $$x_{t'} = \sqrt{\bar\alpha_{t'}}\,\hat x_0 + \sqrt{1-\bar\alpha_{t'}-\sigma^2}\,\hat\epsilon
#   + \sigma z,$$
#
# with $\sigma = 0$ for $\eta = 0$ (deterministic) and DDPM's posterior noise for $\eta = 1$.
# Classifier-free guidance mixes the conditional and unconditional predictions,
# $\hat x_0 = \hat x_0^{u} + w(\hat x_0^{c} - \hat x_0^{u})$; both passes run in one batch. We
# record $\hat x_0$ at every step for the first window:

# %%
one = {k: v[:1] for k, v in conds.items()}
cond, uncond = condition_pair(model, one)
traj = []

def x0_fn(x_t, t, i):
    x0_hat = guided_x0(model.predict_x0, x_t, t, cond, uncond, cfg.guidance)
    traj.append(x0_hat.clamp(-1, 1)[0])
    return x0_hat

gen = torch.Generator().manual_seed(0)
with torch.no_grad():
    x = sample_loop(x0_fn, torch.randn((1, W, 151), generator=gen), model.schedule,
                    ddim_timesteps(cfg.n_train_steps, cfg.sample_steps), eta=0.0, progress=False)
wrist = [decode(x0h).joints()[:, 21, 1] for x0h in traj]
fig, ax = plt.subplots(figsize=(8, 3.2))
for i in range(0, len(wrist), 3):
    ax.plot(np.arange(W) / 30, wrist[i], label=f"step {i + 1}", alpha=0.4 + 0.6 * i / len(wrist))
ax.set(title="predicted x0 during DDIM: right wrist height", xlabel="time (s)", ylabel="height (m)")
ax.legend(fontsize=8)
plt.show()
print(f"{len(traj)} DDIM steps; change of x0_hat between the last two steps: "
      f"{(traj[-1] - traj[-2]).abs().mean().item():.4f}")

# %%
def motion_energy(m):
    """Mean joint speed, m/s."""
    j = m.joints()
    return float(np.linalg.norm(np.diff(j, axis=0), axis=-1).mean() * 30)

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
# `refine` cuts the song into windows of $W$ frames every $W/2$, denoises them all together and,
# after **every** step, overwrites the first half of window $i$ with the second half of window
# $i-1$, so neighbours agree where they overlap; guidance ramps up over the first half of the
# steps; the clean windows are stitched by a crossfade of the root and a slerp of the
# rotations (after the last step neighbours' predictions of a shared half differ slightly, so
# they are crossfaded rather than overwritten). Windows are processed in chunks (memory bounded
# by the chunk, not the song). Without the constraint each window is denoised alone and the seams
# show:

# %%
diff = refine(s1.motion_mg, feats, cands, model, eta=0.0, seed=0)
loose = refine(s1.motion_mg, feats, cands, model, eta=0.0, seed=0, constrain=False)
seams = seam_frames(len(feats), W)
blend = SmoothingConfig().blend_frames(30)
for name, m in (("joint (constraint)", diff), ("independent windows", loose),
                ("stage 1 motion_mg", s1.motion_mg)):
    sm = seams if m is not s1.motion_mg else s1.stitch.seams
    print(f"{name:20s} {len(m)} frames, seam / inside 99th percentile: "
          f"{seam_roughness(m.joints(), sm, blend).ratio_mean:.2f}")

# %%
seam = int(seams[4])
span = np.arange(seam - 20, seam + 20)
fig, ax = plt.subplots(figsize=(8, 3.2))
for name, m in (("with constraint", diff), ("independent windows", loose)):
    ax.plot(span / 30, velocity_change(m.joints())[span], ".-", label=name)
ax.axvline(seam / 30, color="gray", ls="--", lw=1)
ax.set(title="largest joint velocity change around a window seam", xlabel="time (s)",
       ylabel="m / frame$^2$")
ax.legend(fontsize=8)
plt.show()

# %% [markdown]
# ## 8. `motion_diff` next to `motion_mg`
#
# Stage 2 keeps the music and the retrieved candidates as conditions; with `strength` < 1 it
# also starts from the noised `motion_mg` (SDEdit), so the refined dance keeps the retrieved
# layout. The benchmark (`benchmarks/diffusion.py`) measures both choices against stage 1 and a
# diffusion-only baseline.

# %%
sdedit = refine(s1.motion_mg, feats, cands, model, eta=0.0, seed=0, strength=0.08, guidance=1.0)
frames = [60, 240, 420, 600]
rows = (("motion_mg", s1.motion_mg), ("motion_diff", diff), ("motion_diff SDEdit 0.08", sdedit))
fig = plt.figure(figsize=(12, 8.5))
for r, (name, m) in enumerate(rows):
    j = m.joints()
    for c, f in enumerate(frames):
        ax = fig.add_subplot(len(rows), len(frames), r * len(frames) + c + 1, projection="3d")
        plot_skeleton(j[f], ax=ax, title=f"{name}, {f / 30:.0f} s")
fig.suptitle("stage 1 (top) and stage 2 from pure noise (middle) "
             "and from noised motion_mg (bottom)")
fig.tight_layout()
plt.show()
for name, m in rows[1:]:
    print(f"{name:24s} mean joint distance to motion_mg: "
          f"{np.linalg.norm(m.joints() - s1.motion_mg.joints(), axis=-1).mean():.3f} m")

# %% [markdown]
# ## Exercise
#
# Write the forward process yourself: `my_q_sample(x0, t, noise)` must return
# $\sqrt{\bar\alpha_t}\,x_0 + \sqrt{1-\bar\alpha_t}\,\epsilon$ using `model.schedule.alphas_cumprod`
# (a float64 tensor of length $T$). The checker compares it with the library at several $t$.

# %%
def my_q_sample(x0, t, noise):
    # your code here: replace the line below
    return x0


def check(fn):
    g = torch.Generator().manual_seed(1)
    x, e = torch.randn(2, 8, 151, generator=g), torch.randn(2, 8, 151, generator=g)
    for t in (0, 17, cfg.n_train_steps - 1):
        tt = torch.tensor([t, t])
        if not torch.allclose(fn(x, tt, e).float(), model.schedule.q_sample(x, tt, e), atol=1e-5):
            return f"not yet: differs from the library at t = {t}"
    return "correct: your forward process matches q_sample"

print(check(my_q_sample))

# %% [markdown]
# ## Summary
#
# - The forward process is one line, $x_t = \sqrt{\bar\alpha_t}x_0 + \sqrt{1-\bar\alpha_t}\epsilon$;
#   the network predicts $x_0$ and is trained with four losses, two of them in metres after FK.
# - The pairwise fusion lets each condition read the others before the denoiser reads them all;
#   it runs once per sample, and the candidate branch starts closed.
# - DDIM with $\eta = 0$ is deterministic; classifier-free guidance costs one batched pass.
# - EDGE's long form makes any length from fixed windows: the half-overlap constraint after
#   every step is what keeps the seams smooth.
#
# ## What's next
#
# Notebook 08 evaluates stage 1 and stage 2 with the field's metrics (FID_k, FID_g, BAS, PFC);
# notebook 09 runs the whole system on new music.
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
# - Xie et al. (2022). Adan: Adaptive Nesterov Momentum Algorithm.
