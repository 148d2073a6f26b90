"""The synthetic dance world: shapes, determinism, shared latents, realism invariants."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import gaussian_filter1d
from scipy.signal import argrelextrema

from mrdlib.data import aistpp, synth
from mrdlib.data import synth_dance as sd
from mrdlib.errors import DataError
from mrdlib.motion import Motion

FPS = 30


def kinematic_beats(joints, fps):
    """Bailando's motion beats: strict local minima of the smoothed mean joint speed, seconds."""
    speed = np.linalg.norm(np.diff(joints, axis=0), axis=-1).mean(1)
    speed = gaussian_filter1d(speed, fps / 12)
    return argrelextrema(speed, np.less)[0] / fps


def bas(joints, beats_s, fps):
    mb = kinematic_beats(joints, fps)
    d = np.abs(np.asarray(beats_s)[:, None] - mb[None]).min(1)
    return float(np.exp(-d ** 2 / (2 * 0.05 ** 2)).mean())


@pytest.fixture(scope="module")
def songs():
    return {s: synth.make_song(s, 12.0, 3, fps=FPS) for s in synth.STYLES}


def test_styles_are_aistpp_genre_codes():
    assert len(synth.STYLES) >= 4 and len(set(synth.STYLES)) == len(synth.STYLES)
    assert set(synth.STYLES) <= {"BR", "PO", "LO", "MH", "LH", "HO", "WA", "KR", "JS", "JB"}


def test_song_shapes_and_latents(songs):
    for style, s in songs.items():
        assert s.audio.dtype == np.float32 and s.audio.shape == (round(12.0 * 22050),)
        assert np.isfinite(s.audio).all() and np.abs(s.audio).max() <= 1.0
        assert np.abs(s.audio).max() > 0.5                        # not silent
        assert isinstance(s.motion, Motion) and len(s.motion) == 12 * FPS and s.motion.fps == FPS
        lat = s.latents
        assert lat["style"] == style == s.style
        for key in ("tempo_bpm", "beat_times", "bar_energy", "moves", "sections", "dancer",
                    "section_type", "contacts", "key_times"):
            assert key in lat, key
        assert 80 <= lat["tempo_bpm"] <= 140
        bt = lat["beat_times"]
        assert bt.min() >= 0 and bt.max() < 12.0
        np.testing.assert_allclose(np.diff(bt), 60.0 / lat["tempo_bpm"], rtol=1e-9)
        assert len(lat["moves"]) == len(lat["bar_energy"]) == len(lat["section_type"])
        assert lat["contacts"].shape == (len(s.motion), 2)


def test_deterministic_for_a_seed():
    a = synth.make_song("HO", 4.0, 11, fps=FPS)
    b = synth.make_song("HO", 4.0, 11, fps=FPS)
    assert a.audio.tobytes() == b.audio.tobytes()
    assert a.motion.rotations.tobytes() == b.motion.rotations.tobytes()
    assert a.motion.root.tobytes() == b.motion.root.tobytes()
    c = synth.make_song("HO", 4.0, 12, fps=FPS)
    assert a.audio.tobytes() != c.audio.tobytes()
    assert not np.allclose(a.motion.rotations, c.motion.rotations)


def test_tempo_argument_and_any_length():
    s = synth.make_song("JS", 0.5, 0, tempo_bpm=90.0, fps=FPS)
    assert s.tempo_bpm == pytest.approx(90.0) and len(s.motion) == 15
    assert len(s.audio) == round(0.5 * 22050)


def test_dancers_vary_the_dance_not_the_music():
    a = synth.make_song("LO", 6.0, 5, fps=FPS, dancer=1)
    b = synth.make_song("LO", 6.0, 5, fps=FPS, dancer=2)
    assert a.audio.tobytes() == b.audio.tobytes()
    assert np.abs(a.motion.rotations - b.motion.rotations).mean() > 0.01
    assert sd.Dancer.sample(7).summary() == sd.Dancer.sample(7).summary()
    assert sd.Dancer.sample(7).summary() != sd.Dancer.sample(8).summary()


