"""Music of the synthetic dance world: drum patterns, bass lines and chords synthesised with numpy.

Each style (AIST++ genre code) has its own tempo range, 16-step drum patterns, swing, drum timbres,
bass line, chord progression and chord instrument. A song is rendered from a *score*: the beat grid
(tempo, first-beat offset), one section type per bar (sections change at phrase boundaries) and
one energy per bar, the latents the dance shares (``mrdlib.data.synth``).

Every instrument is a *monophonic voice*: a list of note onsets (samples), durations, frequencies
and amplitudes, rendered sample-wise with ``searchsorted`` (which note sounds at sample n) and a
one-cycle wavetable (or a one-shot drum sample), in chunks so that a 10-minute song stays cheap in
time and memory. Nothing is downloaded; no sound fonts.

Glossary: ``sr`` sample rate (Hz), ``N`` samples, ``p`` beat period (s), 16 steps per 4/4 bar.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

STEPS_PER_BAR = 16
BEATS_PER_BAR = 4
_TABLE_LEN = 2048
_CHUNK = 1 << 18

#: Chord qualities as semitone intervals above the chord root.
CHORDS = {"maj": (0, 4, 7), "min": (0, 3, 7), "maj7": (0, 4, 7, 11), "min7": (0, 3, 7, 10),
          "dom7": (0, 4, 7, 10), "min9": (0, 3, 10, 14)}


@dataclass(frozen=True)
class Part:
    """One section variant of a style: drum patterns (16 chars each: ``x`` accent, ``o`` normal,
    ``-`` ghost, ``.`` rest), the bass pattern (16 entries: semitones above the chord root or None),
    the chord hit steps, and a chord progression (bars of (root offset, quality))."""

    drums: dict
    bass: tuple
    chord_steps: tuple
    progression: tuple
    energy: float          # typical bar energy of this section in [0, 1]


@dataclass(frozen=True)
class MusicStyle:
    """How a style sounds. Times in seconds, frequencies in Hz, amplitudes relative."""

    code: str
    tempo_range: tuple                  # BPM
    parts: tuple                        # Part per section type (0 = verse, 1 = chorus, 2 = break)
    swing8: float = 0.0                 # delay of 8th off-beats, fraction of a beat
    swing16: float = 0.0                # delay of odd 16ths, fraction of a beat
    kick: tuple = (140.0, 50.0, 0.25)   # start Hz, end Hz, decay s
    snare_tone: float = 190.0
    snare_decay: float = 0.12
    hat_decay: float = 0.035
    hat_bright: float = 0.7             # 0 dark .. 1 bright
    bass_wave: tuple = (1.0, 0.3, 0.1)  # harmonic amplitudes of the bass wavetable
    bass_decay: float = 0.25
    chord_wave: tuple = (1.0, 0.5, 0.3)
    chord_decay: float = 0.4
    chord_len: float = 0.5              # note length in beats
    chord_octave: int = 12              # semitones above the bass root
    gains: dict = field(default_factory=lambda: {"kick": 0.9, "snare": 0.6, "hat": 0.25,
                                                 "open": 0.25, "ride": 0.3, "clap": 0.5,
                                                 "bass": 0.45, "chord": 0.18})


def _p(s: str) -> np.ndarray:
    """Drum pattern string -> (16,) velocities."""
    vel = {"x": 1.0, "o": 0.7, "-": 0.3, ".": 0.0}
    assert len(s) == STEPS_PER_BAR, s
    return np.array([vel[c] for c in s])


def _b(*notes) -> tuple:
    """Bass pattern: 16 entries, semitones or None."""
    assert len(notes) == STEPS_PER_BAR
    return tuple(notes)


_ = None
MUSIC_STYLES = {
    # Break: a syncopated breakbeat, slightly swung 16ths, square bass, bright minor-7 stabs.
    "BR": MusicStyle(
        "BR", (88, 118),
        parts=(
            Part({"kick": _p("x.....x.x......."), "snare": _p("....x..-.-..x..-"),
                  "hat": _p("x.o.x.o.x.o.x.o.")},
                 _b(0, _, _, 12, _, _, 10, _, 0, _, 0, _, _, 7, _, _), (6, 14),
                 ((0, "min7"), (0, "min7"), (5, "min7"), (3, "maj")), 0.6),
            Part({"kick": _p("x.....x.x.x....."), "snare": _p("....x..-.-..x.-x"),
                  "hat": _p("xoxoxoxoxoxoxoxo"), "open": _p("..............x.")},
                 _b(0, _, 12, _, _, _, 10, _, 0, _, 0, 3, _, 7, _, 5), (2, 6, 10, 14),
                 ((0, "min7"), (5, "min7"), (3, "maj"), (7, "min7")), 0.9),
            Part({"snare": _p("....x.......x..."), "hat": _p("x...x...x...x...")},
                 _b(0, _, _, _, _, _, _, _, 7, _, _, _, _, _, _, _), (0,),
                 ((0, "min7"), (3, "maj")), 0.35),
        ),
        swing16=0.06, kick=(120.0, 45.0, 0.3), snare_tone=210.0, snare_decay=0.15,
        hat_decay=0.03, hat_bright=0.8, bass_wave=(1.0, 0.0, 0.33, 0.0, 0.2), bass_decay=0.2,
        chord_wave=(1.0, 0.5, 0.33, 0.25, 0.2, 0.16), chord_decay=0.15, chord_len=0.25),
    # House: four-on-the-floor, claps on 2 and 4, open hats on the off-beats, off-beat sine bass,
    # electric-piano chords.
    "HO": MusicStyle(
        "HO", (118, 136),
        parts=(
            Part({"kick": _p("x...x...x...x..."), "clap": _p("....x.......x..."),
                  "hat": _p("o...o...o...o..."), "open": _p("..x...x...x...x.")},
                 _b(_, _, 0, _, _, _, 0, _, _, _, 0, _, _, _, 0, _), (2, 10),
                 ((0, "min7"), (0, "min7"), (8, "maj7"), (10, "dom7")), 0.7),
            Part({"kick": _p("x...x...x...x..."), "clap": _p("....x.......x..."),
                  "hat": _p("-o-o-o-o-o-o-o-o"), "open": _p("..x...x...x...x.")},
                 _b(_, _, 0, _, _, _, 0, 12, _, _, 0, _, _, _, 0, 12), (2, 6, 10, 14),
                 ((0, "min9"), (8, "maj7"), (10, "dom7"), (5, "min7")), 0.95),
            Part({"clap": _p("....x.......x..."), "hat": _p("..o...o...o...o.")},
                 _b(0, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _), (0, 8),
                 ((0, "min9"), (8, "maj7")), 0.4),
        ),
        kick=(160.0, 48.0, 0.22), snare_tone=0.0, hat_decay=0.04, hat_bright=1.0,
        bass_wave=(1.0, 0.15), bass_decay=0.18, chord_wave=(1.0, 0.0, 0.0, 0.25),
        chord_decay=0.5, chord_len=0.5, chord_octave=24,
        gains={"kick": 1.0, "snare": 0.5, "hat": 0.1, "open": 0.12, "ride": 0.3, "clap": 0.45,
               "bass": 0.35, "chord": 0.14}),
    # Jazz: triplet swing, ride cymbal "ding ding-a", brushes, walking triangle bass, soft pads.
    "JS": MusicStyle(
        "JS", (80, 112),
        parts=(
            Part({"kick": _p("-.......-......."), "snare": _p("....o.......o..."),
                  "ride": _p("x...x.o.x...x.o.")},
                 _b(0, _, _, _, 4, _, _, _, 7, _, _, _, 9, _, _, _), (0, 6),
                 ((2, "min7"), (7, "dom7"), (0, "maj7"), (0, "maj7")), 0.5),
            Part({"kick": _p("o.......o......."), "snare": _p("....x..-....x..-"),
                  "ride": _p("x...x.o.x...x.o.")},
                 _b(0, _, _, _, 4, _, _, _, 7, _, _, _, 11, _, _, _), (0, 6, 10),
                 ((0, "maj7"), (9, "min7"), (2, "min7"), (7, "dom7")), 0.8),
            Part({"ride": _p("x...x.o.x...x.o.")},
                 _b(0, _, _, _, _, _, _, _, 7, _, _, _, _, _, _, _), (0,),
                 ((2, "min7"), (7, "dom7")), 0.3),
        ),
        swing8=0.17, kick=(90.0, 55.0, 0.2), snare_tone=0.0, snare_decay=0.25, hat_bright=0.3,
        bass_wave=(1.0, 0.0, -0.11, 0.0, 0.04), bass_decay=0.5, chord_wave=(1.0, 0.2),
        chord_decay=1.2, chord_len=1.5, chord_octave=12,
        gains={"kick": 0.5, "snare": 0.35, "hat": 0.2, "open": 0.2, "ride": 0.35, "clap": 0.4,
               "bass": 0.6, "chord": 0.16}),
    # Locking (funk): busy 16th hats, hard snare, slap-octave bass, dominant-7 brass stabs on the
    # "and" of 4.
    "LO": MusicStyle(
        "LO", (100, 126),
        parts=(
            Part({"kick": _p("x.......x.x....."), "snare": _p("....x.......x..."),
                  "hat": _p("xoooxoooxoooxooo")},
                 _b(0, _, 12, _, 0, _, 12, _, 0, _, 12, _, 10, _, 12, _), (7, 15),
                 ((0, "dom7"), (0, "dom7"), (5, "dom7"), (0, "dom7")), 0.65),
            Part({"kick": _p("x.......x.x....."), "snare": _p("....x..-....x..x"),
                  "hat": _p("xoxoxoxoxoxoxoxo"), "open": _p("......x.......x.")},
                 _b(0, 12, 0, 12, 0, _, 12, _, 0, 12, 0, 12, 10, _, 12, 7), (7, 15),
                 ((0, "dom7"), (5, "dom7"), (7, "dom7"), (5, "dom7")), 0.9),
            Part({"kick": _p("x..............."), "snare": _p("....x.......x...")},
                 _b(0, _, _, _, _, _, _, _, _, _, _, _, _, _, _, _), (15,),
                 ((0, "dom7"), (5, "dom7")), 0.35),
        ),
        swing16=0.02, kick=(130.0, 52.0, 0.18), snare_tone=240.0, snare_decay=0.09,
        hat_decay=0.025, hat_bright=0.9, bass_wave=(1.0, 0.5, 0.33, 0.25), bass_decay=0.12,
        chord_wave=(1.0, 0.7, 0.5, 0.35, 0.25, 0.15, 0.1), chord_decay=0.2, chord_len=0.3,
        chord_octave=12),
}
N_SECTION_TYPES = 3


# ---- score --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Score:
    """What the music plays: the beat grid and, per bar, the section type and the energy.

    ``bar_start`` (n_bars,) s, time of each bar's first beat (bar 0 may start before t = 0);
    ``beat_period`` s; ``section_type`` (n_bars,) int; ``energy`` (n_bars,) in [0, 1];
    ``key_midi`` MIDI note of the bass tonic; ``seconds`` song length.
    """

    bar_start: np.ndarray
    beat_period: float
    section_type: np.ndarray
    phrase_index: np.ndarray      # (n_bars,) phrase number of each bar
    bar_in_phrase: np.ndarray     # (n_bars,) 0.. position of the bar inside its phrase
    energy: np.ndarray
    key_midi: int
    seconds: float


def _midi_hz(m) -> np.ndarray:
    return 440.0 * 2.0 ** ((np.asarray(m, dtype=np.float64) - 69.0) / 12.0)


def _step_time(style: MusicStyle, score: Score, bars: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Onset time (s) of 16th-note ``steps`` of ``bars``, with swing applied."""
    p = score.beat_period
    t = score.bar_start[bars] + steps * p / 4.0
    off8 = (steps % 4) == 2
    odd16 = (steps % 2) == 1
    return t + off8 * style.swing8 * p + odd16 * style.swing16 * p


