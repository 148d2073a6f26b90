"""Motion graph: clip bank, Algorithm 1 (vectorised == literal), pruning, save/load, search."""
import itertools

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrdlib import rotations as rot
from mrdlib.data import aistpp
from mrdlib.errors import DataError, MrdError
from mrdlib.graph import (
    ClipBank,
    Edges,
    GraphConfig,
    MotionGraph,
    algorithm1_pair,
    beam_search,
    build_edges,
    emission_matrix,
    largest_scc,
    pair_loop_edges,
    path_cost,
    random_walk,
    top_k_candidates,
    transition_costs,
    viterbi,
)
from mrdlib.graph.bank import heading_normalised_features
from mrdlib.graph.prune import induced_edges
from mrdlib.motion import Motion

LOOSE = GraphConfig(min_joints=12, pos_floor=0.12, vel_floor=1.2)


@pytest.fixture(scope="module")
def real_motions(real_paths):
    return [aistpp.load_motion(p).resample(30) for p in real_paths[:3]]


@pytest.fixture(scope="module")
def bank(real_motions):
    return ClipBank.from_motions(real_motions, clip_len=12)


# ---- bank ---------------------------------------------------------------------------------------

def test_bank_shapes_and_natural_successor(bank, real_motions):
    n = sum(len(m) // 12 for m in real_motions)
    assert len(bank) == n
    assert bank.head_pos.shape == (n, 24, 3) and bank.tail_pos.shape == (n, 8, 24, 3)
    assert (bank.lengths == 12).all()
    succ = bank.natural_successor()
    has = succ >= 0
    assert (bank.take[succ[has]] == bank.take[has]).all()
    assert (bank.start[succ[has]] == bank.stop[has]).all()
    assert (~has).sum() == len(real_motions)          # the last clip of each take


def test_features_are_heading_and_position_invariant(real_motions):
    m = real_motions[0].crop(0, 40)
    pos, vel = heading_normalised_features(m)
    turn = rot.yaw_matrix(np.float64(1.1))
    r = m.rotations.copy()
    r[:, 0] = rot.matrix_to_axis_angle(turn @ rot.axis_angle_to_matrix(r[:, 0]))
    moved = Motion(r, m.root @ turn.T + np.array([3.0, 0.0, -2.0]), m.fps)
    pos2, vel2 = heading_normalised_features(moved)
    np.testing.assert_allclose(pos2, pos, atol=1e-9)
    np.testing.assert_allclose(vel2, vel, atol=1e-9)


def test_beat_aligned_clips(real_motions):
    beats = [np.arange(0.0, m.duration, 0.5) for m in real_motions]
    b = ClipBank.from_motions(real_motions, clip_len=60, beats=beats, beats_per_clip=4)
    assert b.segmentation == "beats" and (b.lengths == 60).all()
    vec = b.clip_vectors([0, 1], length=30)
    assert vec.shape == (2, 30, 151)


def test_bank_errors(real_motions):
    with pytest.raises(DataError, match="clip_len"):
        ClipBank.from_motions(real_motions, clip_len=1)
    with pytest.raises(DataError, match="no clip"):
        ClipBank.from_motions([real_motions[0].crop(0, 5)], clip_len=30)


# ---- Algorithm 1 --------------------------------------------------------------------------------

def test_vectorised_edges_equal_literal_pair_loop(bank):
    for config in (LOOSE, GraphConfig(), GraphConfig(n_mean=2, min_joints=20, chunk=7)):
        e = build_edges(bank, config)
        syn = set(zip(e.src[~e.natural].tolist(), e.dst[~e.natural].tolist()))
        succ = bank.natural_successor()
        loop = {(i, j) for i, j in pair_loop_edges(bank, config) if succ[i] != j}
        assert syn == loop
    assert len(syn) > 0 or len(loop) == 0
    e = build_edges(bank, LOOSE)
    assert (~e.natural).sum() > 20                    # the loose config does find transitions


def test_edge_rules(real_motions):
    b = ClipBank.from_motions(real_motions, clip_len=12, stride=4)   # overlapping windows
    e = build_edges(b, LOOSE)
    assert not (e.src == e.dst).any()
    same = b.take[e.src] == b.take[e.dst]
    overlap = (b.start[e.dst] < b.stop[e.src]) & (b.start[e.src] < b.stop[e.dst])
    assert not (same & overlap).any()
    assert (e.cost[e.natural] == 0).all() and (e.cost[~e.natural] > 0).all()
    succ = b.natural_successor()
    assert e.natural.sum() == (succ >= 0).sum()
    assert (succ[e.src[e.natural]] == e.dst[e.natural]).all()
    key = e.src * len(b) + e.dst
    assert (np.diff(key) > 0).all()                   # sorted, no duplicates


def test_threshold_floor_gives_static_clips_edges():
    still = Motion(np.zeros((40, 24, 3)), np.tile([0.0, 0.9, 0.0], (40, 1)), 30)
    b = ClipBank.from_motions([still, still.copy()], clip_len=10)
    p = algorithm1_pair(b, 0, 5, GraphConfig())
    assert np.allclose(p.T_p, GraphConfig().pos_floor) and p.is_edge and p.cost == 0
    no_floor = GraphConfig(pos_floor=0.0, vel_floor=0.0)
    assert not algorithm1_pair(b, 0, 5, no_floor).is_edge
    e = build_edges(b, GraphConfig())
    assert (~e.natural).sum() == 8 * 8 - 8 - 6        # all pairs but self and natural


def test_cap_limits_thresholds(bank):
    cfg = GraphConfig(pos_floor=0.01, pos_cap=0.02, vel_floor=0.1, vel_cap=0.2)
    T_p = np.stack([algorithm1_pair(bank, i, 0, cfg).T_p for i in range(len(bank))])
    assert T_p.max() == 0.02 and T_p.min() >= 0.01
    assert algorithm1_pair(bank, 0, 1, cfg).T_v.max() <= 0.2


def test_config_validation():
    with pytest.raises(DataError, match="n_mean"):
        GraphConfig(n_mean=20)
    with pytest.raises(DataError, match="floor <= cap"):
        GraphConfig(pos_floor=0.5, pos_cap=0.1)


# ---- pruning ------------------------------------------------------------------------------------

def _random_edges(n, density, seed):
    rng = np.random.default_rng(seed)
    a = rng.random((n, n)) < density
    np.fill_diagonal(a, False)
    s, d = np.nonzero(a)
    return Edges.from_arrays(s, d, rng.random(len(s)), rng.random(len(s)) < 0.3)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(2, 30), density=st.floats(0.02, 0.4), seed=st.integers(0, 10_000))
