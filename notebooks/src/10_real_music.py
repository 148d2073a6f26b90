# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Real music: does the dance follow songs the synthetic world never made?
#
# Every course model learned from one synthetic world, whose music comes from the same numpy
# synthesiser the models were trained on. Here the system meets other music: songs written as
# MIDI and played by a General MIDI synthesiser (FluidSynth), with a tempo change, a waltz in
# 3/4 and a quiet intro before a loud chorus. Because the music is written from a score, its
# beats and its loudness are known exactly, so every claim about "following the music" can be
# checked against the truth.

# %% [markdown]
# ## Learning objectives
#
# - Score a beat tracker against the MIDI truth (mir_eval's F-measure), and see why a tracker
#   with one tempo per song (librosa's, the papers') cannot follow a tempo change while one with
#   a local tempo per frame can.
# - Measure the tracker's lag behind the true beats and see where the library corrects it.
# - Read the dynamic program that retimes stage 1's dance onto the music's beats (rate term,
#   skip terms, drift bound) and the warp it produces.
# - Judge the Beat Align Score (BAS) against its shift control, and derive why a dance locked
#   to strictly periodic music cannot pass the $z > 3$ test.
# - Ask two further questions of a dance: does it move more when the music is louder, and do
#   its feet stay planted?
#
# ## Prerequisites
#
# - Notebook 01 (music features and beats), 06 (stage 1), 07 (stage 2), 08 (BAS, PFC).
# - The `fluidsynth` program and a General MIDI soundfont (`make system-deps`, or
#   `apt-get install fluidsynth timgm6mb-soundfont`); `python tools/warm_cache.py` renders the
#   songs once and checks the shipped course models, so no cell below trains anything.
# - About 30 minutes; under a minute and a half of CPU once the cache is warm.

# %% [markdown]
# ## Setup

# %%
import dataclasses
import os

import matplotlib.pyplot as plt
import mir_eval
import numpy as np
from IPython.display import Markdown, display

import mrdlib
from mrdlib import beats, metrics
from mrdlib.course import report
from mrdlib.course.pipeline import MotionRAGDiff
from mrdlib.data import gm_music
from mrdlib.graph.stage1 import stage1
from mrdlib.loudness import music_loudness
from mrdlib.music import Music
from mrdlib.pulse import WEAK_PULSE, pulse_clarity

mrdlib.setup_notebook()
plt.rcParams.update({"figure.dpi": 150, "savefig.dpi": 150, "font.size": 10,
                     "axes.titlesize": 11, "axes.labelsize": 10, "xtick.labelsize": 10,
                     "ytick.labelsize": 10, "legend.fontsize": 10})
FPS = 30.0
SIGMA = 0.05                                     # BAS width (s), Bailando's 3 frames at 60 fps
NAMES = ["tempo_change_96_132", "waltz_90_3-4", "pop_110_quiet_intro"]
songs = {s.name: s for s in gm_music.heldout_music_set(names=NAMES)}   # rendered once, cached
music = {name: Music.load(s.path) for name, s in songs.items()}
pipe = MotionRAGDiff.fit(profile="tiny")         # the cached course models; the graph
print(f"{'song':22s} {'file':26s} {'length':>7s} {'tempo (BPM)':>12s} meter  beats")
for name, s in songs.items():
    print(f"{name:22s} {os.path.basename(s.path):26s} {s.duration_s:5.0f} s "
          f"{s.spec.bpm_text():>12s}   {s.meter}/4  {s.beats_s.size:5d}")

# %% [markdown]
# ## 1. Why music from MIDI
#
# The course world's songs and dances share their style, tempo, beat phase, energy and phrase
# structure by construction (notebook 01): the contrastive model, the motion graph and the
# diffusion model all learned from music of one synthesiser, at one steady tempo per song, in
# 4/4, at one loudness. Real songs change tempo, come in 3/4, grow from quiet to loud and are
# played by other instruments. A model can look good on its own world and still have learnt only
# that world.
#
# `mrdlib.data.gm_music` writes songs in code as MIDI (drums, bass, chords, melody, each with
# its General MIDI instrument) and renders them with FluidSynth and a GM soundfont. No course
# model saw these sounds. The truth comes from the score itself: the beats follow from the tempo
# map (quarter notes, the first at 0 s), the downbeats from the meter, and the loudness from the
# dynamics plan (one level per bar, scaling every note's velocity).

# %%
for name, s in songs.items():
    tm = ", ".join(f"{bpm:g} BPM from {t:.1f} s" for t, bpm in s.tempo_map)
    dyn = ", ".join(f"{lv:g} from bar {bar}" for bar, lv in s.spec.dynamics)
    inst = ", ".join(f"{role}: {gm}" for role, gm in s.spec.instrumentation)
    print(f"{name}: {s.meter}/4; tempo map {tm}; dynamics {dyn}")
    print(f"    {s.beats_s.size} beats, {s.downbeats_s.size} downbeats; {inst}")

# %% [markdown]
# ## 2. The beat grid against the MIDI truth
#
# Every beat in the course (the features' beat column, stage 2's beat condition, the beats of
# BAS) comes from Ellis's dynamic program (2007) on the onset envelope $O(t)$ (column 0 of the
# features, 30 frames per second):
#
# $$C(t) = O(t) + \max_{\tau/2 \le d \le 2\tau} \Big[ C(t - d) - \alpha \big(\log (d / \tau)
# \big)^2 \Big], \qquad \alpha = 100, \tag{10.1}$$
#
# where $\tau$ is the beat period in frames; the beats are the back-links from the last strong
# peak of $C$. `mrdlib.beats` has two trackers that differ only in $\tau$:
#
# - `fixed`: one $\tau$ for the whole song, from librosa's global tempo estimate. This is
#   `librosa.beat.beat_track`, the tracker of EDGE, Bailando and the paper.
# - `dynamic`: $\tau(t)$ from a local tempogram (4 s of envelope around each frame, a prior
#   around the global tempo, median-smoothed over 3 s), so the period can change mid-song.
#
# mir_eval's F-measure counts a tracked beat as a hit when it lies within 70 ms of a true beat
# (each true beat matched at most once); beats of the first 5 s are left out, mir_eval's default
# (a tracker needs a few beats to lock on). Here both trackers' own beats, before any correction:

