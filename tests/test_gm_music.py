"""The held-out GM music set: its truth (beats, downbeats, tempo map, dynamics) is what the MIDI
plays, the set covers what it promises, and renders are exact in length, deterministic, cached,
and sound like their truth (onsets on the beats, a quiet intro)."""
import io
import os
import wave

import numpy as np
import pretty_midi
import pytest

from mrdlib.data import gm_music as gm
from mrdlib.errors import MrdError

needs_synth = pytest.mark.skipif(
    not gm.synthesiser_available(),
    reason=f"no fluidsynth program or GM soundfont (install: {gm.APT_COMMAND})")


def readback(spec):
    """The song's MIDI as written to a file and read again."""
    return pretty_midi.PrettyMIDI(io.BytesIO(gm.midi_bytes(gm.build_midi(spec))))


def notes_of(pm, role):
    """(start times, velocities, pitches) of the instrument playing ``role``."""
    spec_roles = [i for i in pm.instruments if (role == "drums") == i.is_drum
                  and (role == "drums" or i.name.startswith(role + ":"))]
    assert len(spec_roles) == 1
    n = spec_roles[0].notes
    return (np.array([x.start for x in n]), np.array([x.velocity for x in n]),
            np.array([x.pitch for x in n]))


def beat_fraction(times, beats):
    """Where each time falls inside its beat, in [0, 1)."""
    i = np.searchsorted(beats, times + 1e-3, side="right") - 1     # MIDI ticks: us off
    period = np.diff(beats)
    period = np.append(period, period[-1])[i]               # the local beat period
    return (times - beats[i]) / period


# ------------------------------------------------------------------------------------------------
# Ground truth
# ------------------------------------------------------------------------------------------------


def test_constant_tempo_beats_are_60_over_bpm_from_zero():
    constant = [s for s in gm.GM_SONGS if not s.tempo_changes]
    assert len(constant) >= 8
    for s in constant:
        t = gm.ground_truth(s)
        assert t.beats_s[0] == 0.0
        np.testing.assert_allclose(np.diff(t.beats_s), 60.0 / s.bpm, rtol=0, atol=1e-9)
        expected = int(np.ceil((s.duration_s - gm.LAST_ONSET_S) * s.bpm / 60))
        assert t.beats_s.size == expected, s.name
        assert t.tempo_map == ((0.0, float(s.bpm)),)


def test_downbeats_are_every_meter_th_beat_and_the_midi_says_so():
    waltz = gm.song_spec("waltz_90_3-4")
    t = gm.ground_truth(waltz)
    assert waltz.meter == 3
    np.testing.assert_array_equal(t.downbeats_s, t.beats_s[::3])
    np.testing.assert_allclose(t.downbeats_s[1], 3 * 60 / 90)
    pm = readback(waltz)                  # the time signature event: pretty_midi finds 3/4 bars
    assert [(ts.numerator, ts.denominator) for ts in pm.time_signature_changes] == [(3, 4)]
    down = pm.get_downbeats()
    n = min(down.size, t.downbeats_s.size)
    assert n >= t.downbeats_s.size - 1
    np.testing.assert_allclose(down[:n], t.downbeats_s[:n], atol=1e-3)
    rock = gm.ground_truth(gm.song_spec("rock_120_4-4"))
    np.testing.assert_array_equal(rock.downbeats_s, rock.beats_s[::4])


def test_the_abrupt_tempo_change_happens_at_the_stated_time():
    s = gm.song_spec("tempo_change_96_132")
    t = gm.ground_truth(s)
    change_beat = 16 * 4                         # bar 16 of 4/4
    assert t.beats_s[change_beat] == pytest.approx(40.0, abs=1e-9)   # 64 beats of 0.625 s
    d = np.diff(t.beats_s)
    np.testing.assert_allclose(d[:change_beat], 60 / 96, atol=1e-9)
    np.testing.assert_allclose(d[change_beat:], 60 / 132, atol=1e-9)
    assert t.tempo_map == ((0.0, 96.0), (pytest.approx(40.0), 132.0))
    drums = [i for i in readback(s).instruments if i.is_drum][0]
    hats = np.array(sorted(n.start for n in drums.notes if n.pitch == gm.HAT))
    assert (hats > 40.1).sum() > 40                          # 8th hats on both sides ...
    assert sorted(set(np.round(beat_fraction(hats, t.beats_s), 3))) == [0.0, 0.5]  # ... straight
    times, tempi = readback(s).get_tempo_changes()     # the MIDI file's tempo events
    np.testing.assert_allclose(times, [0.0, 40.0], atol=1e-3)
    np.testing.assert_allclose(tempi, [96, 132], atol=1e-3)


