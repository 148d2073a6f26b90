"""Stage 1 end to end: windows, exact output length for any duration, candidates, graph reuse."""
import numpy as np
import pytest

from mrdlib.data import aistpp
from mrdlib.errors import MrdError
from mrdlib.graph import GraphConfig, MotionGraph
from mrdlib.graph.stage1 import (
    Embedder,
    Stage1Config,
    beat_embedder,
    build_graph,
    load_or_build,
    music_windows,
    random_embedder,
    random_walk_motion,
    stage1,
)
from mrdlib.windows import tiling_bounds

LOOSE = GraphConfig(min_joints=12, pos_floor=0.12, vel_floor=1.2)
WINDOW = 20


@pytest.fixture(scope="module")
def motions(real_paths):
    return [aistpp.load_motion(p).resample(30) for p in real_paths]


@pytest.fixture(scope="module")
def graph(motions):
    return build_graph(motions, random_embedder(WINDOW), config=LOOSE)


def _features(n_frames, period=15, seed=0):
    f = np.random.default_rng(seed).random((n_frames, 35)).astype(np.float32)
    f[:, 34] = 0
    f[::period, 34] = 1
    return f


def test_tiling_bounds_tile_the_music():
    for n in (1, 19, 20, 21, 613):
        b = tiling_bounds(n, WINDOW)
        assert b[0, 0] == 0 and b[-1, 1] == n and (b[1:, 0] == b[:-1, 1]).all()
    beats = np.arange(7, 400, 13)
    b = tiling_bounds(400, 52, beats, 4)
    assert b[0, 0] == 0 and b[-1, 1] == 400 and (b[1:, 0] == b[:-1, 1]).all()
    assert set(b[1:, 0].tolist()) <= set(beats.tolist())
    with pytest.raises(MrdError, match="at least one"):
        tiling_bounds(0, WINDOW)


def test_music_windows_pad_the_short_last_window():
    f = _features(45)
    w = music_windows(f, WINDOW)
    assert w.features.shape == (3, WINDOW, 35) and list(w.lengths) == [20, 20, 5]
    np.testing.assert_array_equal(w.features[2, :5], f[40:])
    np.testing.assert_array_equal(w.features[2, 5:], np.repeat(f[-1:], 15, 0))


@pytest.mark.parametrize("n_frames", [1, 7, WINDOW - 1, WINDOW, WINDOW + 1, 30 * 41 + 13])
def test_output_covers_the_music_exactly(graph, n_frames):
    r = stage1(_features(n_frames), graph, random_embedder(WINDOW))
    assert len(r.motion_mg) == n_frames and r.motion_mg.fps == 30
    W = -(-n_frames // WINDOW)
    assert r.path.shape == (W,) and r.candidates.shape == (W, 4)
    assert (r.candidates[:, 0] == r.path).all()
    assert (r.clips == graph.nodes[r.path]).all()


def test_beam_search_and_determinism(graph):
    f = _features(30 * 20)
    a = stage1(f, graph, random_embedder(WINDOW), config=Stage1Config(search="beam"))
    b = stage1(f, graph, random_embedder(WINDOW), config=Stage1Config(search="beam"))
    np.testing.assert_array_equal(a.motion_mg.rotations, b.motion_mg.rotations)
    v = stage1(f, graph, random_embedder(WINDOW))
    assert v.cost <= a.cost + 1e-9                      # Viterbi is the exact minimum
    assert a.method == "beam" and v.method == "viterbi"


def test_tempo_change_with_beat_aligned_graph(motions):
    beats = [np.arange(0.0, m.duration, 0.5) for m in motions]         # 120 bpm dancers
    emb = beat_embedder(40)
    g = build_graph(motions, emb, config=LOOSE, clip_len=60, beats=beats)
    assert g.bank.segmentation == "beats"
    f = np.zeros((900, 35), np.float32)
    f[np.r_[np.arange(0, 450, 15), np.arange(450, 900, 10)], 34] = 1   # 120 bpm, then 180 bpm
    r = stage1(f, g, emb)
    assert len(r.motion_mg) == 900
    lengths = np.diff(r.windows, axis=1)[:, 0]
    assert lengths[:3].mean() > 1.3 * lengths[-3:].mean()             # windows follow the tempo


def test_graph_is_built_once_and_reused(motions, tmp_path, monkeypatch):
    path = tmp_path / "g"
    g1 = load_or_build(path, motions, random_embedder(WINDOW), config=LOOSE)
    import mrdlib.graph.stage1 as s1
    monkeypatch.setattr(s1, "build_graph", lambda *a, **k: pytest.fail("rebuilt"))
    g2 = load_or_build(path, motions, random_embedder(WINDOW), config=LOOSE)
    assert isinstance(g2, MotionGraph)
    np.testing.assert_array_equal(g1.nodes, g2.nodes)
    f = _features(100)
    np.testing.assert_array_equal(stage1(f, g1, random_embedder(WINDOW)).motion_mg.root,
                                  stage1(f, g2, random_embedder(WINDOW)).motion_mg.root)


def test_random_walk_baseline_length(graph):
    m = random_walk_motion(graph, 123, seed=1)
    assert len(m) == 123


def test_beat_embedder_prefers_slowing_on_the_beat():
    emb = beat_embedder(30)
    f = np.zeros((1, 30, 35), np.float32)
    f[0, [5, 20], 34] = 1
    from mrdlib.graph.stage1 import MusicWindows
    m = emb.music(MusicWindows(np.array([[0, 30]]), f))
    assert m.shape == (1, 30)
    assert np.argmax(m[0]) in (5, 20)


def test_errors(graph):
    with pytest.raises(MrdError, match=r"\(T, 35\)"):
        stage1(np.zeros((10, 3)), graph, random_embedder(WINDOW))
    with pytest.raises(MrdError, match="Embedder or a ContrastiveModel"):
        stage1(_features(10), graph, object())
    with pytest.raises(MrdError, match="search"):
        Stage1Config(search="greedy")
    assert isinstance(random_embedder(5), Embedder)


def test_candidate_motion_matches_the_path(graph):
    from mrdlib.graph.stage1 import candidate_motion
    f = _features(47)
    r = stage1(f, graph, random_embedder(WINDOW))
    cm = candidate_motion(r, graph)
    assert cm.shape == (47, 4, 151)
    first = graph.bank.clip_motion(int(r.clips[0])).to_vector()[:WINDOW]
    np.testing.assert_allclose(cm[:WINDOW, 0], first, atol=1e-6)


def test_candidates_are_cut_to_k_and_repeated_when_the_graph_has_fewer(graph):
    f = _features(47)
    r = stage1(f, graph, random_embedder(WINDOW))
    full = r.candidate_motion(graph)
    np.testing.assert_array_equal(r.candidate_motion(graph, 2), full[:, :2])
    with pytest.warns(UserWarning, match="found 4 candidate clips per window, the model takes 6"):
        six = r.candidate_motion(graph, 6)
    np.testing.assert_array_equal(six[:, 4:], full[:, :2])      # the ranking again, best first
    np.testing.assert_array_equal(six[:, :4], full)