# ---- voices -------------------------------------------------------------------------------------
@dataclass
class Voice:
    """Notes of one monophonic instrument: onset (s), duration (s), frequency (Hz; 0 for one-shot
    samples), amplitude."""

    onset: list = field(default_factory=list)
    dur: list = field(default_factory=list)
    freq: list = field(default_factory=list)
    amp: list = field(default_factory=list)

    def add(self, onset, dur, freq, amp):
        self.onset.append(np.atleast_1d(onset).astype(np.float64))
        n = len(self.onset[-1])
        self.dur.append(np.broadcast_to(np.asarray(dur, np.float64), (n,)))
        self.freq.append(np.broadcast_to(np.asarray(freq, np.float64), (n,)))
        self.amp.append(np.broadcast_to(np.asarray(amp, np.float64), (n,)))

    def arrays(self):
        if not self.onset:
            return (np.zeros(0),) * 4
        o, d, f, a = (np.concatenate(x) for x in (self.onset, self.dur, self.freq, self.amp))
        order = np.argsort(o, kind="stable")
        return o[order], d[order], f[order], a[order]


def wavetable(harmonics) -> np.ndarray:
    """One cycle (TABLE_LEN,) of sum_k h_k sin(k x), normalised to peak 1."""
    x = np.arange(_TABLE_LEN) * (2 * np.pi / _TABLE_LEN)
    w = sum(h * np.sin((k + 1) * x) for k, h in enumerate(harmonics))
    return w / np.abs(w).max()


