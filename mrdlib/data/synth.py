"""The synthetic dance world: music and dance generated from shared latent factors.

Real AIST++/FineDance cannot be downloaded here, yet every lesson needs data that *means*
something: contrastive learning needs music and dance that truly correspond, BAS needs kinematic
beats on musical beats, the motion graph needs transitions that can be smooth. So both modalities
are generated from the same latents:

- **style** (an AIST++ genre code): drum patterns, swing, timbres, bass and chords in the music
  (``synth_music``); a vocabulary of moves and a manner (snap, posture) in the dance
  (``synth_dance``);
- **tempo** (80-140 BPM) and **beat phase**: the music's grid *is* the dance's key grid;
- **energy** per bar: louder, busier bars and bigger moves;
- **sections**: phrases of 2 or 4 bars; the music changes part (verse / chorus / break) and the
  dancer changes move at the same bar lines, with the section type biasing the move.

A **dancer** (timing lag and jitter, amplitude, posture, preferences) varies the dance of one song.
``make_song`` returns one song with its dance and the ground-truth latents; ``make_dataset`` many,
split by song; ``write_stubs`` writes ``data_stubs/`` in the AIST++ and FineDance formats.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import dataclass, field

import numpy as np

from ..errors import DataError
from ..motion import Motion
from . import synth_dance as sd
from . import synth_music as sm

#: Style codes (AIST++ genres): break, house, jazz ballet ("JS" in AIST++), locking.
STYLES = ("BR", "HO", "JS", "LO")
STYLE_NAMES = {"BR": "break", "HO": "house", "JS": "jazz ballet", "LO": "locking"}
SPLITS = ("train", "val", "test")
_PHRASE_BARS = (2, 4)
#: Section-type transition weights (rows: from verse/chorus/break).
_SECTION_NEXT = np.array([[0.25, 0.55, 0.2], [0.45, 0.25, 0.3], [0.45, 0.5, 0.05]])


@dataclass
class SynthSong:
    """One song and one dancer's dance to it. ``audio`` (N,) float32 mono at ``sr`` Hz,
    ``motion`` a ``Motion`` at its fps, ``latents`` the ground truth (see ``make_song``)."""

    name: str
    audio: np.ndarray = field(repr=False)
    sr: int
    motion: Motion = field(repr=False)
    latents: dict = field(repr=False)

    @property
    def style(self) -> str:
        return self.latents["style"]

    @property
    def tempo_bpm(self) -> float:
        return self.latents["tempo_bpm"]

    @property
    def beat_times(self) -> np.ndarray:
        return self.latents["beat_times"]


def _check_args(style, seconds, sr, fps):
    if style not in STYLES:
        raise DataError(f"style: expected one of {STYLES}, found {style!r}")
    if not (np.isfinite(seconds) and seconds > 0):
        raise DataError(f"seconds: expected a positive song length, found {seconds!r}")
    if not (isinstance(sr, (int, np.integer)) and 4000 <= sr <= 96000):
        raise DataError(f"sr: expected an integer sample rate in [4000, 96000] Hz, found {sr!r}")
    if not (np.isfinite(fps) and fps > 0):
        raise DataError(f"fps: expected a positive frame rate, found {fps!r}")


def make_score(style: str, seconds: float, seed: int, tempo_bpm: float | None = None) -> sm.Score:
    """The song's shared latents: tempo, beat phase, bars, phrases and section types, bar energy,
    key. Deterministic for ``seed``."""
    music = sm.MUSIC_STYLES[style]
    rng = np.random.default_rng([int(seed), 1, STYLES.index(style)])
    lo, hi = music.tempo_range
    tempo = float(np.round(rng.uniform(lo, hi), 2)) if tempo_bpm is None else float(tempo_bpm)
    if not 40 <= tempo <= 220:
        raise DataError(f"tempo_bpm: expected 40-220 BPM, found {tempo_bpm!r}")
    p = 60.0 / tempo
    first_beat = rng.uniform(0.0, p)                   # beat phase: first beat inside [0, p)
    pickup = int(rng.integers(0, 4))                   # beats of the first bar before t = 0
    bar0 = first_beat - pickup * p
    n_bars = int(np.ceil((seconds - bar0) / (4 * p))) + 1
    phrase_len, section, energy = [], [], []
    s = 0
    while sum(phrase_len) < n_bars:
        n = int(rng.choice(_PHRASE_BARS, p=(0.4, 0.6)))
        base = music.parts[s].energy + rng.normal(0.0, 0.06)
        phrase_len.append(n)
        section += [s] * n
        energy += list(base + 0.04 * np.arange(n) + rng.normal(0.0, 0.03, n))
        s = int(rng.choice(3, p=_SECTION_NEXT[s]))
    phrase_index = np.repeat(np.arange(len(phrase_len)), phrase_len)[:n_bars]
    bar_in_phrase = np.concatenate([np.arange(n) for n in phrase_len])[:n_bars]
    return sm.Score(bar_start=bar0 + 4 * p * np.arange(n_bars), beat_period=p,
                    section_type=np.asarray(section[:n_bars]), phrase_index=phrase_index,
                    bar_in_phrase=bar_in_phrase,
                    energy=np.clip(np.asarray(energy[:n_bars]), 0.15, 1.0),
                    key_midi=int(36 + rng.integers(0, 12)), seconds=float(seconds))


def _as_dancer(dancer, seed) -> sd.Dancer:
    if dancer is None:
        return sd.Dancer.sample(int(np.random.default_rng([int(seed), 3]).integers(1, 100)))
    if isinstance(dancer, sd.Dancer):
        return dancer
    if isinstance(dancer, (int, np.integer)) and dancer >= 0:
        return sd.Dancer.sample(int(dancer))
    raise DataError(f"dancer: expected None, a non-negative dancer id or a Dancer, "
                    f"found {dancer!r}")


def make_song(style: str, seconds: float, seed: int, *, tempo_bpm: float | None = None,
              sr: int = 22050, fps: float = 30, dancer=None) -> SynthSong:
    """A synthetic song of ``style`` and a dance to it.

    ``seed`` fixes the music (and the choreography with ``dancer``); ``dancer`` is None (a dancer
    drawn from the seed), a dancer id (the same habits in every song) or a ``synth_dance.Dancer``.
    Returns a ``SynthSong``: audio (round(seconds * sr),) float32; motion of round(seconds * fps)
    frames; latents: ``style``, ``tempo_bpm``, ``beat_period`` (s), ``beat_times`` (B,) s in
    [0, seconds), ``downbeat_times`` (s), ``bar_start`` (s, bar 0 may start before 0),
    ``bar_energy`` (n_bars,) in [0, 1], ``section_type`` (n_bars,) 0 verse / 1 chorus / 2 break,
    ``sections`` (bar indices where phrases start), ``moves`` (n_bars,) labels ("~" = mirrored),
    ``key_times`` (s, the dance's keys after the dancer's lag and jitter), ``contacts`` (T, 2)
    planted [left, right] feet, ``dancer`` (a summary dict), ``key_midi``, ``seed``.
    """
    return _make_song(style, seconds, seed, tempo_bpm, sr, fps, dancer)


def _make_song(style, seconds, seed, tempo_bpm, sr, fps, dancer, audio=None) -> SynthSong:
    """``make_song``; ``audio`` (already rendered for this style, seed and sr) skips the music."""
    _check_args(style, seconds, sr, fps)
    score = make_score(style, seconds, seed, tempo_bpm)
    dancer = _as_dancer(dancer, seed)
    if audio is None:
        audio = sm.render_music(sm.MUSIC_STYLES[style], score, sr, seed)
    dstyle = sd.DANCE_STYLES[style]
    rng = np.random.default_rng([int(seed), 2, dancer.id])
    choreo = sd.choreograph(dstyle, dancer, score.section_type, score.phrase_index, rng)
    # one extra bar so the keys cover the last frame
    bar_start = np.append(score.bar_start, score.bar_start[-1] + 4 * score.beat_period)
    choreo_ext = sd.Choreography(np.append(choreo.move_index, choreo.move_index[-1]),
                                 np.append(choreo.mirrored, not choreo.mirrored[-1]))
    energy = np.append(score.energy, score.energy[-1])
    track = sd.build_keys(dstyle, dancer, choreo_ext, bar_start, score.beat_period, energy, rng)
    n_frames = int(round(seconds * fps))
    name = f"{style}_s{seed}_d{dancer.id:02d}"
    motion, contacts = sd.render_dance(track, n_frames, fps, meta={"name": name, "style": style})
    p = score.beat_period
    all_beats = (score.bar_start[:, None] + p * np.arange(4)[None]).ravel()
    inside = (all_beats >= 0) & (all_beats < seconds)
    down = score.bar_start[(score.bar_start >= 0) & (score.bar_start < seconds)]
    phrase_starts = np.flatnonzero(np.diff(score.phrase_index, prepend=-1) != 0)
    latents = {
        "style": style, "tempo_bpm": 60.0 / p, "beat_period": p, "beat_times": all_beats[inside],
        "downbeat_times": down, "bar_start": score.bar_start, "bar_energy": score.energy,
        "section_type": score.section_type, "sections": phrase_starts,
        "moves": choreo.labels(dstyle), "key_times": track.support_tau, "contacts": contacts,
        "dancer": dancer.summary(), "key_midi": score.key_midi, "seed": int(seed),
        "seconds": float(seconds), "fps": float(fps), "sr": int(sr),
    }
    return SynthSong(name, audio, int(sr), motion, latents)


# ---- datasets ------------------------------------------------------------------------------------
@dataclass
class SynthDataset:
    """Songs with dances, split by song (every dancer of one song is in the same split).
    ``items`` list of ``SynthSong``; each item's ``latents`` also holds ``song`` (song index) and
    ``split``."""

    items: list
    seed: int = 0

    def __len__(self) -> int:
        return len(self.items)

    def __iter__(self):
        return iter(self.items)

    def __getitem__(self, i) -> SynthSong:
        return self.items[i]

    def split(self, name: str) -> "SynthDataset":
        """The items of split ``name`` ("train", "val" or "test")."""
        if name not in SPLITS:
            raise DataError(f"split: expected one of {SPLITS}, found {name!r}")
        return SynthDataset([it for it in self.items if it.latents["split"] == name], self.seed)

    @property
    def styles(self) -> list:
        return [it.style for it in self.items]


def split_of_song(rank_in_style: int, n_in_style: int) -> str:
    """Split of the ``rank``-th song of a style with ``n`` songs: the last n // 6 songs (at least
    one each once a style has 3 songs) go to test, the n // 6 before them to val, the rest train."""
    n_hold = max(1, n_in_style // 6) if n_in_style >= 3 else 0
    if rank_in_style >= n_in_style - n_hold:
        return "test"
    if rank_in_style >= n_in_style - 2 * n_hold:
        return "val"
    return "train"


def make_dataset(n_songs: int, seconds: float, seed: int, *, fps: float = 30,
                 dancers_per_song: int = 2, sr: int = 22050, n_dancers: int = 10,
                 progress: bool | None = False) -> SynthDataset:
    """``n_songs`` songs (styles in turn) of ``seconds`` each, each danced by ``dancers_per_song``
    dancers drawn from a pool of ``n_dancers`` (so dancers recur across songs, as in AIST++).
    Items are named like AIST++ sequences (``gBR_sBM_cAll_d03_mBR0_ch01``); the audio array of one
    song is shared by its dancers. Deterministic for ``seed``. ``progress``: a bar over the songs
    (``mrdlib.progress``; off by default)."""
    from ..progress import track
    if not (isinstance(n_songs, (int, np.integer)) and n_songs >= 1):
        raise DataError(f"n_songs: expected a positive integer, found {n_songs!r}")
    if not (isinstance(dancers_per_song, (int, np.integer)) and 1 <= dancers_per_song <= n_dancers):
        raise DataError(f"dancers_per_song: expected an integer in [1, n_dancers={n_dancers}], "
                        f"found {dancers_per_song!r}")
    rng = np.random.default_rng([int(seed), 4])
    counts = {s: sum(1 for i in range(n_songs) if STYLES[i % len(STYLES)] == s) for s in STYLES}
    items = []
    for i in track(range(n_songs), progress, desc="synthetic world (songs)"):
        style = STYLES[i % len(STYLES)]
        rank = i // len(STYLES)
        song_seed = int(np.random.default_rng([int(seed), 5, i]).integers(0, 2**31 - 1))
        dancers = rng.choice(np.arange(1, n_dancers + 1), size=dancers_per_song, replace=False)
        split = split_of_song(rank, counts[style])
        audio = None
        for k, d in enumerate(sorted(int(x) for x in dancers)):
            song = _make_song(style, seconds, song_seed, None, sr, fps, d, audio=audio)
            audio = song.audio                          # rendered once, shared by the dancers
            song.name = f"g{style}_sBM_cAll_d{d:02d}_m{style}{rank}_ch{k + 1:02d}"
            song.motion.meta["name"] = song.name
            song.latents.update(song=i, split=split, music=f"m{style}{rank}")
            items.append(song)
    return SynthDataset(items, int(seed))


# ---- stubs ---------------------------------------------------------------------------------------
STUB_SR = 16000
STUB_SECONDS = 8.0
_STUB_SEED = 2024
CHECKSUMS = "SHA256SUMS"
_NOTE = "ground truth of the synthetic world (mrdlib.data.synth)"


def latents_json(latents: dict) -> dict:
    """JSON-friendly copy of latents (arrays -> lists rounded to microseconds; contacts dropped)."""
    out = {}
    for k, v in latents.items():
        if k == "contacts":
            continue
        if isinstance(v, np.ndarray):
            v = np.round(v, 6).tolist() if v.dtype.kind == "f" else v.tolist()
        elif isinstance(v, (float, np.floating)):
            v = round(float(v), 6)
        elif isinstance(v, np.integer):
            v = int(v)
        out[k] = v
    return out


def write_wav(path, audio: np.ndarray, sr: int) -> None:
    """16-bit PCM mono wav (atomic; deterministic bytes)."""
    import wave

    from ..io_utils import atomic_path
    pcm = np.round(np.clip(audio, -1.0, 1.0) * 32767).astype("<i2")
    with atomic_path(path, suffix=".wav") as tmp:
        with wave.open(tmp, "wb") as w:
            w.setnchannels(1)
            w.setsampwidth(2)
            w.setframerate(int(sr))
            w.writeframes(pcm.tobytes())


def _write_json(path, obj) -> None:
    from ..io_utils import atomic_write_text
    atomic_write_text(path, json.dumps(obj, indent=1, sort_keys=True) + "\n")


#: The AIST++ stub: 3 songs per style (song 0 train, 1 val, 2 test); train songs are danced by
#: two dancers, held-out songs by one; one basic (sBM) and one advanced (sFM) situation name.
_AIST_SONGS = 3
_AIST_DANCERS = {0: (1, 2), 1: (3,), 2: (4,)}
_FINEDANCE_TRACKS = (("001", "HO", 5), ("002", "JS", 6), ("012", "LO", 7))


def write_stubs(root) -> list:
    """(Re)generate ``root/aistpp`` and ``root/finedance`` and ``root/SHA256SUMS``; bit-identical
    on every run. Returns the written paths relative to ``root``. ``root/aistpp_real`` (real
    AIST++ files) is left alone."""
    from ..io_utils import atomic_write_text
    from . import aistpp, finedance
    root = os.fspath(root)
    written = []
    splits = {s: [] for s in SPLITS}
    lat_seq, lat_music = {}, {}
    for si, style in enumerate(STYLES):
        for k in range(_AIST_SONGS):
            seed = _STUB_SEED + 10 * si + k
            split = SPLITS[k]
            music = f"m{style}{k}"
            for ch, d in enumerate(_AIST_DANCERS[k]):
                song = make_song(style, STUB_SECONDS, seed, sr=STUB_SR, fps=aistpp.FPS, dancer=d)
                situation = "BM" if ch == 0 else "FM"
                name = f"g{style}_s{situation}_cAll_d{d:02d}_{music}_ch{k * 2 + ch + 1:02d}"
                rel = f"aistpp/motions/{name}.pkl"
                aistpp.save_motion(os.path.join(root, rel), song.motion)
                written.append(rel)
                splits[split].append(name)
                lat_seq[name] = latents_json({k2: v for k2, v in song.latents.items()
                                              if k2 not in ("sr",)})
            rel = f"aistpp/wav/{music}.wav"
            write_wav(os.path.join(root, rel), song.audio, STUB_SR)
            written.append(rel)
            lat_music[music] = {k2: lat_seq[name][k2] for k2 in
                                ("style", "tempo_bpm", "beat_period", "beat_times",
                                 "downbeat_times", "bar_start", "bar_energy", "section_type",
                                 "sections", "key_midi", "seed", "seconds")}
    for split in SPLITS:
        rel = f"aistpp/splits/crossmodal_{split}.txt"
        atomic_write_text(os.path.join(root, rel), "\n".join(sorted(splits[split])) + "\n")
        written.append(rel)
    rel = "aistpp/ignore_list.txt"
    atomic_write_text(os.path.join(root, rel), "")
    written.append(rel)
    rel = "aistpp/synth_latents.json"
    _write_json(os.path.join(root, rel), {"music": lat_music, "sequences": lat_seq, "note": _NOTE})
    written.append(rel)
    lat_fd = {}
    for track, style, d in _FINEDANCE_TRACKS:
        song = make_song(style, STUB_SECONDS, _STUB_SEED + 100 + int(track), sr=STUB_SR,
                         fps=finedance.FPS, dancer=d)
        rel = f"finedance/motion/{track}.npy"
        finedance.save_motion(os.path.join(root, rel), song.motion)
        written.append(rel)
        rel = f"finedance/music_wav/{track}.wav"
        write_wav(os.path.join(root, rel), song.audio, STUB_SR)
        written.append(rel)
        lat_fd[track] = latents_json({k2: v for k2, v in song.latents.items() if k2 != "sr"})
    rel = "finedance/synth_latents.json"
    _write_json(os.path.join(root, rel), {"tracks": lat_fd, "note": _NOTE})
    written.append(rel)
    _remove_stale(root, written)
    write_checksums(root, written)
    return sorted(written)


_GENERATED_DIRS = ("aistpp/motions", "aistpp/wav", "finedance/motion", "finedance/music_wav")


def _remove_stale(root, written) -> None:
    """Delete files of the generated folders that this run did not write (renamed stubs)."""
    keep = set(written)
    for d in _GENERATED_DIRS:
        folder = os.path.join(root, d)
        for f in sorted(os.listdir(folder)):
            rel = f"{d}/{f}"
            if rel not in keep and f.endswith((".pkl", ".wav", ".npy")):
                os.remove(os.path.join(folder, f))


def sha256_of(path) -> str:
    from ..io_utils import sha256_file
    return sha256_file(path)


def write_checksums(root, rel_paths) -> None:
    """``root/SHA256SUMS`` in ``sha256sum`` format (``<hex>  <path>``), sorted by path."""
    from ..io_utils import atomic_write_text
    lines = [f"{sha256_of(os.path.join(root, p))}  {p}" for p in sorted(rel_paths)]
    atomic_write_text(os.path.join(root, CHECKSUMS), "\n".join(lines) + "\n")


def read_checksums(root) -> dict:
    """{relative path: sha256 hex} of ``root/SHA256SUMS``."""
    path = os.path.join(os.fspath(root), CHECKSUMS)
    if not os.path.isfile(path):
        raise DataError(f"{path}: checksum file not found (run python -m mrdlib.data.synth "
                        f"--write-stubs {root})")
    out = {}
    for ln in open(path).read().splitlines():
        digest, rel = ln.split("  ", 1)
        out[rel] = digest
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m mrdlib.data.synth",
                                description="The synthetic dance world: regenerate data_stubs/.")
    p.add_argument("--write-stubs", metavar="ROOT",
                   help="write the AIST++/FineDance stubs under ROOT")
    args = p.parse_args(argv)
    if not args.write_stubs:
        p.print_help()
        return 2
    paths = write_stubs(args.write_stubs)
    total = sum(os.path.getsize(os.path.join(args.write_stubs, x)) for x in paths)
    print(f"wrote {len(paths)} files ({total / 1e6:.2f} MB) and {CHECKSUMS} "
          f"under {args.write_stubs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
