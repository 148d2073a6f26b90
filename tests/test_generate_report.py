"""What `mrd generate` tells a user about their song: the tempo it found (and where it changes),
BAS beside its shift control, and whether the dance's energy follows the music's loudness; and
`--energy-weight`, the option the energy line points to. Values on hand-made music and dances."""
from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from mrdlib.cli import main
from mrdlib.course import report
from mrdlib.music import Music
from mrdlib.skeleton import SMPL24

SR = 22050
FPS = 30.0


def clicks(beat_times, seconds, level=None):
    """Music of ``seconds`` with a 20 ms 1 kHz click at each beat time over a quiet bass hum, as
    float32 samples at SR; ``level(t)`` scales the whole mix (default 1)."""
    n = int(round(seconds * SR))
    t = np.arange(n) / SR
    y = 0.02 * np.sin(2 * np.pi * 55.0 * t)
    k = int(0.02 * SR)
    click = np.sin(2 * np.pi * 1000.0 * t[:k]) * np.exp(-t[:k] / 0.004)
    for b in beat_times:
        i = int(round(b * SR))
        seg = click[:max(0, min(k, n - i))]
        y[i:i + seg.size] += 0.5 * seg
    if level is not None:
        y *= level(t)
    return y.astype(np.float32)


@dataclasses.dataclass
class Dance:
    """What the report reads of a Motion: ``joints()`` (T, 24, 3) metres, ``fps``, ``len``."""
    P: np.ndarray
    fps: float = FPS

    def joints(self):
        return self.P

    def __len__(self):
        return len(self.P)


def dance_with_speed(speed_m_s):
    """Every joint moves along x at ``speed_m_s[t]`` from frame t to t+1."""
    x = np.concatenate([[0.0], np.cumsum(np.asarray(speed_m_s) / FPS)])
    P = np.repeat(SMPL24.rest_joints()[None] + [0, 1, 0], len(x), axis=0)
    P[..., 0] += x[:, None]
    return Dance(P)


def dance_on(beats, T):
    """Speed 0 exactly at each beat, growing with the distance to it: motion beats = beats."""
    t = np.arange(T - 1) / FPS
    return dance_with_speed(np.abs(t[:, None] - np.asarray(beats)[None]).min(axis=1))


# ---- tempo --------------------------------------------------------------------------------------
def test_the_tempo_line_reads_a_steady_tempo():
    beats = np.arange(0.25, 20.0, 0.5)
    assert report.tempo_line(Music.load(clicks(beats, 20.0), SR)) == "tempo 120 BPM"
    beats = np.arange(0.25, 20.0, 60 / 96)
    assert report.tempo_line(Music.load(clicks(beats, 20.0), SR)) == "tempo 96 BPM"


def test_the_tempo_line_says_where_the_tempo_changes():
    slow = np.arange(0.3, 20.0, 60 / 96)
    fast = slow[-1] + np.arange(1, 60) * 60 / 132
    beats = np.concatenate([slow, fast[fast < 40.0]])
    line = report.tempo_line(Music.load(clicks(beats, 40.0), SR))
    head, _, tail = line.partition(", ")
    assert head == "tempo 96 BPM"
    bpm, _, where = tail.partition(" BPM from ")
    assert int(bpm) == 132 and 17.0 <= float(where.rstrip(" s")) <= 23.0, line


class Beatless:
    """What tempo_line reads of a Music whose onset envelope is all zero."""
    features = np.zeros((300, 35), np.float32)

    def tempo(self, tracker):
        return np.full(300, 120.0)

    def dance_beats(self, tracker):
        return np.arange(0.5, 10.0, 0.5)


def test_an_onset_envelope_of_zeros_has_no_tempo():
    assert report.tempo_line(Beatless()) == "tempo: no beats found (silent or beatless music)"
    with_onsets = Beatless()
    with_onsets.features = Beatless.features.copy()
    with_onsets.features[::15, 0] = 1.0                      # an onset every 0.5 s
    assert report.tempo_line(with_onsets) == "tempo 120 BPM"
    with_onsets.tempo = lambda tracker: np.zeros(300)          # onsets, but no tempo found
    assert report.tempo_line(with_onsets).startswith("tempo: no beats found")