# %%
def tracked(name, tracker):
    """Beat times (s) of the tracker itself and its tempo (BPM, (1,) or one per frame)."""
    frames, tempo = beats.beat_frames(music[name].features[:, 0], FPS, tracker=tracker)
    return frames / FPS, tempo


def f_measure(true_s, est_s):
    return mir_eval.beat.f_measure(mir_eval.beat.trim_beats(true_s),
                                   mir_eval.beat.trim_beats(est_s))


raw = {(n, tr): tracked(n, tr) for n in NAMES for tr in beats.TRACKERS}
print(f"{'song':22s} F fixed  F dynamic   (mir_eval, 70 ms window, from 5 s)")
for n in NAMES:
    print(f"{n:22s} {f_measure(songs[n].beats_s, raw[n, 'fixed'][0]):7.3f} "
          f"{f_measure(songs[n].beats_s, raw[n, 'dynamic'][0]):10.3f}")
TC = "tempo_change_96_132"
print(f"{TC}: what `mrd generate` prints: {report.tempo_line(music[TC])}")
print("the MIDI's tempo map: " + ", ".join(f"{b:g} BPM from {t:.1f} s"
                                          for t, b in songs[TC].tempo_map))

# %%
s_tc = songs[TC]
change_s = s_tc.tempo_map[1][0]
env = music[TC].features[:, 0]
t_env = np.arange(len(env)) / FPS
lo, hi = change_s - 6, change_s + 6
fig, (ax, bx) = plt.subplots(2, 1, figsize=(10, 6.2), gridspec_kw={"height_ratios": [3, 2]})
sel = (t_env >= lo) & (t_env <= hi)
ax.plot(t_env[sel], env[sel], color="0.35", lw=1, label="onset envelope O(t)")
top = env[sel].max()
for k, x in enumerate(s_tc.beats_s[(s_tc.beats_s >= lo) & (s_tc.beats_s <= hi)]):
    ax.axvline(x, color="tab:green", lw=0.8, alpha=0.6,
               label="true beats (MIDI)" if k == 0 else None)
for tr, y, c, mk in (("fixed", 1.12, "tab:red", "v"), ("dynamic", 1.24, "tab:blue", "o")):
    b = raw[TC, tr][0]
    b = b[(b >= lo) & (b <= hi)]
    ax.plot(b, np.full(b.size, y * top), mk, color=c, ms=5, label=f"{tr} tracker's beats")
ax.axvline(change_s, color="k", ls="--", lw=1.2, label="tempo change (MIDI)")
ax.set(title=f"{TC}: beats around the tempo change", xlabel="time (s)",
       ylabel="onset strength", xlim=(lo, hi), ylim=(0, 1.32 * top))
ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
truth_t = np.array([t for t, _ in s_tc.tempo_map] + [s_tc.duration_s])
truth_b = np.array([b for _, b in s_tc.tempo_map] + [s_tc.tempo_map[-1][1]])
bx.step(truth_t, truth_b, where="post", color="tab:green", lw=2.5, label="tempo map (MIDI)")
bx.plot(t_env, raw[TC, "dynamic"][1], color="tab:blue", lw=1.3, label="dynamic: local tempo")
bx.axhline(float(raw[TC, "fixed"][1][0]), color="tab:red", lw=1.3, ls="-.",
           label="fixed: one tempo")
bx.set(title="tempo: the MIDI's against each tracker's", xlabel="time (s)", ylabel="BPM",
       xlim=(0, s_tc.duration_s))
bx.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
fig.tight_layout()
plt.show()

# %% [markdown]
# ## 3. The tracker's lag
#
# The onset envelope is a spectral flux: the rise of a log-mel spectrogram taken over a window of
# about a tenth of a second, in frames of a thirtieth. It peaks after a note's attack, not on it,
# so every tracked beat trails the true one. `beats.TRACKER_LAG_S` is that lag, measured on the
# course world; `Music.dance_beats(tracker)`, the beats stage 1 retimes the dance onto, are the
# tracker's beats moved earlier by it. The features' beat column and BAS's music beats keep the
# tracker's own beats, as the published protocol computes them.
#
# Below, for each tracked beat within 0.1 s of a true beat (the same beat), the difference
# tracked $-$ true: its median for the tracker's own beats and for `dance_beats` (lag taken
# off), and mir_eval's F-measure of both:

# %%
def lag_s(true_s, est_s, within_s=0.1):
    """Median of (tracked - nearest true beat) over tracked beats within ``within_s`` of one."""
    d = est_s[:, None] - true_s[None, :]
    nearest = d[np.arange(len(est_s)), np.abs(d).argmin(axis=1)]
    near = nearest[np.abs(nearest) < within_s]
    return float(np.median(near)), near.size, len(est_s)


print(f"beats.TRACKER_LAG_S = {beats.TRACKER_LAG_S * 1000:.0f} ms "
      f"(one frame at 30 fps is {1000 / FPS:.1f} ms)")
print(f"{'song':22s} {'tracker':8s} median lag  beats used  after correction   F raw  "
      f"F corrected")
lags = []
for n in NAMES:
    for tr in beats.TRACKERS:
        med, used, total = lag_s(songs[n].beats_s, raw[n, tr][0])
        after = lag_s(songs[n].beats_s, music[n].dance_beats(tr))[0]
        lags.append(med)
        print(f"{n:22s} {tr:8s} {med * 1000:7.0f} ms {used:5d} of {total:3d} "
              f"{after * 1000:11.0f} ms   {f_measure(songs[n].beats_s, raw[n, tr][0]):7.3f} "
              f"{f_measure(songs[n].beats_s, music[n].dance_beats(tr)):8.3f}")