def test_kinematic_beats_fall_on_musical_beats(songs):
    # phase locking: the ground-truth dance scores high against its own beats, and low against a
    # grid shifted by a quarter beat (so the score is about the phase, not motion-beat density)
    scores, shifted = [], []
    for s in songs.values():
        j = s.motion.joints()
        scores.append(bas(j, s.beat_times, FPS))
        shifted.append(bas(j, s.beat_times + s.latents["beat_period"] / 4, FPS))
    assert np.mean(scores) >= 0.5
    assert np.mean(scores) > np.mean(shifted) + 0.25


def test_dance_tempo_equals_music_tempo(songs):
    # motion beats sit on the beat grid (or its off-beats): their phase in half-beat units clusters
    for s in songs.values():
        p = s.latents["beat_period"]
        mb = kinematic_beats(s.motion.joints(), FPS)
        phase = 2 * np.pi * ((mb - s.beat_times[0]) / (p / 2))
        resultant = np.abs(np.exp(1j * phase).mean())
        assert resultant > 0.5, (s.style, resultant)   # uniform phases: about 1 / sqrt(n) ~ 0.2


def test_energy_scales_the_moves():
    style, dancer = sd.DANCE_STYLES["HO"], sd.Dancer.sample(3)
    n_bars = 6
    choreo = sd.Choreography(np.zeros(n_bars, int), np.zeros(n_bars, bool))
    bar_start = 0.5 * 4 * np.arange(n_bars)
    speeds = []
    for e in (0.2, 0.9):
        track = sd.build_keys(style, dancer, choreo, bar_start, 0.5, np.full(n_bars, e),
                              np.random.default_rng(0))
        m, _ = sd.render_dance(track, 300, FPS)
        speeds.append(np.linalg.norm(np.diff(m.joints(), axis=0), axis=-1).mean())
    assert speeds[1] > 1.3 * speeds[0]


def test_moves_and_music_change_at_phrase_boundaries(songs):
    for s in songs.values():
        lat = s.latents
        starts = set(lat["sections"].tolist())
        assert 0 in starts and len(starts) >= 2
        base = [m.rstrip("~") for m in lat["moves"]]
        for b in range(1, len(base)):
            if b not in starts:
                assert base[b] == base[b - 1]
                assert lat["section_type"][b] == lat["section_type"][b - 1]
        lengths = np.diff(sorted(starts) + [len(base)])
        assert set(lengths[:-1].tolist()) <= {2, 4}


def test_feet_on_the_floor_and_planted_feet_do_not_slide(songs):
    for s in songs.values():
        j = s.motion.joints()
        feet = j[:, [7, 8, 10, 11], 1]
        np.testing.assert_allclose(feet.min(1), 0.0, atol=1e-9)   # lowest foot joint on the floor
        assert j[..., 1].min() > -1e-6                             # nothing below the floor
        c = s.latents["contacts"]
        both = c[:-1] & c[1:]
        v = np.linalg.norm(np.diff(j[:, [7, 8]][..., [0, 2]], axis=0), axis=-1) * FPS
        planted_v = np.concatenate([v[both[:, 0], 0], v[both[:, 1], 1]])
        assert np.percentile(planted_v, 99) < 0.01               # m/s
        assert planted_v.max() < 0.15                             # EDGE's contact threshold is 0.3
        assert c.mean() < 0.95                                    # feet do lift


def test_plausible_joint_ranges_and_smoothness(songs):
    for s in songs.values():
        j = s.motion.joints()
        # knee bend from the joint positions: angle between thigh and shin in [0, 150] degrees
        for hip, knee, ankle in ((1, 4, 7), (2, 5, 8)):
            thigh, shin = j[:, knee] - j[:, hip], j[:, ankle] - j[:, knee]
            cos = ((thigh * shin).sum(-1) / np.linalg.norm(thigh, axis=-1)
                   / np.linalg.norm(shin, axis=-1))
            bend = np.degrees(np.arccos(np.clip(cos, -1, 1)))
            assert bend.max() < 150, (s.style, bend.max())
        # head above the pelvis, pelvis 0.5-1.1 m above the floor: the dancer stands
        assert (j[:, 15, 1] > j[:, 0, 1]).all()
        assert 0.5 < j[:, 0, 1].min() and j[:, 0, 1].max() < 1.1
        # no jitter: joint acceleration below 400 m/s^2 (real AIST++ peaks reach ~500)
        acc = np.linalg.norm(np.diff(j, 2, axis=0), axis=-1) * FPS ** 2
        assert acc.max() < 400, (s.style, acc.max())
        # the root travels with the steps but stays on stage
        assert np.ptp(s.motion.root[:, [0, 2]], axis=0).max() < 3.0


