"""Benchmark of the synthetic dance world (mrdlib.data.synth): does it mean something?

    python benchmarks/synth_world.py [--quick]

Writes ``benchmarks/results/synth_world.json``:

- ``tempo_recovery_rate``: fraction of the stub songs (data_stubs/aistpp/wav, finedance/music_wav)
  whose tempo from ``mrdlib.audio.beat_track`` (librosa, 30 fps envelope, least-squares beat
  period) is within 2 BPM of the true tempo; ``tempo_recovery_rate_synth`` the same on freshly
  generated 12 s songs; ``tempo_octave_error_rate`` those off by a factor 2 or 1/2;
- ``gt_bas``: mean Beat Align Score (``mrdlib.metrics.beat_align_score``, Bailando's direction) of
  the stub ground-truth dances (60 fps) against librosa's beats of their music;
  ``gt_bas_true_beats`` against the generator's beat grid;
- ``dance_tempo_match_rate``: fraction of dances whose tempo estimated from the motion alone
  (librosa's tempogram of a pulse train at the kinematic beats, see ``dance_tempo``) is the
  music's tempo within 4 %, counting double or half (the dance also stops on off-beats, and
  half-time moves only every other beat). By construction the dance's key grid *is* the music's
  beat grid; this measures how much of it the motion alone reveals;
- ``style_acc_music`` / ``style_acc_motion``: nearest-centroid style classifier on pooled
  features (mean and std over time of the 35-D music features / of the 151-D motion vector,
  standardised on train), trained on the train songs of ``make_dataset`` and scored on its val +
  test songs (held out by song);
- ``speed_ratio_vs_aistpp``: mean joint speed (m/s, 60 fps) of synthetic dances over that of the
  4 real AIST++ sequences (``REAL``, a reference copy beside the repository), with both means,
  their spread across sequences and the foot contact ratios (EDGE's 0.3 m/s threshold, 30 fps);
- ``seconds_10min``: wall time to generate a 10-minute song and its 30 fps dance.
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import sys
import time
import warnings

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")   # before torch loads OpenMP (_machine.py)
sys.path.insert(0, ROOT)
sys.path.insert(0, HERE)

from _machine import write_result  # noqa: E402

from mrdlib import audio  # noqa: E402
from mrdlib.data import aistpp, finedance, synth  # noqa: E402
from mrdlib.metrics import beat_align_score  # noqa: E402
from mrdlib.motion import Motion  # noqa: E402

STUBS = os.path.join(ROOT, "data_stubs")
REAL = os.path.join(os.path.dirname(ROOT), "shared", "data", "aistpp_real", "motions")


def read_wav(path):
    import wave
    with wave.open(path, "rb") as w:
        pcm = np.frombuffer(w.readframes(w.getnframes()), "<i2")
        return pcm.astype(np.float32) / 32768.0, w.getframerate()


def stub_songs():
    """[(wav path, true tempo, [(motion, true beats)])] of the AIST++ and FineDance stubs."""
    lat = json.load(open(os.path.join(STUBS, "aistpp", "synth_latents.json")))
    out = []
    for music, m in sorted(lat["music"].items()):
        seqs = [n for n in sorted(lat["sequences"]) if aistpp.music_id(n) == music]
        motions = [aistpp.load_motion(os.path.join(STUBS, "aistpp", "motions", n + ".pkl"))
                   for n in seqs]
        out.append((os.path.join(STUBS, "aistpp", "wav", music + ".wav"), m["tempo_bpm"],
                    [(mo, np.asarray(m["beat_times"])) for mo in motions]))
    fd = json.load(open(os.path.join(STUBS, "finedance", "synth_latents.json")))["tracks"]
    for track, t in sorted(fd.items()):
        mo = finedance.load_motion(os.path.join(STUBS, "finedance", "motion", track + ".npy"))
        out.append((finedance.music_path(track, os.path.join(STUBS, "finedance")), t["tempo_bpm"],
                    [(mo, np.asarray(t["beat_times"]))]))
    return out


def tempo_ok(est, true, tol_bpm=2.0):
    return abs(est - true) <= tol_bpm


def octave_error(est, true):
    return any(abs(est - f * true) <= 0.04 * f * true for f in (0.5, 2.0))


def dance_tempo(motion: Motion) -> float:
    """Tempo of a dance from its motion alone: librosa's tempogram estimate on a "kinematic onset"
    envelope, one pulse per kinematic beat (local minimum of the smoothed mean joint speed)
    weighted by how deep the body slows down there (its prominence), at the motion's frame rate."""
    import librosa
    from scipy.ndimage import gaussian_filter1d
    from scipy.signal import argrelextrema, peak_prominences
    j = motion.joints()
    speed = gaussian_filter1d(np.linalg.norm(np.diff(j, axis=0), axis=-1).mean(1), motion.fps / 12)
    env = np.zeros_like(speed)
    beats = argrelextrema(speed, np.less)[0]
    if len(beats):
        env[beats] = peak_prominences(-speed, beats)[0]
    env = gaussian_filter1d(env, 1.0)
    return float(np.atleast_1d(librosa.feature.tempo(onset_envelope=env, sr=motion.fps,
                                                     hop_length=1))[0])


def dance_tempo_match(est, true):
    return any(abs(est - f * true) <= 0.04 * f * true for f in (0.5, 1.0, 2.0))


def pooled(x):
    return np.concatenate([x.mean(0), x.std(0)])