print(f"median over these rows {np.median(lags) * 1000:.0f} ms, "
      f"against TRACKER_LAG_S {beats.TRACKER_LAG_S * 1000:.0f} ms")

# %% [markdown]
# ### Is there a pulse at all?
#
# A tracker always returns beats: on a steady tone or on noise it still lays a grid at about its
# prior tempo, and a tempo or BAS read from that grid is a guess. Music with a pulse has an onset
# envelope $o$ (mean removed, $T$ frames) that repeats itself one beat later, so
# `mrdlib.pulse.pulse_clarity` takes the largest normalised autocorrelation over the beat
# periods $l$ of 30 to 200 BPM:
#
# $$a(l) = \frac{\frac{1}{T - l}\sum_t o_t\, o_{t+l}}{\frac{1}{T}\sum_t o_t^2}, \qquad
# \text{clarity} = \max_{l} a(l).$$
#
# `mrd generate` prints "no clear pulse" instead of a tempo and a BAS under `pulse.WEAK_PULSE`.
# The three songs, and three signals without a beat:

# %%
rng = np.random.default_rng(0)
t_s = np.arange(20 * 22050) / 22050
random_clicks = np.zeros_like(t_s)
for start in np.sort(rng.uniform(0.2, 19.8, 40)):
    i = int(start * 22050)
    random_clicks[i:i + 440] += 0.5 * np.sin(2 * np.pi * 1000 * t_s[:440]) * np.exp(
        -t_s[:440] / 0.004)
no_beat = {"steady 440 Hz tone": 0.3 * np.sin(2 * np.pi * 440 * t_s),
           "white noise": 0.1 * rng.standard_normal(len(t_s)),
           "clicks at random times": random_clicks}
print(f"{'music':24s} pulse clarity   (no clear pulse under {WEAK_PULSE:g})")
for n in NAMES:
    print(f"{n:24s} {pulse_clarity(music[n].features[:, 0]):6.2f}")
for name, y in no_beat.items():
    clarity = pulse_clarity(Music.load(y.astype(np.float32), 22050).features[:, 0])
    print(f"{name:24s} {clarity:6.2f}")

# %% [markdown]
# ## 4. Retiming stage 1 onto the beats
#
# Retrieval chooses clips whose content fits each music window, but nothing in the paper's stage
# 1 puts the clips' own beats (the moments the body comes to rest: local minima of joint speed,
# the beats BAS counts) on the music's beats. `mrdlib.graph.retiming` adds a smooth time warp
# $s(t)$, output time $t \mapsto$ source time $s$ of the stitched dance, through anchors
# $(b_j, m_i)$: music beat $b_j$ shows dance beat $m_i$. The anchors are the cheapest chain
# from $(0, 0)$ to $(D, D)$ ($D$ the dance's length) found by dynamic programming over
# (music beat, dance beat) pairs:
#
# $$\text{cost} = \sum_{\text{consecutive anchors}} \Big[\, \lambda_r \,(\log r)^2
# + \lambda_b\, n_b + \lambda_d\, n_d \,\Big], \qquad
# r = \frac{m_i - m_{i'}}{b_j - b_{j'}}, \quad r_{\min} \le r \le r_{\max},
# \quad |m_i - b_j| \le \Delta, \tag{10.2}$$
#
# with $r$ the playback rate between two anchors ($\lambda_r$ makes playing faster or slower
# than recorded expensive), $n_b$ and $n_d$ the music and dance beats skipped between them
# ($\lambda_b$, $\lambda_d$; at most `max_skip` of each), and the **drift bound** $\Delta$: a
# dance beat may only be moved by up to $\Delta$ seconds, so the dance never leaves the window
# retrieval chose it for. Between anchors $s(t)$ is a monotone cubic (PCHIP), so the rate
# changes smoothly; rotations are slerped and the root interpolated at the warped times. The
# output keeps the dance's length. The music beats are `Music.dance_beats("dynamic")` (lag
# taken off), the dance beats `metrics.motion_beats`.
#
# The tiny profile runs stage 1 with it (`Stage1Config.tiny()`); the paper's stage 1 (and
# `Stage1Config()`) stops after stitching. Both, on the waltz:

# %%
cfg_retimed = pipe.profile.stage1                            # Stage1Config.tiny(): retime on
cfg_plain = dataclasses.replace(cfg_retimed, retime=None)    # the paper's stage 1
rc = cfg_retimed.retime
print(f"RetimeConfig: rate weight {rc.rate_weight}, skip_music {rc.skip_music}, "
      f"skip_dance {rc.skip_dance}, max_skip {rc.max_skip}, rate in [{rc.min_rate}, "
      f"{rc.max_rate}], drift bound {rc.max_drift_s} s")
dances = {}                                                  # (song, dance) -> Motion
retimings = {}
for n in NAMES:
    plain = stage1(music[n], pipe.graph, pipe.contrastive, config=cfg_plain)
    gen = pipe.generate(music[n], stage=2, seed=0)           # stage 1 (retimed), then stage 2
    dances[n, "stage 1, as retrieved"] = plain.motion_mg
    dances[n, "stage 1, retimed"] = gen.motion_mg
    dances[n, "stage 2"] = gen.motion
    retimings[n] = gen.stage1.retiming
DANCES = ["stage 1, as retrieved", "stage 1, retimed", "stage 2"]
print(f"{'song':22s} music beats    rate between    rate frame    largest")
print(f"{'':22s} anchored       anchors         to frame      |s(t) - t|")
for n in NAMES:
    rt = retimings[n]
    chord = np.diff(rt.anchors_src) / np.diff(rt.anchors_out)
    drift = np.abs(rt.source_frames - np.arange(len(rt.source_frames))).max() / FPS
    print(f"{n:22s} {rt.matched:3d} of {rt.n_music_beats:3d}   {chord.min():.2f} to "
          f"{chord.max():.2f}    {rt.rates.min():.2f} to {rt.rates.max():.2f}  {drift:8.3f} s")