def _render_voice(out, sr, onset, dur, freq, amp, *, table=None, sample=None, attack=0.004,
                  decay=0.3, release=0.01):
    """Add a monophonic voice to ``out`` (N,) in place. A note sounds from its onset until the next
    onset or its end (duration + release, or the one-shot's length), whichever is first.
    Pitched: wavetable at ``freq`` with an attack / exp-decay / release envelope. One-shot:
    ``sample`` read from the note's onset. Only sounding samples are computed (notes in groups of
    about ``_CHUNK`` samples), so the cost follows the notes, not the song length."""
    if len(onset) == 0:
        return
    n_total = len(out)
    start = np.round(onset * sr).astype(np.int64)
    keep = (start < n_total) & (start >= 0)
    start, dur, freq, amp = start[keep], dur[keep], freq[keep], amp[keep]
    if len(start) == 0:
        return
    end_next = np.append(start[1:], n_total)
    if sample is not None:
        own_end = start + len(sample)
    else:
        own_end = start + np.ceil((dur + release) * sr).astype(np.int64)
    length = np.maximum(np.minimum(np.minimum(end_next, own_end), n_total) - start, 0)
    if sample is None:
        tau = np.arange(int(length.max()) + 1) / sr
        env_table = (np.minimum(tau / attack, 1.0) * np.exp(-tau / decay)).astype(np.float32)
        table = table.astype(np.float32)
    group = np.cumsum(length) // _CHUNK
    for g in np.unique(group):
        notes = np.flatnonzero(group == g)
        L = length[notes]
        first = np.cumsum(L) - L
        which = np.repeat(notes, L)                             # note of each sounding sample
        tau_n = np.arange(L.sum()) - np.repeat(first, L)        # samples since its onset
        n = start[which] + tau_n
        if sample is not None:
            sig = sample[tau_n] * amp[which]
        else:
            # phase -> wavetable index, in table units; envelope = attack/decay table x the
            # release ramp (note end) x a 3 ms fade before the next onset (no clicks)
            idx = (freq[which] * (_TABLE_LEN / sr) * tau_n).astype(np.int64) % _TABLE_LEN
            ramp = np.minimum(own_end[which] - n, (end_next[which] - n) * (release / 0.003))
            env = env_table[tau_n] * np.minimum(ramp * (1.0 / (release * sr)), 1.0)
            sig = table[idx] * env * amp[which]
        out[n] += sig


