"""Whole-song conversions run a block of frames at a time (memory bounded by the block, not the
song): the blocks must give exactly what one call gives, for lengths that are not a multiple of
the block, and outputs must not keep views of their (large) inputs alive."""
from __future__ import annotations

import numpy as np
import pytest

from mrdlib import rotations as rot
from mrdlib.motion import Motion, frame_blocks
from mrdlib.skeleton import forward_kinematics


@pytest.fixture()
def motion():
    rng = np.random.default_rng(3)
    return Motion(rng.normal(size=(53, 24, 3)) * 0.6, rng.normal(size=(53, 3)), 30)


def _both(fn, monkeypatch):
    """fn() with one block for everything, then with blocks of 7 frames."""
    monkeypatch.setattr(rot, "BLOCK", 10**9)
    whole = fn()
    monkeypatch.setattr(rot, "BLOCK", 7)
    return whole, fn()


@pytest.mark.parametrize("name", ["axis_angle_to_matrix", "axis_angle_to_quaternion",
                                  "axis_angle_to_6d"])
def test_rotation_conversions_in_blocks_equal_one_call(name, motion, monkeypatch):
    fn = getattr(rot, name)
    whole, blocks = _both(lambda: fn(motion.rotations), monkeypatch)
    np.testing.assert_array_equal(whole, blocks)
    R = rot.axis_angle_to_matrix(motion.rotations)
    for inverse, x in ((rot.matrix_to_axis_angle, R), (rot.matrix_to_quaternion, R),
                       (rot.quaternion_to_matrix, rot.matrix_to_quaternion(R)),
                       (rot.quaternion_to_axis_angle, rot.matrix_to_quaternion(R)),
                       (rot.rotation_6d_to_matrix, rot.matrix_to_6d(R)),
                       (rot.rotation_6d_to_axis_angle, rot.matrix_to_6d(R))):
        a, b = _both(lambda: inverse(x), monkeypatch)
        np.testing.assert_array_equal(a, b, err_msg=inverse.__name__)


def test_forward_kinematics_in_blocks_equals_one_call(motion, monkeypatch):
    whole, blocks = _both(lambda: forward_kinematics(motion.rotations, motion.root), monkeypatch)
    np.testing.assert_array_equal(whole, blocks)
    mats = rot.axis_angle_to_matrix(motion.rotations)
    a, b = _both(lambda: forward_kinematics(mats, motion.root), monkeypatch)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(a, whole, atol=1e-12)


def test_motion_vector_round_trip_in_blocks(motion, monkeypatch):
    whole, blocks = _both(motion.to_vector, monkeypatch)
    np.testing.assert_array_equal(whole, blocks)
    # the contacts column compares frame t with t + 1: a block border must not cut it
    np.testing.assert_array_equal(blocks[:, :4], motion.foot_contacts())
    a, b = _both(lambda: Motion.from_vector(whole), monkeypatch)
    np.testing.assert_array_equal(a.rotations, b.rotations)
    np.testing.assert_array_equal(a.root, b.root)
    np.testing.assert_allclose(b.joints(), motion.joints(), atol=1e-5)


def test_from_vector_keeps_no_view_of_the_vector(motion):
    v = motion.to_vector().astype(np.float64)
    back = Motion.from_vector(v)
    assert not np.shares_memory(back.root, v) and not np.shares_memory(back.rotations, v)


def test_frame_blocks_cover_every_frame_once(monkeypatch):
    monkeypatch.setattr(rot, "BLOCK", 7)
    for n in (0, 1, 6, 7, 8, 53):
        blocks = frame_blocks(n)
        covered = np.concatenate([np.arange(a, b) for a, b in blocks])
        np.testing.assert_array_equal(covered, np.arange(n))
        assert all(b - a <= 7 for a, b in blocks)


@pytest.mark.parametrize("fps", [60, 20, 30 * 7 / 5])
def test_resample_in_blocks_equals_one_call(motion, fps, monkeypatch):
    whole, blocks = _both(lambda: motion.resample(fps), monkeypatch)
    np.testing.assert_array_equal(whole.rotations, blocks.rotations)
    np.testing.assert_array_equal(whole.root, blocks.root)