# %% [markdown]
# The DP bounds the rate $r$ of each chord between two anchors; the PCHIP curve through them has
# its own slope frame by frame, which can leave $[r_{\min}, r_{\max}]$ near sharp changes of
# rate and at the ends (its end slopes are extrapolated). The warp of the waltz over eight
# seconds, and its offset over the whole song:

# %%
WZ = "waltz_90_3-4"
rt = retimings[WZ]
t_out = np.arange(len(rt.source_frames)) / FPS
s_src = rt.source_frames / FPS
w0, w1 = 11.5, 15.5
fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.6), gridspec_kw={"width_ratios": [1, 1.5]},
                             layout="constrained")
sel = (t_out >= w0) & (t_out <= w1)
ax.plot(t_out[sel], t_out[sel], color="0.6", ls="--", lw=1, label="no warp, s = t")
ax.plot(t_out[sel], s_src[sel], color="tab:blue", lw=1.6, label="warp s(t) (PCHIP)")
a_sel = (rt.anchors_out >= w0) & (rt.anchors_out <= w1)
ax.plot(rt.anchors_out[a_sel], rt.anchors_src[a_sel], "o", color="tab:red", ms=5,
        label="anchors (music beat, dance beat)")
ax.set(title=f"{WZ}: the warp, {w0:g}-{w1:g} s", xlabel="output time t (s)",
       ylabel="source time s (s)")
ax.set_aspect("equal")
bx.axhspan(-rc.max_drift_s, rc.max_drift_s, color="0.9", label="drift bound")
bx.plot(t_out, s_src - t_out, color="tab:blue", lw=1.2, label="s(t) - t")
bx.plot(rt.anchors_out, rt.anchors_src - rt.anchors_out, "o", color="tab:red", ms=3,
        label="anchors")
bx.set(title="offset of the warp over the whole song", xlabel="output time t (s)",
       ylabel="s(t) - t (s)", ylim=(-1.4 * rc.max_drift_s, 1.4 * rc.max_drift_s))
ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.16), frameon=False)
bx.legend(loc="upper left", bbox_to_anchor=(0.0, -0.16), ncol=3, frameon=False)
plt.show()

# %% [markdown]
# What the warp does to the dance: its motion beats (speed minima) against the waltz's true
# beats, before and after retiming, and after stage 2 refines the retimed dance. Downbeats are
# the taller marks.

# %%
r0, r1 = 20.0, 30.0
true_b = songs[WZ].beats_s
down = songs[WZ].downbeats_s
fig, ax = plt.subplots(figsize=(10, 3.6))
rows = [("music beats (MIDI)", true_b)] + [
    (d, metrics.motion_beats(dances[WZ, d].joints(), FPS)) for d in DANCES]
colours = ["tab:green", "tab:orange", "tab:blue", "tab:purple"]
for k, x in enumerate(true_b[(true_b >= r0) & (true_b <= r1)]):
    ax.axvline(x, color="tab:green", lw=0.6, alpha=0.35)
for i, ((label, ev), c) in enumerate(zip(rows, colours)):
    ev = ev[(ev >= r0) & (ev <= r1)]
    y = len(rows) - 1 - i
    ax.eventplot(ev, lineoffsets=y, linelengths=0.6, colors=c, linewidths=2)
    if i == 0:
        dn = down[(down >= r0) & (down <= r1)]
        ax.eventplot(dn, lineoffsets=y, linelengths=0.9, colors=c, linewidths=3)
ax.set_yticks(range(len(rows)))
ax.set_yticklabels([r[0] for r in rows][::-1])
ax.set(title=f"{WZ}: motion beats against the music's beats, {r0:.0f}-{r1:.0f} s",
       xlabel="time (s)", xlim=(r0, r1), ylim=(-0.6, len(rows) - 0.4))
ax.grid(False)
fig.tight_layout()
plt.show()
for d in DANCES:
    mb = metrics.motion_beats(dances[WZ, d].joints(), FPS)
    near = np.abs(mb[None, :] - true_b[:, None]).min(axis=1) <= SIGMA
    print(f"{d:22s} {near.sum():3d} of the waltz's {true_b.size} beats have a motion beat "
          f"within {SIGMA * 1000:.0f} ms")

# %% [markdown]
# ## 5. BAS against its shift control
#
# Bailando's Beat Align Score averages, over the music beats $b$, how close the nearest motion
# beat $d$ comes: $\text{BAS} = \frac{1}{|B_m|} \sum_b \exp\big(-\min_d (d - b)^2 / 2\sigma^2
# \big)$ with $\sigma = 0.05$ s. A dance full of motion beats scores well against *any* music,
# so BAS alone cannot say whether it follows *this* music. The shift control
# (`metrics.bas_shift_control`) scores the same dance against the music shifted circularly by 20
# random offsets of at least 1 s: the chance level of this dance's own beat density.
# `beat_alignment_report` puts them side by side as $z = (\text{BAS} - \text{mean}) /
# \text{std}$; the library's strict test is $z > 3$. The music beats here are the MIDI's true
# beats.

# %%
print(f"{'song':22s} {'dance':22s}   BAS   shift mean +- std      z")
bas_rows = {}
for n in NAMES:
    for d in DANCES:
        rep = metrics.beat_alignment_report(dances[n, d].joints(), songs[n].beats_s, FPS)
        bas_rows[n, d] = rep
        print(f"{n:22s} {d:22s} {rep.bas:6.3f} {rep.shift_mean:9.3f} +- {rep.shift_std:5.3f} "
              f"{rep.z:7.1f}")
print(f"\n{TC}, stage 2, as `mrd generate` prints it (tracked beats):")
print("  " + report.beat_line(music[TC], dances[TC, "stage 2"]))