def drum_samples(style: MusicStyle, sr: int, seed: int) -> dict:
    """One-shot drum samples (float64 arrays) of a style's kit. Deterministic for ``seed``."""
    rng = np.random.default_rng([seed, 7])
    def t_of(seconds):
        return np.arange(int(seconds * sr)) / sr

    def noise(n):
        return rng.standard_normal(n)

    f0, f1, kdec = style.kick
    t = t_of(kdec * 4)
    freq = f1 + (f0 - f1) * np.exp(-t / 0.03)
    kick = np.sin(2 * np.pi * np.cumsum(freq) / sr) * np.exp(-t / kdec)
    kick[: int(0.002 * sr)] += 0.5 * noise(int(0.002 * sr))
    t = t_of(style.snare_decay * 4)
    nz = noise(len(t))
    nz = nz - 0.6 * np.concatenate([[0.0], nz[:-1]])     # lighter low end
    snare = nz * np.exp(-t / style.snare_decay) * 0.7
    if style.snare_tone > 0:
        snare += np.sin(2 * np.pi * style.snare_tone * t) * np.exp(-t / 0.05)
    t = t_of(0.25)
    clap = np.zeros(len(t))
    for d in (0.0, 0.011, 0.023):                         # three fast bursts = a clap
        k = int(d * sr)
        clap[k:] += noise(len(t) - k) * np.exp(-np.arange(len(t) - k) / sr / 0.06)
    clap = np.diff(clap, prepend=0.0)

    def hat(decay):
        tt = t_of(decay * 5)
        z = noise(len(tt))
        z = style.hat_bright * np.diff(z, prepend=0.0) + (1 - style.hat_bright) * z * 0.5
        return z * np.exp(-tt / decay) * 0.6

    t = t_of(1.2)
    ride_partials = (1.0, 1.48, 2.21, 2.87, 3.63)
    ride = sum(np.sin(2 * np.pi * 420.0 * r * t + k) for k, r in enumerate(ride_partials))
    ride = ((ride / len(ride_partials) + 0.2 * np.diff(noise(len(t)), prepend=0.0))
            * np.exp(-t / 0.4))
    return {"kick": kick, "snare": snare, "clap": clap, "hat": hat(style.hat_decay),
            "open": hat(0.16), "ride": ride}