# ---- beats --------------------------------------------------------------------------------------
def ramp(first_s, last_s, n=60):
    """Beat times from 0.5 s whose intervals glide from ``first_s`` to ``last_s``."""
    return 0.5 + np.concatenate([[0.0], np.cumsum(np.linspace(first_s, last_s, n))])


def test_the_beat_line_passes_a_dance_on_a_tempo_ramp_and_fails_one_on_another_song():
    beats = ramp(0.62, 0.42)                        # 97 -> 143 BPM: shifts cannot re-align it
    beats = beats[beats < 19.5]
    music = Music.load(clicks(beats, 20.0), SR)
    tracked = music.dance_beats("dynamic")
    assert report.beat_line(music, dance_on(tracked, 601)).endswith(": follows the beats")
    other = ramp(0.42, 0.62)                        # the opposite ramp
    line = report.beat_line(music, dance_on(other[other < 19.5], 601))
    assert ": follows the beats" not in line, line
    # short of the test, the line says what a dance on every (tracked) beat would reach here
    from mrdlib import metrics
    ceiling = metrics.on_beat_reference(tracked, 20.0)
    assert ceiling.z > 3
    assert line.endswith(f"; a dance on every beat would reach z = {ceiling.z:.1f} here"), line
    assert report.beat_line(music, dance_on(tracked, 60)).startswith("beats: too short")


# ---- energy -------------------------------------------------------------------------------------
QUIET_LOUD_BEATS = np.arange(0.25, 20.0, 0.5)
#: 10 s at a twentieth of the level (-26 dB), then 10 s loud: dynamics to follow.
def quiet_then_loud(t):
    return np.where(t < 10, 0.05, 1.0)


QUIET_LOUD = Music.load(clicks(QUIET_LOUD_BEATS, 20.0, quiet_then_loud), SR)


def test_a_dance_livelier_in_the_loud_half_follows_the_loudness():
    livelier_late = np.where(np.arange(599) / FPS < 10, 0.2, 1.0)
    line = report.energy_line(QUIET_LOUD, dance_with_speed(livelier_late), "HINT")
    assert line.endswith(": it moves more where the music is louder"), line
    r = float(line.split("r = ")[1].split(" ")[0])
    assert r > 0.9 and "HINT" not in line


def test_a_dance_livelier_in_the_quiet_half_does_not_and_gets_the_hint():
    livelier_early = np.where(np.arange(599) / FPS < 10, 1.0, 0.2)
    line = report.energy_line(QUIET_LOUD, dance_with_speed(livelier_early), "HINT")
    assert line.endswith(": it does not follow the music's dynamics; HINT"), line
    assert float(line.split("r = ")[1].split(" ")[0]) < -0.9
    # a spread of (26 dB / 2) per second: half the seconds at each level
    spread = float(line.split("(spread ")[1].split(" dB")[0])
    assert 10.0 < spread < 16.0
    assert report.energy_line(QUIET_LOUD, dance_with_speed(livelier_early)).endswith(
        "dynamics")                                   # no hint given, none appended


def test_moderate_dynamics_and_a_partial_follow_are_read_as_such():
    """3 dB between the halves (a spread of 1.5 dB, above the 1 dB floor) and a dance whose speed
    follows the level with noise on top (0.3 <= r < 0.6): still "moves more"."""
    music = Music.load(clicks(QUIET_LOUD_BEATS, 20.0, lambda t: np.where(t < 10, 0.708, 1.0)), SR)
    rng = np.random.default_rng(0)
    noisy = np.where(np.arange(599) / FPS < 10, 0.5, 0.6) + np.repeat(
        rng.uniform(0, 0.25, 20), 30)[:599]
    line = report.energy_line(music, dance_with_speed(noisy))
    spread = float(line.split("(spread ")[1].split(" dB")[0])
    r = float(line.split("r = ")[1].split(" ")[0])
    assert 1.2 < spread < 1.8 and 0.3 <= r < 0.6, line
    assert line.endswith("it moves more where the music is louder")