# %% [markdown]
# ### Why a dance locked to periodic music cannot reach $z > 3$
#
# Take the best dance there is: one motion beat exactly on every music beat, the music strictly
# periodic with period $P$. Its BAS is 1. Shift the music by $u$: every music beat moves by $u$,
# and its nearest motion beat is now $\delta(u)$ away, the distance from $u$ to the nearest whole
# multiple of $P$. A shift near a whole number of beat periods re-aligns the dance, so the
# shifted score $f(u) = \exp(-\delta^2 / 2\sigma^2)$ is high again. For a random shift,
# $\delta$ is uniform on $[-P/2, P/2]$, and for $\sigma \ll P$:
#
# $$m = \mathbb{E}[f] = \frac{1}{P}\int_{-P/2}^{P/2} e^{-\delta^2 / 2\sigma^2}\, d\delta
# \approx \frac{\sigma\sqrt{2\pi}}{P}, \qquad
# \mathbb{E}[f^2] = \frac{1}{P}\int_{-P/2}^{P/2} e^{-\delta^2 / \sigma^2}\, d\delta
# \approx \frac{\sigma\sqrt{\pi}}{P}, \tag{10.3}$$
#
# $$s = \sqrt{\mathbb{E}[f^2] - m^2}, \qquad z_{\max} = \frac{1 - m}{s}. \tag{10.4}$$
#
# No dance can score above 1, so no dance can beat its shift control by more than $z_{\max}$ on
# such music (up to the sampling noise of 20 shifts). Computed, checked against a dense grid of
# shifts, and measured by the library on a synthetic dance that is locked to a 120 BPM grid by
# construction:
#
# Two things loosen the bound on a real song. Twenty shifts estimate $m$ and $s$ only roughly,
# so the measured z scatters around $z_{\max}$. And the shift is circular: a beat pushed past
# the end $D$ comes back at $b + u - D$, so unless the song is a whole number of beats long,
# the wrapped beats land off the grid and no shift re-aligns the whole dance. Rather than trust
# the formula, `metrics.on_beat_reference(beats, D)` measures the ceiling on the song itself: the
# report of a reference dance with a motion beat on every music beat, against the same 20
# shifts.

# %%
def z_max(bpm, sigma=SIGMA):
    """(z_max, m, s) of a dance locked to strictly periodic beats at ``bpm``."""
    P = 60.0 / bpm
    m = sigma * np.sqrt(2 * np.pi) / P
    s = np.sqrt(sigma * np.sqrt(np.pi) / P - m ** 2)
    return (1 - m) / s, m, s


def z_max_grid(bpm, sigma=SIGMA):
    P = 60.0 / bpm
    u = np.linspace(0, P, 200001)
    f = np.exp(-np.minimum(u, P - u) ** 2 / (2 * sigma ** 2))
    return (1 - f.mean()) / f.std()


z120, m120, s120 = z_max(120)
print(f"120 BPM, sigma {SIGMA} s: m = {m120:.3f}, s = {s120:.3f}, z_max = {z120:.2f} "
      f"(dense grid of shifts: {z_max_grid(120):.2f})")
for bpm in (90, 96, 110, 132):
    print(f"{bpm:4d} BPM: z_max = {z_max(bpm)[0]:.2f}")

# a dance locked to 120 BPM: the joints slow down to a stop-like minimum on every beat
period = 15                                              # frames: 0.5 s at 30 fps
n_frames = 1800
step = 0.01 * (1.05 - np.cos(2 * np.pi * np.arange(n_frames - 1) / period))
x = np.concatenate([[0.0], np.cumsum(step)])
locked = np.zeros((n_frames, 24, 3))
locked[..., 0] = x[:, None]
locked[..., 1] = np.linspace(0, 1.6, 24)[None, :]
grid_beats = np.arange(0, n_frames / FPS, period / FPS)
rep_locked = metrics.beat_alignment_report(locked, grid_beats, FPS)
print(f"locked synthetic dance at 120 BPM, 20 shifts: {rep_locked}")
rep_many = metrics.beat_alignment_report(locked, grid_beats, FPS, n_shifts=2000)
print(f"the same with 2000 shifts: z = {rep_many.z:.2f} (bound {z120:.2f}); with 20 shifts "
      f"z = {rep_locked.z:.2f}, {'above' if rep_locked.z > z120 else 'below'} the bound by "
      f"the sampling noise of so few shifts")

# %%
lines = []
for n in NAMES:
    rep = bas_rows[n, "stage 1, retimed"]
    D = (len(dances[n, "stage 1, retimed"]) - 1) / FPS
    ceiling = metrics.on_beat_reference(songs[n].beats_s, D)
    tempi = {b for _, b in songs[n].tempo_map}
    if len(tempi) == 1:
        bpm = tempi.pop()
        beats_long = D * bpm / 60
        formula = (f"the formula's z_max = {z_max(bpm)[0]:.2f} for {bpm:g} BPM; the song is "
                   f"{beats_long:.2f} beats long")
    else:
        formula = "its tempo changes, so no shift re-aligns a dance on both tempi at once"
    reach = "so z > 3 is out of reach for any dance" if ceiling.z <= 3 else "z > 3 is possible"
    before = bas_rows[n, "stage 1, as retrieved"]
    lines.append(f"- **{n}**: retiming takes stage 1's BAS from {before.bas:.3f} (z = "
                 f"{before.z:.1f}) to {rep.bas:.3f} (z = {rep.z:.1f}). A dance with a motion beat "
                 f"on every MIDI beat reaches z = {ceiling.z:.2f} against the same shifts "
                 f"({formula}): {reach}. The retimed dance "
                 f"{'passes' if rep.follows_beats else 'does not pass'} the strict test.")
display(Markdown("\n".join(lines)))