def test_the_tempo_ramp_glides_beat_by_beat():
    s = gm.song_spec("tempo_ramp_80_140")
    t = gm.ground_truth(s)
    bpm = 60 / np.diff(t.beats_s)
    np.testing.assert_allclose(bpm[:32], 80)            # 8 bars at 80
    ramp = bpm[32:64]
    assert np.all(np.diff(ramp) > 0) and ramp[-1] == pytest.approx(140)
    np.testing.assert_allclose(np.diff(ramp), 60 / 32)  # equal steps
    np.testing.assert_allclose(bpm[64:], 140)
    assert len(t.tempo_map) == 33


def test_the_midi_plays_the_truth_of_every_song():
    for s in gm.GM_SONGS:
        t = gm.ground_truth(s)
        beats = readback(s).get_beats()
        n = min(beats.size, t.beats_s.size)
        assert n >= t.beats_s.size - 1, s.name
        # the file holds whole microseconds per beat: under 1 us of drift a beat
        np.testing.assert_allclose(beats[:n], t.beats_s[:n], atol=5e-4, err_msg=s.name)
        # and the notes follow the tempo map: a kick (or, without drums, a bass note) on
        # every downbeat, through tempo changes too
        pm = readback(s)
        if "drums" in dict(s.instrumentation):
            drums = [i for i in pm.instruments if i.is_drum][0]
            starts = np.array(sorted(n.start for n in drums.notes if n.pitch == gm.KICK))
        else:
            starts = notes_of(pm, "bass")[0]
        nearest = np.abs(starts[None, :] - t.downbeats_s[:, None]).min(axis=1)
        assert nearest.max() < 1e-3, s.name


def test_drum_onsets_fall_on_the_beats():
    s = gm.song_spec("rock_120_4-4")
    t = gm.ground_truth(s)
    pm = readback(s)
    drums = [i for i in pm.instruments if i.is_drum][0]
    kick = np.array(sorted(n.start for n in drums.notes if n.pitch == gm.KICK))
    snare = np.array(sorted(n.start for n in drums.notes if n.pitch == gm.SNARE))
    np.testing.assert_allclose(kick, t.beats_s[0::2], atol=1e-3)     # beats 1 and 3
    np.testing.assert_allclose(snare, t.beats_s[1::2], atol=1e-3)    # beats 2 and 4
    hats = np.array(sorted(n.start for n in drums.notes if n.pitch == gm.HAT))
    assert sorted(set(np.round(beat_fraction(hats, t.beats_s), 3))) == [0.0, 0.5]
    # a crash opens every 8-bar phrase, on its downbeat
    crash = np.array(sorted(n.start for n in drums.notes if n.pitch == gm.CRASH))
    np.testing.assert_allclose(crash, t.downbeats_s[::8], atol=1e-3)


def test_swing_puts_the_offbeat_eighth_at_two_thirds_of_the_beat():
    s = gm.song_spec("swing_jazz_150")
    t = gm.ground_truth(s)
    drums = [i for i in readback(s).instruments if i.is_drum][0]
    ride = np.array(sorted(n.start for n in drums.notes if n.pitch == gm.RIDE))
    frac = np.round(beat_fraction(ride, t.beats_s), 3)
    assert sorted(set(frac)) == [0.0, 0.667]
    assert np.mean(frac > 0) == pytest.approx(2 / 6, abs=0.02)        # "ding ding-a ding ding-a"
    starts, _, _ = notes_of(readback(s), "melody")
    off = beat_fraction(starts, t.beats_s)
    off = off[off > 0.01]
    assert off.size > 10 and np.allclose(off, 2 / 3, atol=1e-3)      # swung melody 8ths