def test_pruned_graph_is_one_scc_with_successors(n, density, seed):
    edges = _random_edges(n, density, seed)
    keep = largest_scc(n, edges)
    g = nx.DiGraph()
    g.add_nodes_from(range(n))
    g.add_edges_from(zip(edges.src.tolist(), edges.dst.tolist()))
    sizes = [len(c) for c in nx.strongly_connected_components(g)]
    if max(sizes) == 1:
        assert not keep.any()
        return
    assert keep.sum() == max(sizes)
    sub, old = induced_edges(edges, keep)
    h = nx.DiGraph()
    h.add_nodes_from(range(len(old)))
    h.add_edges_from(zip(sub.src.tolist(), sub.dst.tolist()))
    assert nx.is_strongly_connected(h)
    assert (np.bincount(sub.src, minlength=len(old)) > 0).all()     # every node has a successor
    walk = random_walk(sub, len(old), 200, seed=seed)                # never dead-ends
    assert len(walk) == 200


def test_prune_stats_and_kept_fraction(bank):
    g = MotionGraph.build(bank, LOOSE)
    p = g.prune()
    assert p.parent is g and p.stats_before == g.stats()
    s = p.stats()
    assert s.n_dead_ends == 0 and s.n_nodes == len(p.nodes) <= len(bank)
    assert s.n_natural + s.n_synthetic == s.n_edges
    assert sum(s.degree_hist) == s.n_nodes
    assert p.kept_fraction == pytest.approx(len(p.nodes) / len(bank))


