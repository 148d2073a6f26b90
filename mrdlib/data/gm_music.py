"""A held-out music set no course model trains on: songs written in code as MIDI and played by a
real General MIDI synthesiser (FluidSynth with a GM soundfont).

Why: the course world's music (``mrdlib.data.synth_music``) comes from the same numpy synthesiser
the models learn from, so a beat tracker or a dance model that does well there may only have
learnt that synthesiser. These songs come from another generator and other sounds (sampled
drums, piano, strings, brass) and hold what the world never makes: 3/4 time, 8th notes swung 2:1,
syncopated Latin and funk patterns, an abrupt and a gradual tempo change, songs without drums,
a quiet intro before a loud chorus and a four-minute song. The truth is exact because the music
is written from it: beats and downbeats follow from the tempo map and the meter, loudness from
the dynamics plan (one level per bar).

Building the MIDI and its truth needs only ``pretty_midi``. Rendering needs the ``fluidsynth``
program and a GM soundfont (``apt-get install fluidsynth timgm6mb-soundfont``, which
``make system-deps`` runs); nothing is downloaded. Renders are deterministic (fixed seeds,
FluidSynth's reverb and chorus off, our own normalisation and 16-bit rounding): the same bytes
on every run with the same soundfont.

Usage::

    from mrdlib.data.gm_music import heldout_music_set
    for song in heldout_music_set():              # rendered once into <cache>/data/gm_music
        song.path, song.beats_s, song.downbeats_s, song.tempo_map, song.levels

    python -m mrdlib.data.gm_music --out DIR [--names waltz_90_3-4 ...] [--list]

Glossary: a *beat* is a quarter note (the meter is x/4), a *position* counts beats from the
start of the song, a *step* is one character of a rhythm pattern.
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import wave
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import MrdError

SR = 22050                      #: sample rate of the rendered songs (Hz)
RESOLUTION = 960                #: MIDI ticks per beat: 1/4, 1/3 and 2/3 of a beat are whole ticks
GENERATOR_VERSION = 1           #: bump when the music written for a spec changes
FLUIDSYNTH = "fluidsynth"       #: the synthesiser program (looked up on PATH)
SOUNDFONT_DIR = "/usr/share/sounds/sf2"
SOUNDFONT_NAMES = ("TimGM6mb.sf2", "FluidR3_GM.sf2", "default-GM.sf2")
APT_COMMAND = "apt-get install fluidsynth timgm6mb-soundfont"
FLUIDSYNTH_GAIN = 0.6
PEAK = 10 ** (-1 / 20)          #: every song is normalised to this peak (-1 dBFS)
FADE_S = 0.02                   #: fade-out at the cut end of the song
LAST_ONSET_S = 0.05             #: no note (and no beat) starts closer than this to the end
ROLES = ("drums", "bass", "chords", "melody")


class SynthesiserMissing(MrdError):
    """Rendering was asked for but the ``fluidsynth`` program or a GM soundfont is missing."""


# ------------------------------------------------------------------------------------------------
# Songs
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GMSongSpec:
    """One song of the set, everything its MIDI is built from.

    ``tempo_changes``: ``(bar, bpm, ramp_bars)`` from bar ``bar`` on; ``ramp_bars = 0`` changes
    at once, else the tempo glides to ``bpm`` over that many bars, one step per beat.
    ``swing``: where the off-beat 8th falls inside the beat (0.5 straight, 2/3 swung 2:1).
    ``dynamics``: ``(bar, level)`` from bar ``bar`` on, levels in (0, 1] scale every velocity.
    ``instrumentation``: ``(role, General MIDI program name)`` with roles drums, bass, chords and
    melody (each played by ``style``'s patterns). ``progression``: scale degrees (1-7), one
    chord per bar, cycled. ``seed`` drives the melody and the small velocity variations.
    """

    name: str
    bpm: float
    meter: int
    duration_s: float
    style: str
    instrumentation: tuple
    tempo_changes: tuple = ()
    swing: float = 0.5
    dynamics: tuple = ((0, 0.8),)
    key: int = 60
    mode: str = "major"
    progression: tuple = (1, 5, 6, 4)
    seed: int = 0

    def __post_init__(self):
        problems = []
        if self.meter not in (3, 4):
            problems.append(f"meter must be 3 or 4, found {self.meter!r}")
        if not 20 <= self.bpm <= 300 or any(not 20 <= b <= 300 for _, b, _ in self.tempo_changes):
            problems.append("tempi must lie in 20..300 BPM")
        if not 0.5 <= self.swing < 1:
            problems.append(f"swing must lie in [0.5, 1), found {self.swing!r}")
        if not 1 <= self.duration_s <= 900:
            problems.append(f"duration_s must lie in 1..900, found {self.duration_s!r}")
        if self.style not in STYLES:
            problems.append(f"style must be one of {sorted(STYLES)}, found {self.style!r}")
        if self.mode not in SCALES:
            problems.append(f"mode must be one of {sorted(SCALES)}, found {self.mode!r}")
        bad_roles = [r for r, _ in self.instrumentation if r not in ROLES]
        if bad_roles or not self.instrumentation:
            problems.append(f"instrumentation roles must be among {ROLES}, found {bad_roles}")
        if not self.dynamics or self.dynamics[0][0] != 0 or any(
                not 0 < lv <= 1 for _, lv in self.dynamics):
            problems.append("dynamics must start at bar 0 with levels in (0, 1]")
        if any(not 1 <= d <= 7 for d in self.progression) or not self.progression:
            problems.append("progression must hold scale degrees 1..7")
        if problems:
            raise MrdError(f"GMSongSpec {self.name!r}: " + "; ".join(problems))

    def bpm_text(self) -> str:
        """``"120"``, or ``"96->132"`` for a song whose tempo changes."""
        tempi = [self.bpm] + [b for _, b, _ in self.tempo_changes]
        return "->".join(f"{b:g}" for b in tempi)

    def digest(self) -> str:
        """sha256 of the spec and the generator version (keys the rendered file)."""
        blob = json.dumps({"generator": GENERATOR_VERSION, **dataclasses.asdict(self)},
                          sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()


@dataclass(frozen=True)
class _Style:
    """How a style plays each role. Patterns hold ``steps`` characters per beat and one or more
    bars (cycled): ``X`` accent, ``x`` normal, ``o`` soft, ``g`` ghost, ``.`` rest."""

    steps: int
    drums: tuple = ()                 # ((GM drum key, pattern), ...)
    bass: str = ""
    bass_kind: str = "root"           # root | root5 | octave | walk
    bass_octave: int = -2             # octaves below the key
    chords: str = ""
    chord_kind: str = "block"         # block | arp | sustain
    chord_len: float = 1.0            # beats a block chord sounds (cut at the next hit)
    sevenths: bool = False
    melody_step: float = 0.5          # melody grid (beats)
    melody_density: float = 0.6       # chance of a new melody note at a grid point
    crash_every: int = 8              # bars between crash cymbals on beat 1 (0: none)


KICK, SIDE, SNARE, CLAP, HAT, PEDAL_HAT, OPEN_HAT, CRASH, RIDE = 36, 37, 38, 39, 42, 44, 46, 49, 51
COWBELL, HI_CONGA_MUTE, LOW_CONGA, CLAVES = 56, 62, 64, 75
#: Base velocity per GM drum key (scaled by the pattern character and the dynamics level).
DRUM_VELOCITY = {KICK: 112, SIDE: 90, SNARE: 106, CLAP: 100, HAT: 80, PEDAL_HAT: 74,
                 OPEN_HAT: 82, CRASH: 100, RIDE: 84, COWBELL: 90, HI_CONGA_MUTE: 92,
                 LOW_CONGA: 96, CLAVES: 94}
ROLE_VELOCITY = {"bass": 100, "chords": 84, "melody": 96}
ACCENTS = {"X": 1.0, "x": 0.8, "o": 0.6, "g": 0.35}

STYLES = {
    # kick on 1 and 3, snare on 2 and 4, 8th hats, bass in 8ths, half-note chords
    "rock": _Style(4, drums=((KICK, "X.......X......."), (SNARE, "....X.......X..."),
                             (HAT, "x.o.x.o.x.o.x.o.")),
                   bass="x.o.x.o.x.o.x.o.", chords="X.......x.......", chord_len=2.0),
    # a kick on the and of 2 as well, 8th-note piano chords
    "pop": _Style(4, drums=((KICK, "X.....x.X......."), (SNARE, "....X.......X..."),
                            (HAT, "x.x.x.x.x.x.x.x.")),
                  bass="X.....x.x.......", bass_kind="root5",
                  chords="x.o.x.o.x.o.x.o.", chord_len=0.5),
    # oom-pah-pah: kick and bass on 1, hats and chords on 2 and 3
    "waltz": _Style(2, drums=((KICK, "X....."), (HAT, "..x.x.")),
                    bass="X.....", bass_kind="root5", chords="..x.x.", chord_len=0.9,
                    melody_step=1.0, melody_density=0.7),
    # ride "ding ding-a ding ding-a", hi-hat foot on 2 and 4, feathered kick, walking bass,
    # Charleston piano comping (1 and the swung and of 2)
    "swing": _Style(2, drums=((RIDE, "x.xxx.xx"), (PEDAL_HAT, "..x...x."), (KICK, "g.g.g.g."),
                              (SNARE, "......g.")),
                    bass="x.x.x.x.", bass_kind="walk", chords="x..x....", chord_len=1.0,
                    sevenths=True, crash_every=0),
    # cha-cha: cowbell on the beats, 2-3 son clave, conga "cha-cha" on 4 and its and, tumbao
    # bass, piano montuno accented on the off-beats
    "chacha": _Style(4, drums=((COWBELL, "X...x...X...x..."),
                               (CLAVES, "....x...x.......x.....x.....x..."),
                               (HI_CONGA_MUTE, "....o..........."),
                               (LOW_CONGA, "............x.X."), (KICK, "x.........X.....")),
                     bass="......X.....x...", bass_kind="root5",
                     chords="o.X.o.X.o.X.o.X.", chord_len=0.45, crash_every=0),
    # funk: syncopated kick, backbeat with ghost notes, 16th hats, slap bass, off-beat stabs
    "funk": _Style(4, drums=((KICK, "X.....x...X..x.."), (SNARE, "....X..g.g..X..g"),
                             (HAT, "xoxoxoxoxoxoxoxo"), (OPEN_HAT, "..............x.")),
                   bass="X..x..x...x.x..x", bass_kind="octave",
                   chords="..X...X..x....X.", chord_len=0.25, melody_density=0.45),
    # punk: fast 8ths everywhere
    "punk": _Style(2, drums=((KICK, "X.x.X.x."), (SNARE, "..X...X."), (HAT, "xxxxxxxx")),
                   bass="xxxxxxxx", chords="xoxoxoxo", chord_len=0.5, melody_step=1.0,
                   crash_every=4),
    # house: four on the floor, clap on 2 and 4, open hat and bass on the off-beats, pad chords
    "house": _Style(4, drums=((KICK, "X...X...X...X..."), (CLAP, "....x.......x..."),
                              (OPEN_HAT, "..x...x...x...x."), (HAT, "o.o.o.o.o.o.o.o.")),
                    bass="..x...x...x...x.", bass_kind="octave", chords="x", chord_kind="sustain",
                    melody_density=0.5, crash_every=16),
    # solo piano: bass on 1 and 3, 8th-note arpeggios, melody on top; no drums
    "piano": _Style(2, bass="X...x...", bass_kind="root5", chords="xoxoxoxo", chord_kind="arp",
                    melody_step=1.0, melody_density=0.6, crash_every=0),
    # strings: pizzicato on every beat (accent on 1), held chords, a slow violin line; no drums
    "strings": _Style(1, bass="Xoo", bass_kind="walk", bass_octave=-1, chords="x",
                      chord_kind="sustain", melody_step=1.0, melody_density=0.5, crash_every=0),
}

SCALES = {"major": (0, 2, 4, 5, 7, 9, 11), "minor": (0, 2, 3, 5, 7, 8, 10),
          "dorian": (0, 2, 3, 5, 7, 9, 10), "mixolydian": (0, 2, 4, 5, 7, 9, 10)}

_KIT = ("drums", "Standard Kit")
GM_SONGS: tuple = (
    GMSongSpec("rock_120_4-4", 120, 4, 30.0, "rock",
               (_KIT, ("bass", "Electric Bass (pick)"), ("chords", "Overdriven Guitar"),
                ("melody", "Lead 2 (sawtooth)")),
               key=64, mode="minor", progression=(1, 6, 3, 7), seed=1),
    GMSongSpec("waltz_90_3-4", 90, 3, 40.0, "waltz",
               (_KIT, ("bass", "Tuba"), ("chords", "Accordion"), ("melody", "Violin")),
               key=62, progression=(1, 4, 5, 1), seed=2),
    GMSongSpec("swing_jazz_150", 150, 4, 40.0, "swing",
               (_KIT, ("bass", "Acoustic Bass"), ("chords", "Acoustic Grand Piano"),
                ("melody", "Tenor Sax")),
               swing=2 / 3, key=65, progression=(2, 5, 1, 6), seed=3),
    GMSongSpec("chacha_116_syncopated", 116, 4, 40.0, "chacha",
               (_KIT, ("bass", "Electric Bass (finger)"), ("chords", "Acoustic Grand Piano"),
                ("melody", "Flute")),
               key=67, progression=(1, 4, 5, 4), seed=4),
    GMSongSpec("funk_100_syncopated", 100, 4, 40.0, "funk",
               (_KIT, ("bass", "Slap Bass 1"), ("chords", "Clavinet"), ("melody", "Brass Section")),
               key=64, mode="dorian", progression=(1, 1, 4, 1), seed=5),
    GMSongSpec("tempo_change_96_132", 96, 4, 60.0, "rock",
               (_KIT, ("bass", "Electric Bass (finger)"), ("chords", "Electric Guitar (clean)"),
                ("melody", "Alto Sax")),
               tempo_changes=((16, 132, 0),), key=60, progression=(1, 4, 6, 5), seed=6),
    GMSongSpec("tempo_ramp_80_140", 80, 4, 60.0, "pop",
               (_KIT, ("bass", "Electric Bass (finger)"), ("chords", "Electric Piano 1"),
                ("melody", "Trumpet")),
               tempo_changes=((8, 140, 8),), key=62, progression=(1, 5, 6, 4), seed=7),
    GMSongSpec("piano_solo_72", 72, 4, 45.0, "piano",
               (("bass", "Acoustic Grand Piano"), ("chords", "Acoustic Grand Piano"),
                ("melody", "Acoustic Grand Piano")),
               key=60, progression=(1, 6, 4, 5), dynamics=((0, 0.6), (8, 0.8)), seed=8),
    GMSongSpec("strings_60_3-4", 60, 3, 60.0, "strings",
               (("bass", "Pizzicato Strings"), ("chords", "String Ensemble 1"),
                ("melody", "Violin")),
               key=57, mode="minor", progression=(1, 4, 5, 1), seed=9),
    GMSongSpec("pop_110_quiet_intro", 110, 4, 45.0, "pop",
               (_KIT, ("bass", "Electric Bass (finger)"), ("chords", "Acoustic Grand Piano"),
                ("melody", "Alto Sax")),
               dynamics=((0, 0.3), (6, 0.6), (12, 1.0)), key=65, progression=(1, 5, 6, 4),
               seed=10),
    GMSongSpec("punk_180", 180, 4, 30.0, "punk",
               (_KIT, ("bass", "Electric Bass (pick)"), ("chords", "Distortion Guitar"),
                ("melody", "Overdriven Guitar")),
               key=64, progression=(1, 4, 5, 4), dynamics=((0, 0.95),), seed=11),
    GMSongSpec("house_128_4min", 128, 4, 240.0, "house",
               (_KIT, ("bass", "Synth Bass 1"), ("chords", "Pad 2 (warm)"),
                ("melody", "Lead 1 (square)")),
               dynamics=((0, 0.5), (8, 0.75), (24, 1.0), (40, 0.45), (48, 0.75), (64, 1.0),
                         (80, 0.45), (88, 0.75), (104, 1.0), (120, 0.6)),
               key=57, mode="minor", progression=(1, 6, 3, 7), seed=12),
)


def song_spec(name: str) -> GMSongSpec:
    """The spec of the song called ``name`` (MrdError listing the names when unknown)."""
    for spec in GM_SONGS:
        if spec.name == name:
            return spec
    raise MrdError(f"no GM song called {name!r}; the set holds {[s.name for s in GM_SONGS]}")


# ------------------------------------------------------------------------------------------------
# Ground truth: the beat grid of a spec
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class GMTruth:
    """What a song is, from its spec: beat and downbeat times (s), the tempo map
    (``(time_s, bpm)`` at the start and at every change), the dynamics level of every beat, and
    the tempo of every beat (one more beat than ``beats_s``: the one running past the end)."""

    beats_s: np.ndarray
    downbeats_s: np.ndarray
    tempo_map: tuple
    levels: np.ndarray
    beat_bpm: np.ndarray


def _beat_bpms(spec: GMSongSpec, n_beats: int) -> np.ndarray:
    """Tempo (BPM) of beats 0..n_beats-1: ramps step once per beat, reaching the target on the
    last beat of the ramp."""
    out = np.empty(n_beats)
    for k in range(n_beats):
        bpm = float(spec.bpm)
        for bar, target, ramp_bars in sorted(spec.tempo_changes):
            start, n = bar * spec.meter, ramp_bars * spec.meter
            if k >= start + n:
                bpm = float(target)
            elif k >= start:
                bpm = bpm + (target - bpm) * (k - start + 1) / n
        out[k] = bpm
    return out


def _bar_levels(spec: GMSongSpec, n_bars: int) -> np.ndarray:
    levels = np.empty(n_bars)
    for b in range(n_bars):
        levels[b] = [lv for bar, lv in spec.dynamics if bar <= b][-1]
    return levels


def ground_truth(spec: GMSongSpec) -> GMTruth:
    """Beats (every beat starting over ``LAST_ONSET_S`` before ``duration_s``; the first at 0,
    the song's first note), downbeats (every
    ``meter``-th beat from the first), the tempo map and the per-beat dynamics levels."""
    n = int(np.ceil(spec.duration_s * 300 / 60)) + 2           # enough beats at any tempo
    bpm = _beat_bpms(spec, n)
    starts = np.concatenate([[0.0], np.cumsum(60.0 / bpm)])[:n]
    n_in = int(np.searchsorted(starts, spec.duration_s - LAST_ONSET_S, side="left"))
    beats = starts[:n_in]
    change = np.flatnonzero(np.diff(bpm[:n_in], prepend=np.nan) != 0)
    tempo_map = tuple((float(starts[k]), float(bpm[k])) for k in change)
    bar_of_beat = np.arange(n_in) // spec.meter
    levels = _bar_levels(spec, int(bar_of_beat[-1]) + 1)[bar_of_beat]
    return GMTruth(beats_s=beats, downbeats_s=beats[::spec.meter].copy(), tempo_map=tempo_map,
                   levels=levels, beat_bpm=bpm[:n_in + 1])


class _Grid:
    """Positions (beats, may be fractional) to seconds along a spec's tempo map, with swing."""

    def __init__(self, spec: GMSongSpec, truth: GMTruth):
        self.swing = spec.swing
        self.bpm = truth.beat_bpm
        self.starts = np.concatenate([[0.0], np.cumsum(60.0 / self.bpm)])
        self.n_beats = truth.beats_s.size

    def time(self, pos) -> np.ndarray:
        pos = np.asarray(pos, dtype=np.float64)
        i = np.clip(np.floor(pos + 1e-9).astype(np.int64), 0, self.bpm.size - 1)
        f = np.clip(pos - i, 0.0, None)
        s = self.swing                                   # [0, .5] -> [0, s], [.5, 1] -> [s, 1]
        f = np.where(f <= 0.5, f * 2 * s, s + (f - 0.5) * 2 * (1 - s))
        return self.starts[i] + f * 60.0 / self.bpm[i]


# ------------------------------------------------------------------------------------------------
# The music: notes of each role, in beats
# ------------------------------------------------------------------------------------------------


def _hits(pattern: str, steps: int, meter: int, n_bars: int):
    """``(bar, position in beats from the song start, accent)`` of every hit of a cycled
    pattern over ``n_bars`` bars."""
    per_bar = steps * meter
    if not pattern or len(pattern) % per_bar:
        raise MrdError(f"pattern {pattern!r}: expected a multiple of {per_bar} steps "
                       f"({steps} per beat, {meter} beats)")
    bars_in = len(pattern) // per_bar
    out = []
    for bar in range(n_bars):
        seg = pattern[(bar % bars_in) * per_bar:(bar % bars_in + 1) * per_bar]
        for j, ch in enumerate(seg):
            if ch != ".":
                out.append((bar, bar * meter + j / steps, ACCENTS[ch]))
    return out


def _degree_pitch(spec: GMSongSpec, d: int) -> int:
    """MIDI pitch of scale degree index ``d`` (0 = the key, 7 = an octave up, may be < 0)."""
    scale = SCALES[spec.mode]
    return spec.key + scale[d % 7] + 12 * (d // 7)


def _chord_degrees(spec: GMSongSpec, bar: int, sevenths: bool) -> list:
    root = spec.progression[bar % len(spec.progression)] - 1
    return [root + 2 * k for k in range(4 if sevenths else 3)]


def _voicing(spec: GMSongSpec, bar: int, sevenths: bool) -> list:
    """The bar's chord as pitches inside the octave from a fourth below the key."""
    low = spec.key - 5
    return sorted(low + (_degree_pitch(spec, d) - low) % 12
                  for d in _chord_degrees(spec, bar, sevenths))


def _velocity(base: float, accent: float, level: float, rng) -> int:
    return int(np.clip(round(base * accent * level + rng.integers(-3, 4)), 1, 127))


def _drum_notes(spec, style, n_bars, levels, rng):
    notes = []                                           # (pitch, velocity, start, end) beats
    for key, pattern in style.drums:
        for bar, pos, acc in _hits(pattern, style.steps, spec.meter, n_bars):
            notes.append((key, _velocity(DRUM_VELOCITY.get(key, 95), acc, levels[bar], rng),
                          pos, pos + 0.25))
    if style.crash_every:
        for bar in range(0, n_bars, style.crash_every):
            pos = bar * spec.meter
            notes.append((CRASH, _velocity(DRUM_VELOCITY[CRASH], 1.0, levels[bar], rng),
                          pos, pos + 0.25))
    return notes


def _with_ends(hits, last: float, cap: float):
    """Each hit's end: the next hit's start (less a small gap), at most ``cap`` beats."""
    ends = [h[1] for h in hits[1:]] + [last]
    return [(h, min(h[1] + cap, e - 0.05)) for h, e in zip(hits, ends)]


def _bass_notes(spec, style, n_bars, levels, rng):
    hits = _hits(style.bass, style.steps, spec.meter, n_bars)
    base = 12 * style.bass_octave
    notes = []
    per_bar = {}
    for h in hits:
        per_bar.setdefault(h[0], []).append(h)
    for (bar, pos, acc), end in _with_ends(hits, n_bars * spec.meter, 2.0):
        degs = _chord_degrees(spec, bar, False)
        root = _degree_pitch(spec, degs[0] % 7) + base
        j = per_bar[bar].index((bar, pos, acc))
        n_in_bar = len(per_bar[bar])
        if style.bass_kind == "root":
            pitch = root
        elif style.bass_kind == "octave":
            pitch = root + 12 * (j % 2)
        elif style.bass_kind == "root5":
            k = j if n_in_bar > 1 else bar
            pitch = root if k % 2 == 0 else _degree_pitch(spec, degs[0] % 7 + 4) + base
        else:                                             # walk: root, chord tones, approach
            nxt = _degree_pitch(spec, _chord_degrees(spec, bar + 1, False)[0] % 7) + base
            if j == 0:
                pitch = root
            elif j == n_in_bar - 1:
                pitch = nxt + (1 if rng.random() < 0.5 else -1)
            else:
                pitch = _degree_pitch(spec, degs[0] % 7 + (2, 4, 7)[(j - 1) % 3]) + base
        notes.append((pitch, _velocity(ROLE_VELOCITY["bass"], acc, levels[bar], rng), pos, end))
    return notes


def _chord_notes(spec, style, n_bars, levels, rng):
    notes = []
    if style.chord_kind == "sustain":                     # one held chord per bar
        for bar in range(n_bars):
            for p in _voicing(spec, bar, style.sevenths):
                notes.append((p, _velocity(ROLE_VELOCITY["chords"], 0.8, levels[bar], rng),
                              bar * spec.meter, (bar + 1) * spec.meter - 0.05))
        return notes
    hits = _hits(style.chords, style.steps, spec.meter, n_bars)
    for i, ((bar, pos, acc), end) in enumerate(
            _with_ends(hits, n_bars * spec.meter, style.chord_len)):
        chord = _voicing(spec, bar, style.sevenths)
        if style.chord_kind == "arp":                     # up and down the chord, bass below
            tones = chord + [chord[0] + 12]
            cycle = tones + tones[-2:0:-1]
            pitches = [cycle[i % len(cycle)]]
            end = pos + 0.9                               # arpeggio notes ring over each other
        else:
            pitches = chord
        for p in pitches:
            notes.append((p, _velocity(ROLE_VELOCITY["chords"], acc, levels[bar], rng), pos, end))
    return notes


def _melody_notes(spec, style, n_bars, levels, rng):
    step = style.melody_step
    grid = np.arange(0, n_bars * spec.meter, step)
    onset = rng.random(grid.size) < style.melody_density
    onset[0] = True
    starts = grid[onset]
    ends = np.minimum(np.append(starts[1:], n_bars * spec.meter) - 0.05, starts + 2.0)
    notes, d = [], 9                                      # degree index: the third an octave up
    for s, e in zip(starts, ends):
        bar = int(s // spec.meter)
        d += int(rng.choice([-2, -1, -1, 0, 1, 1, 2]))
        if abs(s - bar * spec.meter) < 1e-9:              # bar starts: the nearest chord tone
            tones = [t + 7 * o for t in (x % 7 for x in _chord_degrees(spec, bar, False))
                     for o in (1, 2)]
            d = min(tones, key=lambda t: (abs(t - d), t))
        d = int(np.clip(d, 7, 16))
        accent = 1.0 if abs(s - round(s)) < 1e-9 else 0.85
        notes.append((_degree_pitch(spec, d),
                      _velocity(ROLE_VELOCITY["melody"], accent, levels[bar], rng), s, e))
    return notes


_PLAY = {"drums": _drum_notes, "bass": _bass_notes, "chords": _chord_notes,
         "melody": _melody_notes}


def _gm_program(name: str) -> int:
    import pretty_midi
    try:
        return pretty_midi.instrument_name_to_program(name)
    except ValueError:
        raise MrdError(f"{name!r} is not a General MIDI program name") from None


def _tick_scale(bpm: float) -> float:
    """Seconds per tick at ``bpm`` such that pretty_midi, which truncates, writes the whole
    microseconds per beat of ``bpm`` (60/120 s must not become 499999 us)."""
    target = int(np.floor(60e6 / bpm + 1e-6))
    s = 60.0 / (bpm * RESOLUTION)
    for _ in range(16):
        got = int(6e7 / (60.0 / (s * RESOLUTION)))
        if got == target:
            break
        s = float(np.nextafter(s, np.inf if got < target else -np.inf))
    return s


def build_midi(spec: GMSongSpec):
    """The song as a ``pretty_midi.PrettyMIDI``: its tempo map (one event per tempo change, on a
    beat), its time signature, and one instrument per role (drums on GM channel 10)."""
    import pretty_midi

    truth = ground_truth(spec)
    style = STYLES[spec.style]
    grid = _Grid(spec, truth)
    n_bars = -(-truth.beats_s.size // spec.meter)
    levels = _bar_levels(spec, n_bars)
    rng = np.random.default_rng(spec.seed)

    pm = pretty_midi.PrettyMIDI(resolution=RESOLUTION, initial_tempo=float(spec.bpm))
    ticks = np.concatenate([[0.0], np.flatnonzero(np.diff(truth.beat_bpm) != 0) + 1])
    pm._tick_scales = [(int(k) * RESOLUTION, _tick_scale(truth.beat_bpm[int(k)]))
                       for k in ticks]                 # pretty_midi has no public tempo setter
    pm._update_tick_to_time(int((truth.beats_s.size + 2) * RESOLUTION))
    pm.time_signature_changes = [pretty_midi.TimeSignature(spec.meter, 4, 0.0)]

    last_start, last_end = spec.duration_s - LAST_ONSET_S, spec.duration_s - 0.01
    for role, gm_name in spec.instrumentation:
        if role == "drums":
            if not style.drums:
                raise MrdError(f"{spec.name}: style {spec.style!r} has no drum patterns")
            inst = pretty_midi.Instrument(program=0, is_drum=True, name=gm_name)
        else:
            inst = pretty_midi.Instrument(program=_gm_program(gm_name), name=f"{role}: {gm_name}")
        notes = _PLAY[role](spec, style, n_bars, levels, rng)
        if notes:
            pitch, vel, start, end = (np.array(c) for c in zip(*notes))
            t0, t1 = grid.time(start), np.minimum(grid.time(end), last_end)
            for p, v, a, b in zip(pitch, vel, t0, t1):
                if a < last_start and b > a + 0.01:
                    inst.notes.append(pretty_midi.Note(int(v), int(p), float(a), float(b)))
        inst.notes.sort(key=lambda n: (n.start, n.pitch))
        pm.instruments.append(inst)
    return pm


def midi_bytes(pm) -> bytes:
    """The bytes of a standard MIDI file holding ``pm``."""
    buf = io.BytesIO()
    pm.write(buf)
    return buf.getvalue()


# ------------------------------------------------------------------------------------------------
# Rendering
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class GMSong:
    """A rendered song of the set and its truth (times in seconds, ``levels`` per beat)."""

    name: str
    path: str
    sr: int
    duration_s: float
    beats_s: np.ndarray
    downbeats_s: np.ndarray
    tempo_map: tuple
    meter: int
    spec: GMSongSpec
    levels: np.ndarray
    midi_path: str


def soundfont_path() -> str | None:
    """``$MRD_SOUNDFONT`` when set (None when that file does not exist), else the first GM
    soundfont of ``SOUNDFONT_NAMES`` in ``SOUNDFONT_DIR``, else None."""
    chosen = os.environ.get("MRD_SOUNDFONT")
    if chosen:
        return chosen if os.path.isfile(chosen) else None
    for name in SOUNDFONT_NAMES:
        path = os.path.join(SOUNDFONT_DIR, name)
        if os.path.isfile(path):
            return path
    return None


def synthesiser_available() -> bool:
    """True when the ``fluidsynth`` program is on PATH and a GM soundfont is found."""
    return shutil.which(FLUIDSYNTH) is not None and soundfont_path() is not None


def _require_synthesiser() -> tuple[str, str]:
    exe, sf2 = shutil.which(FLUIDSYNTH), soundfont_path()
    missing = []
    if exe is None:
        missing.append(f"the {FLUIDSYNTH!r} program is not on PATH")
    if sf2 is None:
        chosen = os.environ.get("MRD_SOUNDFONT")
        missing.append(f"the soundfont MRD_SOUNDFONT={chosen} does not exist" if chosen else
                       f"no General MIDI soundfont in {SOUNDFONT_DIR} (looked for "
                       f"{', '.join(SOUNDFONT_NAMES)})")
    if missing:
        raise SynthesiserMissing(
            "cannot render the GM music set: " + "; ".join(missing) + f". Install them with "
            f"`{APT_COMMAND}` (or `make system-deps`), or set MRD_SOUNDFONT to a GM .sf2 file.")
    return exe, sf2


_SF2_HASHES: dict = {}


def _soundfont_sha256(path: str) -> str:
    st = os.stat(path)
    key = (os.path.realpath(path), st.st_size, st.st_mtime_ns)
    if key not in _SF2_HASHES:
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
        _SF2_HASHES[key] = h.hexdigest()[:16]
    return _SF2_HASHES[key]


def _song(spec: GMSongSpec, wav: Path, mid: Path) -> GMSong:
    t = ground_truth(spec)
    return GMSong(name=spec.name, path=str(wav), sr=SR, duration_s=float(spec.duration_s),
                  beats_s=t.beats_s, downbeats_s=t.downbeats_s, tempo_map=t.tempo_map,
                  meter=spec.meter, spec=spec, levels=t.levels, midi_path=str(mid))


def _fluidsynth(exe: str, sf2: str, mid: Path, raw: Path) -> np.ndarray:
    """Stereo float32 samples ``(N, 2)`` of ``mid`` (reverb and chorus off: deterministic)."""
    cmd = [exe, "-ni", "-q", "-g", str(FLUIDSYNTH_GAIN), "-R", "0", "-C", "0", "-r", str(SR),
           "-T", "raw", "-O", "float", "-E", "little", "-F", str(raw), sf2, str(mid)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    if res.returncode != 0 or not raw.exists():
        raise MrdError(f"fluidsynth failed on {mid.name} (exit {res.returncode}): "
                       f"{(res.stderr or res.stdout).strip()[-400:]}")
    data = np.fromfile(raw, dtype="<f4")
    return data[: data.size // 2 * 2].reshape(-1, 2)


def _finish(stereo: np.ndarray, duration_s: float, name: str) -> np.ndarray:
    """Mono int16 of exactly ``duration_s``: trim the release tail (or pad), fade the cut end,
    normalise the peak to ``PEAK``."""
    n = int(round(duration_s * SR))
    y = stereo.astype(np.float64).mean(axis=1)[:n]
    y = np.pad(y, (0, n - y.size))
    fade = int(FADE_S * SR)
    y[n - fade:] *= np.linspace(1.0, 0.0, fade)
    peak = float(np.abs(y).max())
    if not np.isfinite(peak) or peak < 1e-6:
        raise MrdError(f"fluidsynth rendered silence for {name}: does the soundfont hold the "
                       f"General MIDI programs?")
    return np.round(y * (PEAK / peak) * 32767).astype("<i2")


def _write_atomic(path: Path, write) -> None:
    """``write(temporary path)`` beside ``path``, then rename it onto ``path``."""
    tmp = str(path.with_name(f".{path.name}.{os.getpid()}.{os.urandom(4).hex()}.tmp"))
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _write_wav(path: str, pcm: np.ndarray) -> None:
    with wave.open(path, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(SR)
        w.writeframes(pcm.tobytes())


def render_song(spec: GMSongSpec, folder) -> GMSong:
    """Write ``<name>.mid``, ``<name>.wav`` (mono PCM16 at ``SR``, exactly ``duration_s`` long)
    and ``<name>.json`` into ``folder`` and return the song. Kept when the JSON records the same
    spec, MIDI and soundfont; files are written under temporary names and renamed."""
    exe, sf2 = _require_synthesiser()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    data = midi_bytes(build_midi(spec))
    wav, mid, side = (folder / f"{spec.name}{ext}" for ext in (".wav", ".mid", ".json"))
    record = {"name": spec.name, "spec_sha256": spec.digest(),
              "midi_sha256": hashlib.sha256(data).hexdigest(),
              "soundfont": os.path.basename(sf2), "soundfont_sha256": _soundfont_sha256(sf2),
              "sr": SR, "gain": FLUIDSYNTH_GAIN, "duration_s": spec.duration_s}
    n_bytes = 44 + 2 * int(round(spec.duration_s * SR))          # header + mono PCM16
    if wav.exists() and mid.exists() and side.exists() and wav.stat().st_size == n_bytes:
        try:
            if json.loads(side.read_text()) == record:
                return _song(spec, wav, mid)
        except (OSError, ValueError):
            pass
    _write_atomic(mid, lambda p: Path(p).write_bytes(data))
    with tempfile.TemporaryDirectory(prefix=".render-", dir=folder) as tmp:
        stereo = _fluidsynth(exe, sf2, mid, Path(tmp) / "out.raw")
    pcm = _finish(stereo, spec.duration_s, spec.name)
    _write_atomic(wav, lambda p: _write_wav(p, pcm))
    _write_atomic(side, lambda p: Path(p).write_text(json.dumps(record, indent=1) + "\n"))
    return _song(spec, wav, mid)


def default_folder() -> Path:
    """``<cache>/data/gm_music``, the cache being ``$MRD_CACHE`` or ``~/.cache/mrdlib`` (the rule
    of ``mrdlib.course.zoo.cache_dir``)."""
    root = Path(os.environ.get("MRD_CACHE") or Path.home() / ".cache" / "mrdlib")
    return root / "data" / "gm_music"


def heldout_music_set(folder=None, names=None) -> list:
    """The set's songs (all, or those of ``names`` in that order), rendered into ``folder``
    (default ``default_folder()``) on first use. SynthesiserMissing without fluidsynth."""
    specs = list(GM_SONGS) if names is None else [song_spec(n) for n in names]
    folder = default_folder() if folder is None else Path(folder)
    return [render_song(spec, folder) for spec in specs]


def _line(spec: GMSongSpec, beats: int) -> str:
    return (f"{spec.name:24s} {spec.duration_s:6.1f} s  {spec.bpm_text():>8s} BPM  "
            f"{spec.meter}/4  {beats:4d} beats")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mrdlib.data.gm_music",
                                 description="Render the held-out GM music set with fluidsynth.")
    ap.add_argument("--out", default=None, help=f"folder (default {default_folder()})")
    ap.add_argument("--names", nargs="+", default=None, help="songs to render (default: all)")
    ap.add_argument("--list", action="store_true", help="list the songs, render nothing")
    args = ap.parse_args(argv)
    try:
        specs = list(GM_SONGS) if args.names is None else [song_spec(n) for n in args.names]
        for spec in specs:
            if args.list:
                roles = ", ".join(f"{r}={g}" for r, g in spec.instrumentation)
                print(_line(spec, ground_truth(spec).beats_s.size) + f"  {roles}")
                continue
            song = render_song(spec, default_folder() if args.out is None else args.out)
            print(_line(spec, song.beats_s.size) + f"  {song.path}", flush=True)
    except MrdError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