def test_the_quiet_intro_is_quieter_than_the_chorus():
    s = gm.song_spec("pop_110_quiet_intro")
    t = gm.ground_truth(s)
    bar_s = 4 * 60 / 110
    np.testing.assert_allclose(t.levels[:24], 0.3)           # bars 0-5
    np.testing.assert_allclose(t.levels[48:], 1.0)           # bars 12-
    pm = readback(s)
    for role in ("drums", "bass", "chords", "melody"):
        start, vel, _ = notes_of(pm, role)
        intro, chorus = vel[start < 6 * bar_s], vel[start >= 12 * bar_s]
        assert intro.size and chorus.size
        assert intro.mean() < 0.45 * chorus.mean(), role


def test_syncopated_songs_accent_the_offbeats():
    s = gm.song_spec("chacha_116_syncopated")
    t = gm.ground_truth(s)
    start, vel, _ = notes_of(readback(s), "chords")          # piano montuno
    frac = np.round(beat_fraction(start, t.beats_s), 3)
    assert vel[frac == 0.5].mean() > 1.4 * vel[frac == 0.0].mean()
    f = gm.song_spec("funk_100_syncopated")
    ft = gm.ground_truth(f)
    drums = [i for i in readback(f).instruments if i.is_drum][0]
    kick = np.array(sorted(n.start for n in drums.notes if n.pitch == gm.KICK))
    kfrac = np.round(beat_fraction(kick, ft.beats_s), 3)
    assert np.mean(kfrac != 0) >= 0.5                         # most kicks off the beat


def test_the_set_covers_what_it_promises():
    songs = gm.GM_SONGS
    assert 10 <= len(songs) <= 14 and len({s.name for s in songs}) == len(songs)
    tempi = [b for s in songs for b in [s.bpm] + [c[1] for c in s.tempo_changes]]
    assert min(tempi) == 60 and max(tempi) == 180
    assert {s.meter for s in songs} == {3, 4}
    assert any(s.swing == pytest.approx(2 / 3) for s in songs)
    assert any(c[2] == 0 for s in songs for c in s.tempo_changes)        # abrupt change
    assert any(c[2] > 0 for s in songs for c in s.tempo_changes)         # gradual ramp
    no_drums = [s for s in songs if "drums" not in dict(s.instrumentation)]
    assert {s.style for s in no_drums} >= {"piano", "strings"}
    assert any(s.dynamics[0][1] <= 0.4 and max(lv for _, lv in s.dynamics) == 1.0
               for s in songs)                                          # quiet intro, loud chorus
    durations = sorted(s.duration_s for s in songs)
    assert durations[0] == 30 and durations[-1] == 240
    assert np.median(durations) <= 60
    for s in songs:                                     # every instrument is a real GM program
        for role, name in s.instrumentation:
            if role != "drums":
                pretty_midi.instrument_name_to_program(name)


def test_the_midi_is_deterministic_and_seeded():
    s = gm.song_spec("funk_100_syncopated")
    assert gm.midi_bytes(gm.build_midi(s)) == gm.midi_bytes(gm.build_midi(s))
    other = gm.GMSongSpec(**{**s.__dict__, "seed": s.seed + 100})
    assert gm.midi_bytes(gm.build_midi(other)) != gm.midi_bytes(gm.build_midi(s))
    assert other.digest() != s.digest()


def test_bad_specs_and_names_are_refused():
    with pytest.raises(MrdError, match="meter must be 3 or 4"):
        gm.GMSongSpec("x", 100, 5, 30, "rock", (("drums", "Standard Kit"),))
    with pytest.raises(MrdError, match="style"):
        gm.GMSongSpec("x", 100, 4, 30, "polka", (("drums", "Standard Kit"),))
    with pytest.raises(MrdError, match="waltz_90_3-4"):
        gm.heldout_music_set(names=["no_such_song"])