def render_music(style: MusicStyle, score: Score, sr: int, seed: int) -> np.ndarray:
    """Render a song: (N,) float32 in [-1, 1], N = round(seconds * sr).

    Energy per bar scales every part's loudness (drums +-, bass and chords more) and lets busier
    patterns in: the same latent drives the dance's amplitude.
    """
    n_bars = len(score.bar_start)
    p = score.beat_period
    rng = np.random.default_rng([seed, 8])
    voices = {k: Voice() for k in ("kick", "snare", "clap", "hat", "open", "ride", "bass",
                                   "chord0", "chord1", "chord2")}
    steps = np.arange(STEPS_PER_BAR)
    for b in range(n_bars):
        part = style.parts[score.section_type[b]]
        e = score.energy[b]
        loud = 0.45 + 0.55 * e
        bar_t = _step_time(style, score, np.full(STEPS_PER_BAR, b), steps)
        # human feel: tiny velocity variation, deterministic
        jitter = 1.0 + 0.08 * rng.standard_normal(STEPS_PER_BAR)
        for name, pattern in part.drums.items():
            vel = pattern * jitter * loud
            if name in ("hat", "open") and e < 0.45:
                vel = vel * (steps % 4 == 0)          # quiet bars: only the beat hats
            on = vel > 0
            voices[name].add(bar_t[on], 10.0, 0.0, vel[on] * style.gains[name])
        root_off, quality = part.progression[score.bar_in_phrase[b] % len(part.progression)]
        root = score.key_midi + root_off
        bass_on = np.array([x is not None for x in part.bass])
        semis = np.array([x if x is not None else 0 for x in part.bass])
        bt = bar_t[bass_on]
        nxt = np.append(bt[1:], score.bar_start[b] + BEATS_PER_BAR * p)
        voices["bass"].add(bt, np.maximum(nxt - bt - 0.02, 0.05), _midi_hz(root + semis[bass_on]),
                           style.gains["bass"] * (0.6 + 0.4 * e))
        tones = CHORDS[quality]
        ct = bar_t[list(part.chord_steps)]
        for v in range(3):
            voices[f"chord{v}"].add(ct, style.chord_len * p,
                                    _midi_hz(root + style.chord_octave
                                             + tones[v + (len(tones) > 3)]),
                                    style.gains["chord"] * (0.5 + 0.5 * e))
    n = int(round(score.seconds * sr))
    out = np.zeros(n)
    kit = drum_samples(style, sr, seed)
    for name in ("kick", "snare", "clap", "hat", "open", "ride"):
        o, d, f, a = voices[name].arrays()
        _render_voice(out, sr, o, d, f, a, sample=kit[name])
    o, d, f, a = voices["bass"].arrays()
    _render_voice(out, sr, o, d, f, a, table=wavetable(style.bass_wave), decay=style.bass_decay)
    chord_table = wavetable(style.chord_wave)
    for v in range(3):
        o, d, f, a = voices[f"chord{v}"].arrays()
        _render_voice(out, sr, o, d, f, a, table=chord_table, decay=style.chord_decay,
                      attack=0.01 if style.code == "JS" else 0.004)
    peak = np.abs(out).max()
    if peak > 0:
        out *= 0.89 / peak
    return out.astype(np.float32)