def test_statistics_comparable_to_aistpp(songs):
    speeds = [np.linalg.norm(np.diff(s.motion.joints(), axis=0), axis=-1).mean() * FPS
              for s in songs.values()]
    # real AIST++ samples: 0.35 - 1.7 m/s per sequence, about 1.1 on average
    assert 0.55 < np.mean(speeds) < 2.2


def test_make_dataset_splits_by_song():
    ds = synth.make_dataset(12, 2.0, 0, dancers_per_song=2)
    assert len(ds) == 24 and len(list(ds)) == 24
    parts = {name: ds.split(name) for name in synth.SPLITS}
    assert sum(len(p) for p in parts.values()) == len(ds)
    songs = {name: {it.latents["song"] for it in p} for name, p in parts.items()}
    assert not songs["train"] & songs["val"] and not songs["train"] & songs["test"]
    assert not songs["val"] & songs["test"]
    assert all(len(p) > 0 for p in parts.values())
    assert {it.style for it in parts["test"]} == set(synth.STYLES)
    for it in ds:
        assert aistpp.SEQ_PATTERN.match(it.name), it.name
        assert aistpp.parse_name(it.name)["genre"] == it.style
    # the dancers of one song share its audio array; different dancers, different dances
    first, second = ds[0], ds[1]
    assert first.latents["song"] == second.latents["song"] and first.audio is second.audio
    assert first.name != second.name
    again = synth.make_dataset(12, 2.0, 0, dancers_per_song=2)
    assert [it.name for it in again] == [it.name for it in ds]
    assert again[5].motion.rotations.tobytes() == ds[5].motion.rotations.tobytes()


def test_style_is_visible_in_both_modalities(songs):
    # different styles differ in sound (spectrum) and in the move vocabulary (pose statistics)
    specs = {k: np.abs(np.fft.rfft(s.audio[:2 ** 16])) for k, s in songs.items()}
    poses = {k: s.motion.rotations.std(0).ravel() for k, s in songs.items()}
    keys = list(songs)
    for a in range(len(keys)):
        for b in range(a + 1, len(keys)):
            sa, sb = specs[keys[a]], specs[keys[b]]
            assert np.corrcoef(sa, sb)[0, 1] < 0.95
            assert np.abs(poses[keys[a]] - poses[keys[b]]).mean() > 0.01


def test_errors_name_the_argument():
    with pytest.raises(DataError, match="style"):
        synth.make_song("XX", 2.0, 0)
    with pytest.raises(DataError, match="seconds"):
        synth.make_song("BR", 0.0, 0)
    with pytest.raises(DataError, match="dancer"):
        synth.make_song("BR", 1.0, 0, dancer="nobody")
    with pytest.raises(DataError, match="split"):
        synth.make_dataset(4, 1.0, 0, dancers_per_song=1).split("dev")
    with pytest.raises(DataError, match="n_songs"):
        synth.make_dataset(0, 1.0, 0)


@settings(max_examples=8, deadline=None)
@given(style=st.sampled_from(synth.STYLES), seed=st.integers(0, 10 ** 6),
       seconds=st.floats(1.0, 5.0), fps=st.sampled_from([30, 60]))
def test_invariants_for_any_seed(style, seed, seconds, fps):
    s = synth.make_song(style, seconds, seed, fps=fps, sr=8000)
    assert len(s.motion) == round(seconds * fps) and len(s.audio) == round(seconds * 8000)
    assert np.isfinite(s.audio).all() and np.abs(s.audio).max() <= 1.0
    j = s.motion.joints()
    assert np.isfinite(j).all()
    np.testing.assert_allclose(j[:, [7, 8, 10, 11], 1].min(1), 0.0, atol=1e-9)
    lo, hi = synth.sm.MUSIC_STYLES[style].tempo_range
    assert lo <= s.tempo_bpm <= hi