def test_prune_refuses_acyclic_graph(bank):
    g = MotionGraph.build(bank, GraphConfig(min_joints=24, pos_floor=0.0, vel_floor=0.0,
                                            pos_cap=0.0, vel_cap=0.0))
    with pytest.raises(MrdError, match="strongly connected"):
        g.prune()


def test_save_load_roundtrip(bank, tmp_path):
    b = bank.with_embeddings(np.random.default_rng(0).standard_normal((len(bank), 8)))
    g = MotionGraph.build(b, LOOSE).prune()
    path = g.save(tmp_path / "graph")
    h = MotionGraph.load(path)
    for name in ("src", "dst", "cost", "natural"):
        np.testing.assert_array_equal(getattr(h.edges, name), getattr(g.edges, name))
    np.testing.assert_array_equal(h.nodes, g.nodes)
    np.testing.assert_array_equal(h.emb, g.emb)
    np.testing.assert_array_equal(h.bank.tail_vel, g.bank.tail_vel)
    np.testing.assert_array_equal(h.bank.clip_motion(3).rotations, g.bank.clip_motion(3).rotations)
    assert h.config == g.config and h.stats_before == g.stats_before
    assert h.kept_fraction == g.kept_fraction
    with pytest.raises(DataError, match="not found"):
        MotionGraph.load(tmp_path / "missing")


def test_draw_pruning_runs(bank):
    import matplotlib
    matplotlib.use("Agg")
    p = MotionGraph.build(bank, LOOSE).prune()
    from mrdlib.render.figures import draw_pruning
    ax = draw_pruning(p, max_nodes=60)
    assert "kept" in ax.get_title()


# ---- search -------------------------------------------------------------------------------------

def _brute_force(em, edges, trans):
    W, n = em.shape
    best, arg = np.inf, None
    for p in itertools.product(range(n), repeat=W):
        c = path_cost(p, em, edges, trans)
        if c < best - 1e-12:
            best, arg = c, p
    return best, arg


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 5), W=st.integers(1, 4), density=st.floats(0.2, 0.9),
       seed=st.integers(0, 9999))
def test_viterbi_equals_brute_force(n, W, density, seed):
    edges = _random_edges(n, density, seed)
    rng = np.random.default_rng(seed + 1)
    em = rng.random((W, n))
    trans = transition_costs(edges, 0.1, 0.5)
    best, _ = _brute_force(em, edges, trans)
    if not np.isfinite(best):
        with pytest.raises(MrdError):
            viterbi(em, edges, trans)
        return
    res = viterbi(em, edges, trans)
    assert res.cost == pytest.approx(best)
    assert path_cost(res.path, em, edges, trans) == pytest.approx(best)
    # min-marginals: the k-th candidate's whole-path cost is the brute-force best through it
    cand = top_k_candidates(em, edges, trans, k=n, path=res.path)
    assert (cand[:, 0] == res.path).all()
    t = W - 1
    through = [min((path_cost(p, em, edges, trans) for p in itertools.product(range(n), repeat=W)
                    if p[t] == j), default=np.inf) for j in range(n)]
    ranked = sorted(range(n), key=lambda j: (through[j], j))
    finite = [j for j in ranked if np.isfinite(through[j])]
    assert set(cand[t, :len(finite)].tolist()) == set(finite)