def nearest_centroid_accuracy(train_x, train_y, test_x, test_y) -> float:
    mu, sd = train_x.mean(0), train_x.std(0) + 1e-6
    tr, te = (train_x - mu) / sd, (test_x - mu) / sd
    labels = sorted(set(train_y))
    cent = np.stack([tr[np.asarray(train_y) == c].mean(0) for c in labels])
    pred = [labels[i] for i in np.argmin(((te[:, None] - cent[None]) ** 2).sum(-1), axis=1)]
    return float(np.mean(np.asarray(pred) == np.asarray(test_y)))


def mean_speed(m: Motion) -> float:
    return float(np.linalg.norm(np.diff(m.joints(), axis=0), axis=-1).mean() * m.fps)


def contact_ratio(m: Motion) -> float:
    return float((m if m.fps == 30 else m.resample(30)).foot_contacts().mean())


def real_motions():
    import pickle
    out = []
    for f in sorted(glob.glob(os.path.join(REAL, "*.pkl"))):
        with open(f, "rb") as fh:
            d = pickle.load(fh)
        out.append(Motion(d["smpl_poses"].reshape(-1, 24, 3), d["smpl_trans"] / d["smpl_scaling"],
                          60))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="fewer songs (a smoke run)")
    args = p.parse_args(argv)
    warnings.filterwarnings("ignore")
    n_fresh, n_dataset = (8, 16) if args.quick else (40, 64)
    audio.warmup()
    fig = {}

    # tempo and BAS on the stubs
    stubs = stub_songs()
    ok, octave, bas_lib, bas_true = [], [], [], []
    dance_ok = []
    for wav, tempo, motions in stubs:
        y, sr = read_wav(wav)
        beats, est = audio.beat_track(y, sr)
        ok.append(tempo_ok(est, tempo))
        octave.append(octave_error(est, tempo))
        for mo, true_beats in motions:
            j = mo.joints()
            bas_lib.append(beat_align_score(j, beats, mo.fps))
            bas_true.append(beat_align_score(j, true_beats, mo.fps))
            dance_ok.append(dance_tempo_match(dance_tempo(mo), tempo))
    fig["n_stub_songs"] = len(stubs)
    fig["n_stub_dances"] = len(bas_lib)
    fig["tempo_recovery_rate"] = float(np.mean(ok))
    fig["tempo_octave_error_rate"] = float(np.mean(octave))
    fig["gt_bas"] = float(np.mean(bas_lib))
    fig["gt_bas_true_beats"] = float(np.mean(bas_true))

    # tempo on freshly generated songs (more of them)
    ok, octave = [], []
    for i in range(n_fresh):
        s = synth.make_song(synth.STYLES[i % len(synth.STYLES)], 12.0, 1000 + i)
        _, est = audio.beat_track(s.audio, s.sr)
        ok.append(tempo_ok(est, s.tempo_bpm))
        octave.append(octave_error(est, s.tempo_bpm))
        dance_ok.append(dance_tempo_match(dance_tempo(s.motion), s.tempo_bpm))
    fig["n_fresh_songs"] = n_fresh
    fig["tempo_recovery_rate_synth"] = float(np.mean(ok))
    fig["tempo_octave_error_rate_synth"] = float(np.mean(octave))
    fig["dance_tempo_match_rate"] = float(np.mean(dance_ok))

    # style from each modality alone, held out by song
    ds = synth.make_dataset(n_dataset, 12.0, 7, dancers_per_song=2)
    music_feat = {}
    for it in ds:
        k = it.latents["song"]
        if k not in music_feat:
            music_feat[k] = pooled(audio.music_features(it.audio, it.sr))
    def split_xy(names, modality):
        xs, ys, seen = [], [], set()
        for it in ds:
            if it.latents["split"] not in names:
                continue
            if modality == "music":
                if it.latents["song"] in seen:
                    continue
                seen.add(it.latents["song"])
                xs.append(music_feat[it.latents["song"]])
            else:
                xs.append(pooled(it.motion.to_vector()))
            ys.append(it.style)
        return np.stack(xs), ys
    for modality in ("music", "motion"):
        trx, try_ = split_xy({"train"}, modality)
        tex, tey = split_xy({"val", "test"}, modality)
        fig[f"style_acc_{modality}"] = nearest_centroid_accuracy(trx, try_, tex, tey)
        fig[f"style_n_test_{modality}"] = len(tey)

    # realism against real AIST++
    real = real_motions()
    syn = [synth.make_song(synth.STYLES[i % len(synth.STYLES)], 12.0, 2000 + i, fps=60,
                           sr=8000).motion
           for i in range(16 if not args.quick else 4)]
    rs, ss = [mean_speed(m) for m in real], [mean_speed(m) for m in syn]
    fig["speed_real_mps"] = float(np.mean(rs))
    fig["speed_real_spread_mps"] = float(np.std(rs))
    fig["speed_synth_mps"] = float(np.mean(ss))
    fig["speed_synth_spread_mps"] = float(np.std(ss))
    fig["speed_ratio_vs_aistpp"] = float(np.mean(ss) / np.mean(rs))
    fig["contact_ratio_real"] = float(np.mean([contact_ratio(m) for m in real]))
    fig["contact_ratio_synth"] = float(np.mean([contact_ratio(m) for m in syn]))

    # any length
    t0 = time.perf_counter()
    long = synth.make_song("HO", 600.0, 1)
    fig["seconds_10min"] = time.perf_counter() - t0
    fig["frames_10min"] = len(long.motion)

    fig = {k: (round(v, 4) if isinstance(v, float) else v) for k, v in fig.items()}
    path = write_result("synth_world", fig)
    for k, v in fig.items():
        print(f"{k:32s} {v}")
    print("wrote", os.path.relpath(path, ROOT))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
