"""The retrieved candidates inform stage 2: held-out reconstruction error by candidate setting
(``mrdlib.diffusion.diagnostics``), and the training candidates' exclusion rule."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from mrdlib.diffusion.diagnostics import CANDIDATE_SETTINGS, other_song_rows
from mrdlib.errors import DataError


def test_other_song_rows_never_pairs_a_window_with_its_own_song():
    song = np.array([0, 0, 0, 1, 2, 2, 2, 2, 3])           # asymmetric: one song holds 4 of 9
    for seed in range(20):
        rows = other_song_rows(song, seed)
        assert rows.shape == (9,) and (song[rows] != song).all()
    assert (other_song_rows(song, 3) == other_song_rows(song, 3)).all()
    with pytest.raises(DataError, match="at least two songs, found one"):
        other_song_rows(np.zeros(5, int))


@pytest.fixture(scope="module")
def course():
    """The shipped course models and the course world's validation windows (both dancers of
    each song) with candidates retrieved from the training windows, as stage 1 finds them for
    held-out music at test time."""
    from mrdlib import profiles
    from mrdlib.course import zoo
    from mrdlib.data.windows import paired_windows
    from mrdlib.diffusion.data import training_data
    prof = profiles.resolve("tiny")
    cm = zoo.contrastive(prof)
    model = zoo.diffusion(prof, contrastive_model=cm)
    val = paired_windows(zoo.course_world(prof).split("val"), prof.contrastive.window_s,
                         prof.contrastive.window_s)
    data, *_ = training_data(val, cm, model.cfg.fusion.n_candidates,
                             normalizer=model.normalizer, bank=zoo.contrastive_data(prof).train)
    return cm, model, data, val


def test_the_exclusion_rules_keep_out_the_own_song_or_only_the_own_dance(course):
    """"song" (the training rule): no candidate from the window's own music; "dance": never the
    window's own dance, and then mostly the other dancer of the same music."""
    from mrdlib.contrastive import embed_motion, retrieve
    from mrdlib.diffusion.data import CANDIDATE_EXCLUSION, contrastive_music_embedder
    cm, _, _, val = course
    assert CANDIDATE_EXCLUSION == "song"
    seq, song = np.asarray(val.seq), np.asarray(val.music_id)
    emb = contrastive_music_embedder(cm)(np.asarray(val.music, np.float32))
    bank = embed_motion(cm, np.asarray(val.motion, np.float32))
    by_song, _ = retrieve(emb, bank, 3, exclude=(song, song))
    by_dance, _ = retrieve(emb, bank, 3, exclude=(seq, seq))
    assert not (song[by_song] == song[:, None]).any()
    assert not (seq[by_dance] == seq[:, None]).any()
    assert (song[by_dance[:, 0]] == song).mean() > 0.5


def test_matched_conditions_beat_another_songs_on_held_out_windows(course):
    """The model reconstructs held-out windows better with their own four conditions than with
    another song's, at every noise level; with another song's candidates alone, worse once the
    motion is mostly noise (it reads their content)."""
    from mrdlib.diffusion.diagnostics import reconstruction_errors
    _, model, data, val = course
    levels = [3, 100, 999]
    song = np.asarray(val.music_id)
    err = reconstruction_errors(model, data, levels, song=song, seed=0)
    assert set(err) == set(CANDIDATE_SETTINGS)
    # measured: 0.51, 0.90 and 0.60 of another song's error at t = 3, 100, 999
    for j, limit in enumerate((0.7, 0.95, 0.7)):
        assert err["matched"][j] < limit * err["mismatched_all"][j], (levels[j], err)
    assert err["matched"][-1] < 0.95 * err["mismatched"][-1], err
    again = reconstruction_errors(model, data, levels, song=song, seed=0)
    np.testing.assert_allclose(again["matched"], err["matched"], rtol=1e-6)


def test_reconstruction_errors_checks_its_inputs(course):
    from mrdlib.diffusion.diagnostics import reconstruction_errors
    from mrdlib.diffusion.train import TrainingData
    _, model, data, val = course
    song = np.asarray(val.music_id)
    with pytest.raises(DataError, match=r"noise_levels: expected steps in \[0, 999\]"):
        reconstruction_errors(model, data, [1000], song=song)
    with pytest.raises(DataError, match="one song id per window"):
        reconstruction_errors(model, data, [5], song=song[:-1])
    bare = TrainingData(data.motion, data.music, data.beats, None, data.music_emb)
    with pytest.raises(DataError, match="found none"):
        reconstruction_errors(model, bare, [5], song=song)
    one = TrainingData(data.motion[:2], data.music[:2], data.beats[:2], data.candidates[:2],
                       data.music_emb[:2])
    exact = reconstruction_errors(model, one, [0], song=np.array([0, 1]))
    x0 = one.motion
    c = model.condition(one.conds(torch.arange(2)),
                        {k: torch.zeros(2, dtype=torch.bool) for k in
                         ("music", "beats", "candidates", "music_emb")})
    gen = torch.Generator().manual_seed(0)
    tt = torch.zeros(2, dtype=torch.long)
    x_t = model.schedule.q_sample(x0, tt, torch.randn(x0.shape, generator=gen))
    with torch.no_grad():
        want = float(((model.predict_x0(x_t, tt, c.memory, c.film) - x0) ** 2).mean())
    assert exact["matched"][0] == pytest.approx(want, rel=1e-6)
    # "none": the same x_t, the candidates (only they) replaced by their learned null
    only_candidates = {k: torch.full((2,), k == "candidates") for k in
                       ("music", "beats", "candidates", "music_emb")}
    c_none = model.condition(one.conds(torch.arange(2)), only_candidates)
    with torch.no_grad():
        want_none = float(((model.predict_x0(x_t, tt, c_none.memory, c_none.film) - x0) ** 2)
                          .mean())
    assert exact["none"][0] == pytest.approx(want_none, rel=1e-6)
    assert exact["none"][0] != pytest.approx(want, rel=1e-9)   # nulling them changes x0_hat


def test_training_data_names_an_unknown_exclusion_rule(course):
    from mrdlib.diffusion.data import training_data
    cm, model, _, val = course
    with pytest.raises(DataError, match=r"exclude: expected one of \('song', 'dance'\), found "
                                        r"'take'"):
        training_data(val, cm, 3, normalizer=model.normalizer, exclude="take")