def test_beam_search_exact_when_wide_and_unpenalised():
    for seed in range(5):
        edges = _random_edges(4, 0.6, seed)
        em = np.random.default_rng(seed).random((3, 4))
        trans = transition_costs(edges)
        try:
            ref = viterbi(em, edges, trans)
        except MrdError:
            continue
        b = beam_search(em, edges, trans, width=64, repetition=0.0)
        assert b.cost == pytest.approx(ref.cost)


def test_repetition_penalty_spreads_the_path():
    # a ring where node 0 matches the music best everywhere and 0 <-> 1 is a short loop
    n = 6
    s = np.r_[np.arange(n), 0, 1]
    d = np.r_[(np.arange(n) + 1) % n, 1, 0]
    edges = Edges.from_arrays(s, d, np.zeros(len(s)), np.zeros(len(s), bool))
    em = np.tile(np.array([0.0, 0.05, 0.6, 0.6, 0.6, 0.6]), (12, 1))
    trans = np.zeros(len(edges))
    plain = beam_search(em, edges, trans, width=16, repetition=0.0)
    spread = beam_search(em, edges, trans, width=16, repetition=0.1)
    assert set(plain.path.tolist()) == {0, 1}
    assert len(set(spread.path.tolist())) > 2
    np.testing.assert_array_equal(spread.path, beam_search(em, edges, trans, 16, 0.1).path)


def test_emission_is_one_minus_cosine():
    m = np.array([[1.0, 0.0], [0.0, 2.0]])
    c = np.array([[1.0, 0.0], [1.0, 1.0], [0.0, -3.0]])
    e = emission_matrix(m, c)
    np.testing.assert_allclose(e, [[0, 1 - np.sqrt(0.5), 1], [1, 1 - np.sqrt(0.5), 2]], atol=1e-12)
    with pytest.raises(MrdError, match="one width"):
        emission_matrix(m, np.ones((3, 5)))


def test_random_walk_is_deterministic_and_follows_edges():
    edges = _random_edges(12, 0.5, 3)
    keep = largest_scc(12, edges)
    sub, old = induced_edges(edges, keep)
    a = random_walk(sub, len(old), 50, seed=7)
    np.testing.assert_array_equal(a, random_walk(sub, len(old), 50, seed=7))
    assert np.isfinite(path_cost(a, np.zeros((50, len(old))), sub, np.zeros(len(sub))))


# ---- the stubs ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def stub_motions(tmp_path_factory):
    import glob
    import os

    from conftest import ROOT
    folder = os.path.join(ROOT, "data_stubs", "aistpp", "motions")
    if not glob.glob(os.path.join(folder, "*.pkl")):
        from mrdlib.data import synth
        root = tmp_path_factory.mktemp("stubs")
        synth.write_stubs(root)
        folder = os.path.join(root, "aistpp", "motions")
    return [aistpp.load_motion(p) for p in sorted(glob.glob(os.path.join(folder, "*.pkl")))]


@pytest.mark.parametrize("clip_len", [30, 60])
def test_default_pruning_keeps_at_least_half_of_the_stub_clips(stub_motions, clip_len):
    bank = ClipBank.from_motions(stub_motions, clip_len=clip_len)
    pruned = MotionGraph.build(bank, GraphConfig()).prune()
    assert pruned.kept_fraction >= 0.5
    assert pruned.stats().n_dead_ends == 0


def test_edge_costs_match_the_literal_pair_cost(bank):
    from mrdlib.graph.edges import continuity_cost
    e = build_edges(bank, LOOSE)
    syn = np.flatnonzero(~e.natural)[:25]
    direct = continuity_cost(bank, LOOSE, e.src[syn], e.dst[syn])
    literal = [algorithm1_pair(bank, int(a), int(b), LOOSE).cost
               for a, b in zip(e.src[syn], e.dst[syn])]
    np.testing.assert_allclose(e.cost[syn], direct, rtol=1e-4)
    np.testing.assert_allclose(direct, literal, rtol=1e-12)