def test_missing_soundfont_is_a_clear_error(tmp_path, monkeypatch):
    missing = str(tmp_path / "nothing.sf2")
    monkeypatch.setenv("MRD_SOUNDFONT", missing)
    assert gm.soundfont_path() is None and not gm.synthesiser_available()
    with pytest.raises(gm.SynthesiserMissing) as e:
        gm.render_song(gm.song_spec("rock_120_4-4"), tmp_path / "out")
    assert missing in str(e.value) and gm.APT_COMMAND in str(e.value)
    assert not (tmp_path / "out").exists()
    monkeypatch.setenv("MRD_SOUNDFONT", "")
    monkeypatch.setattr(gm, "SOUNDFONT_DIR", str(tmp_path))
    monkeypatch.setattr(gm, "FLUIDSYNTH", "no-such-fluidsynth-program")
    with pytest.raises(gm.SynthesiserMissing, match="no-such-fluidsynth-program.*not on PATH"):
        gm.heldout_music_set(tmp_path / "out", names=["punk_180"])


def test_cli_lists_the_set(capsys):
    assert gm.main(["--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(gm.GM_SONGS)
    assert "96->132 BPM" in [x for x in lines if x.startswith("tempo_change_96_132")][0]


# ------------------------------------------------------------------------------------------------
# Rendering (fluidsynth)
# ------------------------------------------------------------------------------------------------

ROCK, QUIET = "rock_120_4-4", "pop_110_quiet_intro"


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    folder = tmp_path_factory.mktemp("gm")
    return {s.name: s for s in gm.heldout_music_set(folder, names=[ROCK, QUIET])}


def pcm(path):
    with wave.open(path) as w:
        assert (w.getframerate(), w.getnchannels(), w.getsampwidth()) == (gm.SR, 1, 2)
        return np.frombuffer(w.readframes(w.getnframes()), dtype="<i2").astype(np.float64)


@needs_synth
def test_render_has_the_spec_duration_and_a_normalised_peak(rendered):
    for name, song in rendered.items():
        y = pcm(song.path)
        assert y.size == round(song.spec.duration_s * gm.SR)          # release tail trimmed
        assert abs(y.size / gm.SR - song.duration_s) < 0.1
        assert np.abs(y).max() == round(gm.PEAK * 32767)
        assert os.path.exists(song.midi_path)
        np.testing.assert_array_equal(song.beats_s, gm.ground_truth(song.spec).beats_s)


@needs_synth
def test_renders_are_byte_identical_and_cached(rendered, tmp_path, monkeypatch):
    again = gm.render_song(gm.song_spec(ROCK), tmp_path)
    with open(again.path, "rb") as a, open(rendered[ROCK].path, "rb") as b:
        assert a.read() == b.read()
    calls = []
    real = gm._fluidsynth
    monkeypatch.setattr(gm, "_fluidsynth", lambda *a: calls.append(a) or real(*a))
    gm.render_song(gm.song_spec(ROCK), tmp_path)
    assert calls == []                                   # sidecar matches: not rendered again
    side = tmp_path / f"{ROCK}.json"
    side.write_text(side.read_text().replace('"sr": 22050', '"sr": 44100'))
    gm.render_song(gm.song_spec(ROCK), tmp_path)
    assert len(calls) == 1                               # stale sidecar: rendered again


@needs_synth
def test_rendered_onsets_are_strongest_on_the_beats(rendered):
    from mrdlib.audio import FEATURE_FPS, onset_envelope
    song = rendered[ROCK]
    env = onset_envelope(song.path, song.sr)

    def peak_after(times):                   # flux peaks within 2 frames after an onset
        i = np.round(np.asarray(times) * FEATURE_FPS).astype(int)
        return np.max([env[np.clip(i + d, 0, env.size - 1)] for d in (0, 1, 2)], axis=0)

    b = song.beats_s
    between = (b[:-1] + b[1:]) / 2                       # the off-beat 8ths: soft hi-hat only
    assert peak_after(b).mean() > 2 * peak_after(between).mean()


@needs_synth
def test_rendered_quiet_intro_has_lower_rms_than_the_chorus(rendered):
    song = rendered[QUIET]
    y = pcm(song.path)
    bar = 4 * 60 / song.spec.bpm
    rms = lambda a, b: np.sqrt(np.mean(y[int(a * gm.SR):int(b * gm.SR)] ** 2))
    intro, verse, chorus = rms(0, 6 * bar), rms(6 * bar, 12 * bar), rms(12 * bar, 44.0)
    assert intro < 0.5 * verse and verse < 0.7 * chorus
