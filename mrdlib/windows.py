"""Every cut in time, in one place: windows of frames (30 fps unless said) as start frames or
``[start, stop)`` bounds, and the slices they cut.

Three shapes of cut, named for what they guarantee:

    starts_inside(n, window, stride)       windows that fit inside n frames (training windows,
                                           graph clips); a short tail is dropped
    starts_covering(n, window, hop)        windows that cover all n frames (long-form stage 2);
                                           the last may run past the end
    tiling_bounds(n, window, beat_frames)  windows that tile n frames exactly, end to end
                                           (stage 1's music windows), fixed or beat-aligned
    beat_bounds(beat_frames, n, k)         clips from one beat to the k-th beat after it

    slices_of(x, starts, window)           (T, ...) -> (n, window, ...), edge-padded past the end
    audio_slices(audio, starts, window, sr, fps)   the samples under each window, zero-padded
"""
from __future__ import annotations

import numpy as np

from .errors import DataError


def _check_window(name: str, window: int, step: int) -> None:
    if int(window) < 1 or int(step) < 1:
        raise DataError(f"{name}: expected a window and a step of at least one frame, found "
                        f"window={window}, step={step}")


def starts_inside(n_frames: int, window: int, stride: int) -> np.ndarray:
    """(M,) int64 first frames of the windows ``[s, s + window)`` that fit in ``n_frames``:
    0, stride, 2 stride, ...; none when ``n_frames < window``."""
    _check_window("starts_inside", window, stride)
    if n_frames < window:
        return np.zeros(0, dtype=np.int64)
    return np.arange(0, n_frames - window + 1, stride, dtype=np.int64)


def bounds_inside(n_frames: int, window: int, stride: int | None = None) -> np.ndarray:
    """(M, 2) int64 ``[start, stop)`` of ``starts_inside`` (stride defaults to the window)."""
    s = starts_inside(n_frames, window, window if stride is None else stride)
    return np.stack([s, s + window], axis=1).reshape(-1, 2)


def starts_covering(n_frames: int, window: int, hop: int) -> np.ndarray:
    """(M,) int64 starts of windows every ``hop`` frames covering frames ``[0, n_frames)``: one
    window when ``n_frames <= window``, else as few as cover the end (the last may run past it;
    callers pad the inputs, ``slices_of`` does, and crop the result)."""
    if window < 2 or not (1 <= hop <= window):
        raise DataError(f"starts_covering: expected window >= 2 and 1 <= hop <= window, found "
                        f"window={window}, hop={hop}")
    n = 1 if n_frames <= window else 1 + int(np.ceil((n_frames - window) / hop))
    return np.arange(n, dtype=np.int64) * hop


def tiling_bounds(n_frames: int, window: int, beat_frames=None,
                  beats_per_window: int = 4) -> np.ndarray:
    """(W, 2) int64 windows tiling frames ``[0, n_frames)`` exactly, in order.

    Fixed: ``[k window, min((k + 1) window, n_frames))``. Beat-aligned (``beat_frames`` given):
    boundaries at every ``beats_per_window``-th beat; the stretch before the first boundary and
    after the last join their neighbours unless at least half a window long."""
    if n_frames < 1:
        raise DataError(f"tiling_bounds: expected at least one frame, found {n_frames}")
    _check_window("tiling_bounds", window, beats_per_window)
    if beat_frames is None:
        starts = np.arange(0, n_frames, window)
        return np.stack([starts, np.minimum(starts + window, n_frames)], 1).astype(np.int64)
    b = np.unique(np.asarray(beat_frames, np.int64))
    b = b[(b > 0) & (b < n_frames)][::beats_per_window]
    cuts = [0]
    for x in b:
        if x - cuts[-1] >= window // 2:
            cuts.append(int(x))
    if n_frames - cuts[-1] < window // 2 and len(cuts) > 1:
        cuts.pop()
    cuts.append(n_frames)
    c = np.asarray(cuts, np.int64)
    return np.stack([c[:-1], c[1:]], 1)


def beat_bounds(beat_frames, n_frames: int, beats_per_clip: int, min_len: int = 8) -> np.ndarray:
    """(M, 2) int64 clips from one beat to the beat ``beats_per_clip`` later (variable length)
    inside ``n_frames``; ``beat_frames`` are integer frames of the beats (musical or kinematic);
    clips shorter than ``min_len`` frames are dropped."""
    b = np.unique(np.asarray(beat_frames, dtype=np.int64))
    b = b[(b >= 0) & (b <= n_frames)]
    edges = b[::beats_per_clip]
    if len(edges) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    w = np.stack([edges[:-1], edges[1:]], axis=1)
    return w[(w[:, 1] - w[:, 0]) >= min_len]


def slices_of(x: np.ndarray, starts, window: int) -> np.ndarray:
    """(T, ...) -> (n, window, ...) the slices at ``starts``, padded past the end by repeating
    the last frame."""
    need = int(starts[-1]) + window
    if need > len(x):
        x = np.concatenate([x, np.repeat(x[-1:], need - len(x), axis=0)])
    return np.stack([x[s:s + window] for s in starts])


def audio_slices(audio: np.ndarray, starts, window: int, sr: int, fps: float = 30) -> np.ndarray:
    """(N,) samples at ``sr`` -> (n, S) float32 the samples under each window of ``window``
    frames at ``fps`` starting at ``starts`` (S = window / fps * sr; zero-padded past the end)."""
    per_frame = sr / fps
    n = int(round(window * per_frame))
    a = np.asarray(audio, np.float32)
    out = np.zeros((len(starts), n), np.float32)
    for i, s in enumerate(starts):
        seg = a[int(round(s * per_frame)):][:n]
        out[i, :len(seg)] = seg
    return out