# %% [markdown]
# ## 6. Energy: does the dance follow the loudness?
#
# `pop_110_quiet_intro` grows louder in three steps (its dynamics plan, printed in section 1,
# scales the velocity of every note). `metrics.energy_curves` averages, per second, the
# dance's mean joint speed (m/s) and a music curve; `energy_correlation` is their Pearson
# correlation ($> 0$: the dance moves more where the music is louder). The music curve is the
# **loudness** `mrdlib.loudness.loudness_db`, the RMS level of each 1/30 s frame in dB:
#
# $$L_t = 10 \log_{10} \frac{1}{|F_t|} \sum_{n \in F_t} y_n^2 \qquad (\text{ours})$$
#
# over the samples $F_t$ of frame $t$. The onset envelope (feature column 0) is the other
# candidate; it measures change in a log spectrogram, a difference of decibels, so it hardly grows
# when the whole mix gets louder; the table prints both.
#
# Beside the three dances, stage 1 with the energy term `Stage1Config.energy_weight` $\lambda$
# (ours, off in the tiny profile). For window $w$ and clip $c$ it adds to the emission
#
# $$\lambda\, e_{wc} = -\lambda\, z_w\, z_{wc} \qquad (\text{ours})$$
#
# where $z_w$ is the window's mean loudness standardised over the song (spread at least 3 dB) and
# $z_{wc}$ the clip's log mean joint speed standardised among the window's 32 best-fitting clips
# (capped at $\pm 2$): a loud window prefers the livelier of the clips that fit, a quiet one the
# calmer, and a window of average loudness keeps its emission.

# %%
QI = "pop_110_quiet_intro"
ENERGY_WEIGHT = 0.2
loud_qi, onset_qi = music_loudness(music[QI]), music[QI].features[:, 0]
energetic = stage1(music[QI], pipe.graph, pipe.contrastive,
                   config=dataclasses.replace(cfg_retimed, energy_weight=ENERGY_WEIGHT)).motion_mg
WITH_TERM = f"stage 1, retimed, energy {ENERGY_WEIGHT:g}"
energy_dances = {d: dances[QI, d] for d in DANCES}
energy_dances[WITH_TERM] = energetic
bar_s = 60.0 / songs[QI].spec.bpm * songs[QI].meter
sections = [(bar * bar_s, lv) for bar, lv in songs[QI].spec.dynamics]
curves = {d: metrics.energy_curves(m.joints(), FPS, loud_qi, FPS)
          for d, m in energy_dances.items()}
onset_sec = metrics.energy_curves(energetic.joints(), FPS, onset_qi, FPS)[1]
sec_t = np.arange(len(next(iter(curves.values()))[1])) + 0.5
edges = [t for t, _ in sections] + [songs[QI].duration_s]
in_level = [(sec_t >= a) & (sec_t < b) for a, b in zip(edges[:-1], edges[1:])]
print(f"{'dance':32s} r(loudness) r(onset)   mean motion energy (m/s) per dynamics level")
print(f"{'':32s} {'':21s} " + "  ".join(f"level {lv:g}" for _, lv in sections))
corr, corr_onset = {}, {}
for d, (mot, mus) in curves.items():
    corr[d] = metrics.energy_correlation(energy_dances[d].joints(), FPS, loud_qi, FPS)
    corr_onset[d] = metrics.energy_correlation(energy_dances[d].joints(), FPS, onset_qi, FPS)
    print(f"{d:32s} {corr[d]:10.2f} {corr_onset[d]:9.2f} {'':1s}"
          + "  ".join(f"{mot[m].mean():8.2f}" for m in in_level))
mus = next(iter(curves.values()))[1]
print(f"{'music loudness (dB)':32s} {'':21s} " + "  ".join(f"{mus[m].mean():8.1f}"
                                                            for m in in_level))
print(f"{'music onset strength':32s} {'':21s} " + "  ".join(f"{onset_sec[m].mean():8.2f}"
                                                             for m in in_level))

# %%
fig, (ax, bx) = plt.subplots(2, 1, figsize=(10, 5.6), sharex=True)
for (a, lv), b in zip(sections, edges[1:]):
    for axis in (ax, bx):
        axis.axvspan(a, b, color=plt.cm.Greys(0.15 + 0.3 * lv), alpha=0.5, lw=0)
    ax.text((a + b) / 2, 1.02, f"level {lv:g}", ha="center", va="bottom", fontsize=10,
            transform=ax.get_xaxis_transform())
ax.plot(sec_t, mus, "k.-", lw=1.3, label="music: mean loudness")
ax.set(ylabel="loudness (dB)")
ax.set_title(f"{QI}: per-second energy (shading: the MIDI's dynamics level)", pad=18)
ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
for (d, (mot, _)), c in zip(curves.items(), ["tab:orange", "tab:blue", "tab:purple",
                                             "tab:red"]):
    bx.plot(sec_t, mot, ".-", lw=1.2, color=c, label=f"{d} (r = {corr[d]:.2f})")
bx.set(xlabel="time (s)", ylabel="mean joint speed (m/s)", xlim=(0, songs[QI].duration_s))
bx.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
fig.tight_layout()
plt.show()

# %%
def follows(r):
    if r > 0.5:
        return "moves more where the music is louder: it follows the loudness"
    if r > 0.2:
        return "tends to move more where the music is louder: it follows the loudness weakly"
    if r < -0.2:
        return "moves *less* where the music is louder: it goes against the loudness"
    return "barely changes with the loudness: it does not follow it"


display(Markdown("\n".join(
    f"- {d}: r = {corr[d]:.2f}, the dance {follows(corr[d])}." for d in corr)))

# %% [markdown]
# One song shows the mechanism; what the term buys and costs over many songs is a benchmark's
# job. `python benchmarks/energy.py` sweeps $\lambda$ on the twelve held-out GM songs and on the
# course world's held-out songs (FID and BAS as in notebook 09), and stores its figures in
# `benchmarks/results/energy.json`, read here:

# %%
import json  # noqa: E402

with open(os.path.join(os.path.dirname(mrdlib.__file__), "..", "benchmarks", "results",
                       "energy.json")) as fh:
    sweep = json.load(fh)
print(f"{'weight':>6s} {'source':8s} | GM set: r(loud)   BAS |  course world: r(loud)  FID_k  "
      f"FID_g    BAS     PFC")
for e in sweep["sweep"]:
    r, y = e["real"], e["synthetic"]
    print(f"{e['weight']:6g} {e['source']:8s} | {r['loudness_corr']:+13.2f} {r['bas']:6.3f} | "
          f"{y['loudness_corr']:+20.2f} {y['fid_k']:6.2f} {y['fid_g']:6.2f} {y['bas']:6.3f} "
          f"{y['pfc']:7.4f}")
