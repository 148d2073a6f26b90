"""mrdlib.pulse: an onset envelope that repeats one beat later has a pulse; a tone, noise and
clicks at random times do not. Values on hand-made envelopes, and the GM songs with the weakest
pulse of the held-out set."""
import numpy as np
import pytest

from mrdlib.data import gm_music as gm
from mrdlib.errors import DataError
from mrdlib.music import Music
from mrdlib.pulse import TEMPO_RANGE_BPM, WEAK_PULSE, pulse_clarity

FPS = 30.0


def by_hand(o, fps=FPS):
    """The docstring's formula, one lag at a time."""
    o = np.asarray(o, np.float64) - np.mean(o)
    T = len(o)
    lo = int(round(60 / TEMPO_RANGE_BPM[1] * fps))
    hi = min(int(round(60 / TEMPO_RANGE_BPM[0] * fps)), T // 2)
    energy = np.dot(o, o) / T
    return max(np.dot(o[:T - lag], o[lag:]) / (T - lag) for lag in range(lo, hi + 1)) / energy


def test_an_impulse_every_beat_repeats_fully():
    o = np.zeros(900)
    o[::15] = 1.0                                    # 120 BPM at 30 fps
    assert pulse_clarity(o) == pytest.approx(1.0, abs=1e-9)


def test_the_value_is_the_formula_of_the_docstring():
    rng = np.random.default_rng(3)
    for o in (rng.random(600), np.abs(np.sin(np.arange(700) / 5.0)) + 0.3 * rng.random(700)):
        assert pulse_clarity(o) == pytest.approx(by_hand(o), abs=1e-9)


def test_only_lags_of_30_to_200_bpm_count():
    fast = np.zeros(900)
    fast[::6] = 1.0                                   # 300 BPM: seen again at 150 BPM (12 frames)
    assert pulse_clarity(fast) == pytest.approx(1.0, abs=1e-9)
    slow = np.zeros(1800)
    slow[::90] = 1.0                                  # 20 BPM: no lag of 9 to 60 frames repeats it
    assert pulse_clarity(slow) < 0.0
    assert pulse_clarity(slow, fps=60.0) == pytest.approx(1.0, abs=1e-9)   # 40 BPM at 60 fps
    edge = np.zeros(1800)
    edge[::60] = 1.0                                  # exactly 30 BPM: the last lag searched
    assert pulse_clarity(edge) == pytest.approx(1.0, abs=1e-9)


def test_the_shortest_lag_is_a_beat_at_200_bpm():
    """An AR(1) envelope (coefficient 0.8) correlates 0.8^l at lag l: the clarity is its value at
    the shortest lag searched, 9 frames (0.3 s) at 30 fps."""
    rng = np.random.default_rng(1)
    o = np.zeros(200_000)
    noise = rng.standard_normal(len(o))
    for t in range(1, len(o)):
        o[t] = 0.8 * o[t - 1] + noise[t]
    assert pulse_clarity(o) == pytest.approx(0.8 ** 9, abs=0.02)


def test_a_short_envelope_searches_lags_up_to_half_its_length():
    for T in (100, 200, 121):                         # lags up to 50, then the full 60
        o = np.random.default_rng(T).random(T)
        assert pulse_clarity(o) == pytest.approx(by_hand(o), abs=1e-9)


def test_noise_has_no_clear_pulse_and_degenerate_envelopes_score_0():
    assert pulse_clarity(np.random.default_rng(0).random(900)) < WEAK_PULSE
    assert pulse_clarity(np.full(900, 0.7)) == 0.0
    assert pulse_clarity(np.zeros(900)) == 0.0
    assert pulse_clarity(np.arange(10.0)) == 0.0      # under two lags of the fastest tempo


@pytest.mark.parametrize("bad", [np.array([1.0, np.nan, 2.0]), np.zeros((4, 4))])
def test_bad_envelopes_are_named(bad):
    with pytest.raises(DataError, match="onset_envelope"):
        pulse_clarity(bad)
    with pytest.raises(DataError, match="pulse_clarity fps"):
        pulse_clarity(np.zeros(100), fps=0)


@pytest.mark.skipif(not gm.synthesiser_available(),
                    reason=f"no fluidsynth program or GM soundfont (install: {gm.APT_COMMAND})")
def test_the_weakest_gm_pulses_stay_above_the_bar():
    """The tempo ramp (0.48), the strings (0.61) and the solo piano (0.92) of the held-out set."""
    for song in gm.heldout_music_set(names=["tempo_ramp_80_140", "strings_60_3-4",
                                            "piano_solo_72"]):
        clarity = pulse_clarity(Music.load(song.path).features[:, 0])
        assert clarity > WEAK_PULSE + 0.2, (song.name, clarity)