def test_four_seconds_are_enough_for_both_lines():
    beats = np.arange(0.25, 4.5, 0.5)
    music = Music.load(clicks(beats, 4.5, lambda t: np.where(t < 2, 0.05, 1.0)), SR)
    dance = dance_with_speed(np.where(np.arange(134) / FPS < 2, 0.2, 1.0))
    assert report.energy_line(music, dance).startswith("energy: per second")
    assert report.beat_line(music, dance).startswith("BAS ")


def test_music_without_a_pulse_gets_no_tempo_and_no_bas():
    """A steady tone, white noise and clicks at random times: the tracker would still lay a grid
    at about 120 BPM; the lines say there is no clear pulse instead."""
    rng = np.random.default_rng(0)
    t = np.arange(20 * SR) / SR
    random_clicks = clicks(np.sort(rng.uniform(0.2, 19.8, 40)), 20.0)
    for y in (0.3 * np.sin(2 * np.pi * 440 * t), 0.1 * rng.standard_normal(len(t)),
              random_clicks):
        music = Music.load(y.astype(np.float32), SR)
        assert report.tempo_line(music).startswith("tempo: no clear pulse (the onset envelope")
        assert report.beat_line(music, dance_on(np.arange(0.5, 20, 0.5), 601)).endswith(
            "so BAS is not reported")
    steady = Music.load(clicks(QUIET_LOUD_BEATS, 20.0), SR)
    assert report.tempo_line(steady) == "tempo 120 BPM"


def test_music_without_dynamics_has_nothing_to_follow():
    steady = Music.load(clicks(QUIET_LOUD_BEATS, 20.0), SR)
    line = report.energy_line(steady, dance_with_speed(np.linspace(0.1, 1.0, 599)), "HINT")
    assert line.startswith("energy: the loudness hardly changes (spread 0.")
    assert line.endswith("no dynamics for the dance to follow")
    assert report.energy_line(steady, dance_with_speed(np.ones(80))).startswith(
        "energy: too short")


# ---- --energy-weight -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def quiet_loud_wav(tmp_path_factory):
    import soundfile as sf
    path = tmp_path_factory.mktemp("song") / "quiet_loud.wav"
    sf.write(path, clicks(QUIET_LOUD_BEATS, 20.0, quiet_then_loud), SR, subtype="PCM_16")
    return str(path)


def test_energy_weight_reaches_stage_1_and_is_reported(quiet_loud_wav, tmp_path, capsys):
    from mrdlib.course.pipeline import MotionRAGDiff
    pipe = MotionRAGDiff.fit(lazy_diffusion=True)
    music = Music.load(quiet_loud_wav)
    config = dataclasses.replace(pipe.profile.stage1, energy_weight=0.3)
    expected = pipe.generate(music, stage=1, stage1_config=config).motion
    plain = pipe.generate(music, stage=1).motion
    assert not np.array_equal(expected.rotations, plain.rotations)
    out = tmp_path / "with"
    assert main(["generate", quiet_loud_wav, "--out", str(out), "--stage", "1", "--no-video",
                 "--energy-weight", "0.3"]) == 0
    with open(out / "dance_aistpp.pkl", "rb") as f:
        written = pickle.load(f)
    # the AIST++ pickle is at 60 fps: its even frames are the 30 fps dance
    np.testing.assert_allclose(written["smpl_trans"][::2], expected.root, atol=1e-6)
    lines = capsys.readouterr().out.splitlines()
    energy = [x for x in lines if x.startswith("energy: ")]
    assert len(energy) == 1 and "try --energy-weight" not in energy[0]
    assert main(["generate", quiet_loud_wav, "--out", str(tmp_path / "without"), "--stage", "1",
                 "--no-video"]) == 0
    energy = [x for x in capsys.readouterr().out.splitlines() if x.startswith("energy: ")]
    assert len(energy) == 1


def test_a_negative_energy_weight_is_refused(capsys):
    with pytest.raises(SystemExit) as e:
        main(["generate", "x.wav", "--out", "o", "--energy-weight", "-0.1"])
    assert e.value.code == 2
    assert "--energy-weight: expected a finite number >= 0, found '-0.1'" in capsys.readouterr().err