gt_r = sweep["ground_truth_loudness_corr"]
first_03 = next((e for e in sweep["sweep"] if e["source"] == "loudness"
                 and e["real"]["loudness_corr"] >= 0.3), None)
base = sweep["sweep"][0]["synthetic"]
lines = [f"- The course world's own dancers follow the loudness at r = {gt_r:+.2f} "
         f"(onset envelope: {sweep['ground_truth_onset_corr']:+.2f}); stage 1 without the term at "
         f"{base['loudness_corr']:+.2f}."]
if first_03:
    y = first_03["synthetic"]
    lines.append(f"- The smallest weight that reaches r >= 0.3 on the GM set on average is "
                 f"{first_03['weight']:g} (r = {first_03['real']['loudness_corr']:.2f}); there the "
                 f"course world's FID_k goes from {base['fid_k']:.2f} to {y['fid_k']:.2f}, FID_g "
                 f"from {base['fid_g']:.2f} to {y['fid_g']:.2f}, BAS from {base['bas']:.3f} to "
                 f"{y['bas']:.3f} and PFC from {base['pfc']:.4f} to {y['pfc']:.4f}, which is why the "
                 f"tiny profile leaves the term off.")
display(Markdown("\n".join(lines)))

# %% [markdown]
# ## 7. Feet
#
# Two checks that need no reference dance (`mrdlib.metrics.physics`): the **planted-foot speed**,
# the median horizontal speed (m/s) of the ankles and toes over the frame pairs where they are on
# the floor (within 5 cm) and hardly moving up or down (0 when planted feet stay put), and the
# **below-floor fraction**, the fraction of frames on which some joint sinks more than 2 cm below
# the floor. EDGE's PFC (notebook 08) beside them.

# %%
print(f"{'song':22s} {'dance':22s} planted-foot speed  below floor    PFC")
feet = {}
for n in NAMES:
    for d in DANCES:
        j = dances[n, d].joints()
        feet[n, d] = (metrics.planted_foot_speed(j, FPS), metrics.below_floor_fraction(j),
                      metrics.pfc(j, FPS))
        print(f"{n:22s} {d:22s} {feet[n, d][0]:12.3f} m/s {feet[n, d][1]:10.1%} "
              f"{feet[n, d][2]:7.3f}")
mean_feet = {d: np.mean([feet[n, d] for n in NAMES], axis=0) for d in DANCES}
s1, s2 = mean_feet["stage 1, retimed"], mean_feet["stage 2"]
def compare(a, b, more, less):
    return more if a > b else less if a < b else "equally"


display(Markdown(
    f"Over the three songs, stage 2's planted feet slide at {s2[0]:.3f} m/s against "
    f"{s1[0]:.3f} m/s for the retimed stage 1 it refines (its feet slide "
    f"{compare(s2[0], s1[0], 'more', 'less')}), and {s2[1]:.1%} of its frames put a joint below "
    f"the floor against {s1[1]:.1%} ({compare(s2[1], s1[1], 'more often', 'less often')})."))

# %% [markdown]
# <div style="border: 2px solid #1b6ca8; border-radius: 6px; padding: 0.6em 1em;">
#
# **Where this differs from the paper**
#
# Each item: what the paper does, what this notebook does, why, and where the effect is measured
# (the list for the whole course: `docs/DEVIATIONS.md`).
#
# - **Beat retiming.** *Paper:* stage 1 retrieves and stitches only. *Here:* the beat-aware
#   retiming of section 4 (the dynamic programme over beat anchors, the rate and drift bounds, the
#   PCHIP warp, `mrdlib/graph/retiming.py`) is ours, and so are the dynamic tracker (a local tempo
#   per frame) and the lag correction of the beats the dance is retimed onto. *Why:* on music
#   unlike the training world's, retrieved clips do not put their beats on the music's beats.
#   *Measured:* section 4 prints each song's warp, section 5 the BAS of each dance against its
#   shift control.
# - **Beats.** *Paper:* its features, beat condition and BAS use librosa's fixed-tempo tracker.
#   *Here:* the same tracker (`fixed` here) beside the dynamic one, whose beats also move half a
#   beat when the kick drum sits between them (`mrdlib.beat_phase`, ours), scored against exact
#   MIDI beats. *Why:* a tempo change defeats a single tempo per song, and off-beat hi-hats pull
#   the tracker onto the off-beats. *Measured:* section 2 prints each tracker's F-measure;
#   `benchmarks/beats.py` the phase check's ratio per song.
# - **Evaluation.** *Paper:* reports BAS alone. *Here:* BAS beside the shift control, the energy
#   correlation and the foot checks of sections 5 to 7 (ours). *Why:* a BAS on periodic music says
#   little without a control (section 5). *Measured:* sections 5 to 7.
# - **Foot clean-up and energy.** *Paper:* none. *Here:* stage 2's foot clean-up
#   (`mrdlib/diffusion/contact.py`) is ours; the energy term of stage 1 (`energy_weight`) is ours
#   and off in every profile. *Why:* see notebooks 06 and 07. *Measured:* section 7 prints foot
#   sliding and floor contact of stage 1 and stage 2.
#
# </div>

# %% [markdown]
# ## Exercise
#
# Write the ground truth yourself: map a tempo map `[(time_s, bpm), ...]` (sorted, the first
# entry at 0 s, every change on a beat) to the beat times. The first beat is at 0 s, each beat
# lasts $60 / \text{bpm}$ seconds of the tempo in force at its start, and the song's beats are
# every beat that starts **strictly before** `duration_s`. The checker tries a hand-made map, the
# tempo-change song and the gradual ramp of `tempo_ramp_80_140` (a change on every beat of the
# ramp), against the truth `gm_music` writes its MIDI from (`tests/test_exercises.py` makes sure
# it rejects typical wrong answers).

# %%
from mrdlib.course.exercises import attempt, check_tempo_map_beats