def test_bvh_written_in_blocks_equals_the_whole_text(motion, monkeypatch, tmp_path):
    from mrdlib import export
    monkeypatch.setattr(rot, "BLOCK", 10**9)
    whole = export.bvh_text(motion)
    monkeypatch.setattr(rot, "BLOCK", 7)
    assert export.bvh_text(motion) == whole
    export.write_bvh(tmp_path / "d.bvh", motion)
    text = (tmp_path / "d.bvh").read_text()
    assert text == whole and text.count("\n") == whole.count("\n")
    assert len(list(export.bvh_chunks(motion))) == 1 + -(-len(motion) // 7)


def test_tempo_of_a_long_envelope_in_blocks_equals_one_call(monkeypatch):
    """The tempogram goes in blocks of columns above beats.TEMPO_BLOCK frames."""
    from mrdlib import beats
    rng = np.random.default_rng(5)
    t = np.arange(1700)
    env = (rng.random(t.size) * 0.3 + (t % 14 == 0) * 2.0).astype(np.float32)
    env[900:] = rng.random(800) * 0.3 + (t[900:] % 11 == 0) * 2.0      # the tempo changes
    monkeypatch.setattr(beats, "TEMPO_BLOCK", 10**9)
    fixed, dynamic = beats.estimate_tempo(env, 30), beats.estimate_tempo(env, 30, tracker="dynamic")
    monkeypatch.setattr(beats, "TEMPO_BLOCK", 400)
    np.testing.assert_array_equal(beats.estimate_tempo(env, 30), fixed)
    np.testing.assert_array_equal(beats.estimate_tempo(env, 30, tracker="dynamic"), dynamic)
    assert dynamic.shape == (1700,) and np.ptp(dynamic) > 20          # both tempi are found


def test_features_of_a_long_song_in_blocks_equal_one_call(monkeypatch):
    """Spectrograms a block of frames at a time above audio.FEATURE_BLOCK_FRAMES: the onset
    peaks and the beats are exact; the onset envelope, the MFCC and the chroma agree to float32
    rounding. (The mel and chroma filter banks are matrix products: BLAS promises no bitwise
    equality between products of different shapes. OpenBLAS's Haswell kernels differ in the last
    bits, up to 3e-5 on MFCC values of ~100; its SandyBridge kernels do not.)"""
    from mrdlib import audio
    sr = 22050
    rng = np.random.default_rng(2)
    t = np.arange(int(50 * sr)) / sr
    y = audio.click_track(112, 50.0, sr)[: t.size] + 0.2 * np.sin(2 * np.pi * 220 * t) \
        * (1 + np.sin(2 * np.pi * 0.05 * t)) + 0.01 * rng.normal(size=t.size)
    y = (y / np.abs(y).max() * 0.8).astype(np.float32)
    monkeypatch.setattr(audio, "FEATURE_BLOCK_FRAMES", 10**9)
    whole = audio.music_features(y, sr)
    monkeypatch.setattr(audio, "FEATURE_BLOCK_FRAMES", 400)     # 4 blocks, 150-frame margins
    blocks = audio.music_features(y, sr)
    chroma, mfcc = audio.FEATURE_SLICES["chroma"], audio.FEATURE_SLICES["mfcc"]
    onset = audio.FEATURE_SLICES["onset_env"]
    exact = np.ones(whole.shape[1], bool)
    exact[chroma] = exact[mfcc] = exact[onset] = False
    assert exact.sum() == 2                                    # the onset peaks and the beats
    np.testing.assert_array_equal(blocks[:, exact], whole[:, exact])
    np.testing.assert_allclose(blocks[:, onset], whole[:, onset], rtol=1e-5, atol=1e-6)
    # float32: a few ulp of |MFCC| <= ~600 (one ulp of 512 is 6e-5)
    np.testing.assert_allclose(blocks[:, mfcc], whole[:, mfcc], rtol=1e-5, atol=2e-4)
    np.testing.assert_allclose(blocks[:, chroma], whole[:, chroma], atol=1e-5)
    assert np.abs(whole[:, mfcc]).max() > 50                   # MFCC worth comparing
    assert whole[:, chroma].std() > 0.05                       # a chroma worth comparing


# ---- stage 1's whole-song steps: retiming, its dance beats, stitching -------------------------

def _slerp_whole(motion, f):
    """The whole-array ``sample_motion`` (every frame's quaternion at once), the reference."""
    L = len(motion)
    f = np.clip(np.asarray(f, np.float64), 0.0, L - 1)
    i0 = np.floor(f).astype(np.int64)
    i1 = np.minimum(i0 + 1, L - 1)
    w = f - i0
    q = rot.axis_angle_to_quaternion(motion.rotations)
    qi = rot.slerp(q[i0], q[i1], np.broadcast_to(w[:, None], (len(f), q.shape[1])))
    root = motion.root[i0] * (1 - w)[:, None] + motion.root[i1] * w[:, None]
    return rot.quaternion_to_axis_angle(qi), root


@pytest.mark.parametrize("n", [1, 6, 7, 8, 13, 14, 15, 22, 53, 54])
def test_sample_motion_in_blocks_equals_the_whole_array(motion, n, monkeypatch):
    """Blocks of 7 output frames (lengths on, one under and one over a block border), warped
    (rate < 1 and > 1), backwards and repeated frames: the same bytes as all frames at once."""
    from mrdlib.graph.retiming import sample_motion
    rng = np.random.default_rng(n)
    warps = [np.linspace(0, len(motion) - 1, n),                         # slower or faster
             np.sort(rng.uniform(0, len(motion) - 1, n)),
             rng.uniform(-2, len(motion) + 2, n),                        # any order, clipped
             np.full(n, 17.25)]
    for f in warps:
        ref_rot, ref_root = _slerp_whole(motion, f)
        for block in (10**9, 7, 1):
            monkeypatch.setattr(rot, "BLOCK", block)
            got = sample_motion(motion, f)
            np.testing.assert_array_equal(got.rotations, ref_rot, err_msg=f"BLOCK {block}")
            np.testing.assert_array_equal(got.root, ref_root, err_msg=f"BLOCK {block}")


@pytest.mark.parametrize("T", [2, 3, 7, 8, 9, 15, 16, 53])
def test_dance_beats_in_blocks_equal_motion_beats_of_all_joints(T, monkeypatch):
    """Joint speed from FK a block of frames at a time (each block reads the next block's first
    frame): the beats of ``metrics.motion_beats(motion.joints())`` exactly, every variant."""
    from mrdlib.graph.retiming import dance_beats
    from mrdlib.metrics.beats import motion_beats
    rng = np.random.default_rng(T)
    m = Motion(rng.normal(size=(T, 24, 3)) * 0.5, rng.normal(size=(T, 3)) * 0.1, 30)
    for variant in ("bailando", "fact", "lodge"):
        ref = motion_beats(m.joints(), 30.0, variant)
        for block in (10**9, 7, 1):
            monkeypatch.setattr(rot, "BLOCK", block)
            np.testing.assert_array_equal(dance_beats(m, variant), ref,
                                          err_msg=f"{variant}, BLOCK {block}")
    if T >= 15:                                                # beats worth comparing
        assert len(motion_beats(m.joints(), 30.0)) > 0
        assert len(motion_beats(m.joints(), 30.0, "fact")) > 0


def test_beat_retime_uses_the_blockwise_dance_beats(monkeypatch):
    from mrdlib.graph import retiming
    from mrdlib.metrics.beats import motion_beats
    rng = np.random.default_rng(9)
    m = Motion(rng.normal(size=(40, 24, 3)) * 0.3, rng.normal(size=(40, 3)) * 0.1, 30)
    music = np.arange(0.2, 1.3, 0.25)
    monkeypatch.setattr(rot, "BLOCK", 7)
    a, ra = retiming.beat_retime(m, music)
    b, rb = retiming.beat_retime(m, music, dance_beats_s=motion_beats(m.joints(), 30.0))
    np.testing.assert_array_equal(a.rotations, b.rotations)
    np.testing.assert_array_equal(ra.source_frames, rb.source_frames)


def _stitch_whole(segments, natural, fps, config):
    """The list-and-concatenate stitcher (every segment kept, then one copy), the reference."""
    from mrdlib.graph import smoothing as S
    segs = [(np.asarray(s[0], np.float64), np.asarray(s[1], np.float64)) for s in segments]
    natural = np.asarray(natural, bool).copy()
    natural[0] = True
    n_blend = config.blend_frames(fps)
    out_rot, out_root, transform = [], [], S.RootTransform()
    for k, (r, p) in enumerate(segs):
        if k > 0 and not natural[k]:
            prev_r, prev_p = out_rot[-1], out_root[-1]
            if config.align_root:
                transform = S.alignment_to(prev_r, prev_p, r, p)
            r, p = transform.apply(r, p)
            if config.method == "offset":
                r, p = S.smooth_offset(prev_r, prev_p, r, p, n_blend)
            elif config.method == "crossfade":
                r, p = S.smooth_crossfade(prev_r, prev_p, r, p, n_blend)
        elif k > 0:
            r, p = transform.apply(r, p)
        out_rot.append(r)
        out_root.append(p)
    return np.concatenate(out_rot), np.concatenate(out_root)


@pytest.mark.parametrize("method", ["offset", "crossfade", "none"])
def test_stitch_one_segment_at_a_time_equals_the_whole_list(method):
    """Segments of 1, 2, 6, 7, 8 ... frames (shorter and longer than the blend), natural and
    synthetic seams: the streamed stitch (a generator, one output array) gives the bytes of
    keeping every segment and concatenating them."""
    from mrdlib.graph.smoothing import SmoothingConfig, stitch, stitch_stream
    rng = np.random.default_rng(4)
    lengths = [7, 1, 8, 6, 2, 13, 7, 9, 1, 1, 15]
    segs = [(rng.normal(size=(n, 24, 3)) * 0.5, rng.normal(size=(n, 3))) for n in lengths]
    natural = [True, False, True, False, False, True, False, True, False, True, False]
    for cfg in (SmoothingConfig(method=method), SmoothingConfig(method=method, blend_s=0.1,
                                                                align_root=False)):
        ref_rot, ref_root = _stitch_whole(segs, natural, 30, cfg)
        streamed = stitch_stream((s for s in segs), lengths, natural, 30, cfg)
        listed = stitch(segs, natural, 30, cfg)
        for got in (streamed, listed):
            np.testing.assert_array_equal(got.motion.rotations, ref_rot)
            np.testing.assert_array_equal(got.motion.root, ref_root)
            np.testing.assert_array_equal(got.starts, np.cumsum([0] + lengths[:-1]))
            assert got.natural[0] and list(got.natural[1:]) == natural[1:]


def test_stitch_stream_refuses_segments_that_disagree_with_their_lengths():
    from mrdlib.errors import MrdError
    from mrdlib.graph.smoothing import stitch_stream
    seg = (np.zeros((5, 24, 3)), np.zeros((5, 3)))
    with pytest.raises(MrdError, match="expected 6 frames"):
        stitch_stream(iter([seg]), [6], [True])
    with pytest.raises(MrdError, match="expected 2 segments, found 1"):
        stitch_stream(iter([seg]), [5, 5], [True, False])
    with pytest.raises(MrdError, match="expected 1 segments, found more"):
        stitch_stream(iter([seg, seg]), [5], [True])


def _traced_peak(fn):
    import tracemalloc
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        out = fn()
        return out, tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()


def test_stage1_whole_song_steps_hold_the_output_and_one_block(monkeypatch):
    """Peak memory beyond the (T, 24, 3) float64 result grows by under 120 bytes a frame (a few
    (T,) arrays, the result's finiteness check), not by copies of the song: the whole-array
    versions held quaternions of every frame (768 bytes a frame each), the joints (576), or every
    segment (here each a copy, as a retimed clip is) beside the concatenated result (600)."""
    from mrdlib.graph.retiming import dance_beats, sample_motion
    from mrdlib.graph.smoothing import stitch_stream
    monkeypatch.setattr(rot, "BLOCK", 256)

    def steps(T):
        rng = np.random.default_rng(1)
        m = Motion(rng.normal(size=(T, 24, 3)) * 0.4, rng.normal(size=(T, 3)), 30)
        lengths = [min(T, a + 40) - a for a in range(0, T, 40)]
        segs = (m.crop(a, a + n).copy() for a, n in zip(range(0, T, 40), lengths))
        natural = [True] + [False] * (len(lengths) - 1)
        result = T * (24 * 3 + 3) * 8
        return {"sample_motion": (lambda: sample_motion(m, np.linspace(0, T - 1, T)), result),
                "dance_beats": (lambda: dance_beats(m), 0),
                "stitch_stream": (lambda: stitch_stream(segs, lengths, natural, 30), result)}

    for fn, _ in steps(300).values():                 # imports and first-call caches
        fn()
    small, large = steps(4000), steps(12000)
    for name in small:
        extra = [_traced_peak(fn)[1] - result for fn, result in (small[name], large[name])]
        per_frame = (extra[1] - extra[0]) / 8000
        assert per_frame < 120, (name, extra, per_frame)
