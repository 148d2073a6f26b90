"""mrdlib.beat_phase: the kick drum's low-band onsets move beats locked onto the off-beats."""
import numpy as np
import pytest

import mrdlib.beat_phase as bp
from mrdlib.beat_phase import PHASE_FLIP_RATIO, fix_phase, kick_onsets, offbeat_ratio
from mrdlib.errors import DataError
from mrdlib.music import Music

SR = 22050
BEAT = 0.5                                   # 120 BPM


def _song(seconds=12.0, kick_at=0.0, hat_gain=1.0):
    """Kicks (55 Hz bursts) every BEAT s from ``kick_at``; loud hi-hats (noise above 5 kHz, whose
    onsets dominate a full-band envelope) on the off-beats."""
    rng = np.random.default_rng(0)
    t = np.arange(int(seconds * SR)) / SR
    y = np.zeros_like(t)
    for k in np.arange(kick_at, seconds - 0.2, BEAT):
        m = (t >= k) & (t < k + 0.12)
        y[m] += 0.8 * np.sin(2 * np.pi * 55 * (t[m] - k)) * np.exp(-(t[m] - k) * 25)
    hat = np.diff(rng.standard_normal(len(t) + 1))               # high-passed noise
    for k in np.arange(kick_at + BEAT / 2, seconds - 0.2, BEAT):
        m = (t >= k) & (t < k + 0.05)
        y[m] += hat_gain * 0.5 * hat[m] * np.exp(-(t[m] - k) * 60)
    return y.astype(np.float32)


def test_kick_onsets_see_the_kick_and_not_the_hats():
    y = _song()
    e = kick_onsets(y, SR)
    assert len(e) == int(len(y) / SR * 30)
    kicks = np.round(np.arange(0, 11.8, BEAT) * 30).astype(int)
    hats = np.round(np.arange(BEAT / 2, 11.8, BEAT) * 30).astype(int)
    near = lambda f: np.array([e[max(i - 1, 0):i + 2].max() for i in f])   # noqa: E731
    assert near(kicks[1:]).min() > 5 * max(near(hats).max(), 1e-6)


def test_kick_onsets_equal_across_block_boundaries(monkeypatch):
    y = _song(6.0)
    y = y / np.abs(y).max()                     # inside full scale, so int16 does not clip
    whole = kick_onsets(y, SR)
    monkeypatch.setattr(bp, "BLOCK_FRAMES", 7)
    np.testing.assert_array_equal(kick_onsets(y, SR), whole)
    pcm = np.round(y * 32768).clip(-32768, 32767).astype(np.int16)     # read as k / 32768
    np.testing.assert_allclose(kick_onsets(pcm, SR), whole, atol=0.05)


def test_offbeat_ratio_is_midpoints_over_beats():
    e = np.zeros(100)
    e[[10, 30, 50]] = 1.0                       # on the beats
    e[[20, 40]] = 3.0                           # on the midpoints
    assert offbeat_ratio(np.array([10, 30, 50]) / 30, e) == pytest.approx(3.0)
    assert offbeat_ratio(np.array([10]) / 30, e) == 0.0


def test_fix_phase_moves_offbeat_locked_beats_to_the_kicks():
    y = _song()
    e = kick_onsets(y, SR)
    on = np.arange(0, 11.8, BEAT)
    off = on + BEAT / 2                          # a tracker locked onto the hats
    moved, rho = fix_phase(off, e)
    assert rho > PHASE_FLIP_RATIO
    np.testing.assert_allclose(moved[:-1], on[1:len(moved)], atol=1e-9)
    kept, rho_on = fix_phase(on, e)
    assert rho_on < 1 / PHASE_FLIP_RATIO and kept is not None
    np.testing.assert_array_equal(kept, on)
    assert (moved < len(e) / 30).all()


def test_a_ratio_below_the_bar_moves_nothing():
    e = np.zeros(100)
    e[[10, 30, 50]] = 1.0
    e[[20, 40]] = PHASE_FLIP_RATIO              # exactly at the bar: left as tracked
    b = np.array([10, 30, 50]) / 30
    np.testing.assert_array_equal(fix_phase(b, e)[0], b)
    e[[20, 40]] = PHASE_FLIP_RATIO * 1.01
    np.testing.assert_allclose(fix_phase(b, e)[0], np.array([20, 40, 60]) / 30)   # + a half period


def test_the_documented_bar_moves_house_and_keeps_punk_and_cha_cha():
    """docs/REAL_MUSIC.md: rho 2.04 (house) moves the beats, 1.44 (punk) and 1.20 (cha-cha) do
    not."""
    b = np.array([10, 30, 50]) / 30
    for rho, moves in ((2.04, True), (1.44, False), (1.20, False)):
        e = np.zeros(100)
        e[[10, 30, 50]] = 1.0
        e[[20, 40]] = rho
        assert fix_phase(b, e)[1] == pytest.approx(rho)
        assert (not np.array_equal(fix_phase(b, e)[0], b)) is moves, rho


def test_kick_onsets_add_up_to_the_rise_of_the_low_band_level():
    """Silence, then a steady 60 Hz sine of amplitude A from 1 s: the onsets (the clipped rise of
    log1p(1e3 P), P the band power of a Hann-windowed frame over n_fft) sum to the whole rise,
    and by Parseval (the positive half of the spectrum holds half the energy) P = A^2 sum(w^2) / 4
    for a sine inside the band."""
    A = 0.3
    t = np.arange(3 * SR) / SR
    y = np.where(t >= 1.0, A * np.sin(2 * np.pi * 60.0 * t), 0.0)
    e = kick_onsets(y, SR)
    n_fft = int(2 ** np.ceil(np.log2(SR * bp.WINDOW_S)))
    power = A ** 2 * (np.hanning(n_fft) ** 2).sum() / 4
    assert e.sum() == pytest.approx(np.log1p(1e3 * power), rel=0.03)
    assert e[:25].max() == 0.0 and e[35:].max() < 1e-3 * e.max()    # only around the attack


def test_music_dance_beats_follow_the_kick_and_features_only_skip_the_check():
    m = Music.load(_song(16.0, hat_gain=3.0), SR)
    beats = m.dance_beats("dynamic")
    from mrdlib.beats import TRACKER_LAG_S
    phase = np.mod(beats[2:-2] + TRACKER_LAG_S + BEAT / 4, BEAT) - BEAT / 4
    assert np.abs(np.median(phase)) < 0.05, phase
    bare = Music.from_features(m.features).dance_beats("dynamic")     # no audio: as tracked
    assert "offbeat_ratio" in m._derived and len(bare) > 0


@pytest.mark.parametrize("bad", [np.zeros((4, 2)), np.array([0.0, np.nan] * 2000)])
def test_bad_samples_are_named(bad):
    with pytest.raises(DataError, match="kick_onsets samples"):
        kick_onsets(bad, SR)