def beats_from_tempo_map(tempo_map, duration_s):
    """Beat times (s), (B,), of a tempo map [(time_s, bpm), ...]. Replace the line below."""
    return None


attempt(check_tempo_map_beats, beats_from_tempo_map)

# %% [markdown]
# <details><summary>Solution</summary>
#
# ```python
# def beats_from_tempo_map(tempo_map, duration_s):
#     times = np.array([t for t, _ in tempo_map])
#     bpms = [b for _, b in tempo_map]
#     out, t = [], 0.0
#     while t < duration_s:
#         out.append(t)
#         k = int(np.searchsorted(times, t + 1e-9, side="right")) - 1   # the tempo in force
#         t += 60.0 / bpms[k]
#     return np.array(out)
# ```
# </details>

# %% [markdown]
# ## Summary
#
# - Songs written as MIDI and played by a GM synthesiser are music no course model has heard,
#   with an exact truth: beats from the tempo map and meter, loudness from the dynamics plan.
# - A tracker is scored against that truth with mir_eval's F-measure; a tracker with one tempo
#   per song and one with a local tempo share Ellis's dynamic program and differ in $\tau$ only.
# - Tracked beats trail the true ones (the onset envelope peaks after the attack); the library
#   moves the beats the dance is retimed onto earlier by `TRACKER_LAG_S`.
# - A tracker returns beats even without a pulse; the pulse clarity (how much the onset envelope
#   repeats one beat later) says whether there was one to find.
# - Retiming is a DP over (music beat, dance beat) anchors with a rate term, skip terms and a
#   drift bound, and a PCHIP warp through the anchors.
# - BAS needs its shift control; on strictly periodic music even a perfectly locked dance stays
#   near $z_{\max} = (1 - m)/s$; `metrics.on_beat_reference` measures a song's own ceiling (20
#   shifts and the circular wrap move it).
# - What this run measured, from the numbers above:

# %%
tc_f = {tr: f_measure(s_tc.beats_s, raw[TC, tr][0]) for tr in beats.TRACKERS}
display(Markdown("\n".join([
    f"- Tempo change: F-measure {tc_f['dynamic']:.3f} for the dynamic tracker against "
    f"{tc_f['fixed']:.3f} for the fixed one.",
    f"- Lag: median {np.median(lags) * 1000:.0f} ms behind the true beats on these songs "
    f"(the library corrects {beats.TRACKER_LAG_S * 1000:.0f} ms).",
    "- BAS z-score of stage 1, as retrieved -> retimed -> stage 2: " + "; ".join(
        f"{n} {bas_rows[n, DANCES[0]].z:.1f} -> {bas_rows[n, DANCES[1]].z:.1f} -> "
        f"{bas_rows[n, DANCES[2]].z:.1f}" for n in NAMES) + f" (z_max at 120 BPM "
    f"{z120:.2f}).",
    f"- Loudness on {QI}: r = {corr['stage 2']:.2f} for stage 2, "
    f"{corr[WITH_TERM]:.2f} for stage 1 with the energy term at weight {ENERGY_WEIGHT:g}.",
    f"- Feet: planted-foot speed {s1[0]:.3f} m/s (stage 1, retimed) against {s2[0]:.3f} m/s "
    f"(stage 2), mean of the three songs.",
])))

# %% [markdown]
# ## Recall questions
#
# Answer each from this notebook alone (fastbook's questionnaire style):
#
# 1. Why does music written as MIDI and played by a synthesiser give an exact truth?
# 2. What is the tracker's lag, and how is it corrected?
# 3. How do the fixed and dynamic trackers differ (Eq. (10.1))?
# 4. What does the retiming cost of Eq. (10.2) trade off, and which bounds keep the warp sensible?
# 5. What is BAS's shift control, and why can a dance locked to periodic music not reach a high
#    $z$?
# 6. Which foot checks does the notebook report besides BAS?
#
# ### Open project
#
# Write a new MIDI song with a slow tempo ramp and a meter change, render it, and find the retiming
# settings (`RetimeConfig`) that keep the dance on the beats without playback rates outside the
# bounds; report F-measure, BAS with its shift control and foot sliding.
#
#
# ## What's next
#
# `python benchmarks/beats.py` scores both trackers on the whole held-out set (twelve songs,
# swing, syncopation, a four-minute song among them); `mrd generate song.wav --out dance/`
# prints the tempo and beat lines of sections 2 and 5 for any music file, and an energy line
# (section 6's correlation; `--energy-weight 0.2` turns the energy term on). Try the exercise's
# function on `gm_music.GM_SONGS`, or raise `energy_weight` and watch the energy correlation and
# the BAS trade against each other.
#
# ## References
#
# - Huang, Zhang, Zhang, *MotionRAG-Diff: A Retrieval-Augmented Diffusion Framework for
#   Long-Term Music-to-Dance Generation*, 2025 (Sec. 3.2, Sec. 4).
# - Ellis, *Beat Tracking by Dynamic Programming*, Journal of New Music Research, 2007.
# - McFee et al., *librosa: Audio and Music Signal Analysis in Python*, SciPy 2015 (beat_track,
#   tempo).
# - Raffel et al., *mir_eval: A Transparent Implementation of Common MIR Metrics*, ISMIR 2014.
# - Davies, Degara, Plumbley, *Evaluation Methods for Musical Audio Beat Tracking Algorithms*,
#   Tech. Rep. C4DM-TR-09-06, 2009 (the 70 ms F-measure).
# - Fritsch, Carlson, *Monotone Piecewise Cubic Interpolation*, SIAM J. Numer. Anal., 1980
#   (PCHIP).
# - Siyao et al., *Bailando*, CVPR 2022 (BAS); Tseng, Castellon, Liu, *EDGE*, CVPR 2023 (PFC,
#   beat features).
# - Raffel, Ellis, *Intuitive Analysis, Creation and Manipulation of MIDI Data with
#   pretty_midi*, ISMIR 2014; FluidSynth, https://www.fluidsynth.org.
