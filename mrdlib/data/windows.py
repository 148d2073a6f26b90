"""Paired music/motion windows: the training and evaluation samples of the contrastive model
(paper Sec. 3.1).

Each sequence (a dance with its music) is cut into windows of ``window_s`` seconds every
``stride_s`` seconds; window i of the motion and window i of the music cover the same frames and
are a positive pair. Nothing else is: windows of the same sequence at other times are negatives
like any other window (InfoNCE's "own partner only" rule).

Shapes: ``N`` windows, ``W`` frames per window (30 fps), ``S`` audio samples per window.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, fields

import numpy as np

from ..audio import BEAT_COLUMN
from ..audio import SPECTROGRAM_SR as SPEC_SR
from ..errors import DataError
from ..motion import MODEL_FPS, MOTION_DIM
from ..windows import audio_slices, starts_inside

N_BEAT_FEATURES = 3


@dataclass(frozen=True)
class WindowSet:
    """Paired windows. ``motion`` (N, W, 151) float32 unnormalised 151-D vectors; ``music``
    (N, W, 35) music features; ``beats`` (N, W, 3) beat features (``mrdlib.audio.beat_features``);
    ``seq`` (N,) index of the source sequence in ``names``; ``music_id`` (N,) index of the source
    *audio* (two dancers of one song share it); ``start`` (N,) first frame; ``audio`` (N, S) float32
    at 16 kHz or None; ``fps``; ``names`` one per sequence."""

    motion: np.ndarray
    music: np.ndarray
    beats: np.ndarray
    seq: np.ndarray
    music_id: np.ndarray
    start: np.ndarray
    names: tuple
    fps: float = MODEL_FPS
    audio: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.motion)

    @property
    def window(self) -> int:
        """Frames per window (W)."""
        return self.motion.shape[1]

    def subset(self, index) -> "WindowSet":
        """The windows at ``index`` (an index array or boolean mask)."""
        idx = np.asarray(index)
        return WindowSet(self.motion[idx], self.music[idx], self.beats[idx], self.seq[idx],
                         self.music_id[idx], self.start[idx], self.names, self.fps,
                         None if self.audio is None else self.audio[idx])

    def one_per_music(self) -> "WindowSet":
        """Keep only windows whose music is not repeated: for each (music_id, start) the window of
        the first sequence. Retrieval needs one partner per query (two dancers on one song would
        otherwise be two equally right answers)."""
        seen, keep = set(), []
        for i, key in enumerate(zip(self.music_id.tolist(), self.start.tolist())):
            if key not in seen:
                seen.add(key)
                keep.append(i)
        return self.subset(np.asarray(keep, dtype=np.int64))

    def fingerprint(self) -> str:
        """sha256 (hex) of all arrays and names: equal windows, equal fingerprint."""
        h = hashlib.sha256()
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                h.update(f.name.encode() + str(v.shape).encode() + str(v.dtype).encode())
                h.update(np.ascontiguousarray(v).tobytes())
            elif v is not None:
                h.update(f"{f.name}={v!r}".encode())
        return h.hexdigest()

    def save(self, path) -> None:
        """Write an .npz (atomically)."""
        from ..io_utils import atomic_path
        arrays = {f.name: getattr(self, f.name) for f in fields(self)
                  if isinstance(getattr(self, f.name), np.ndarray)}
        with atomic_path(path, suffix=".npz") as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, names=np.asarray(self.names, dtype=str), fps=np.float64(self.fps),
                         **arrays)

    @classmethod
    def load(cls, path) -> "WindowSet":
        try:
            with np.load(path, allow_pickle=False) as z:
                d = {k: z[k] for k in z.files}
        except (OSError, ValueError) as e:
            raise DataError(f"{path}: expected a WindowSet .npz, could not read it ({e})") from None
        return cls(d["motion"], d["music"], d["beats"], d["seq"], d["music_id"], d["start"],
                   tuple(str(n) for n in d["names"]), float(d["fps"]), d.get("audio"))


def paired_windows(dataset_items, window_s: float, stride_s: float, fps: float = MODEL_FPS, *,
                   with_audio: bool = False, multiple_of: int = 4,
                   progress: bool | None = False) -> WindowSet:
    """Cut each item (anything with ``.audio`` (N,) float, ``.sr`` Hz, ``.motion`` a Motion and
    ``.name``, e.g. ``SynthSong``) into paired windows of ``window_s`` seconds every ``stride_s``.

    The window length in frames is rounded down to a multiple of ``multiple_of`` (the encoders
    downsample 4x). Music features (``mrdlib.audio.music_features``, 30 fps) are computed once per
    distinct audio; beats come from their beat column. ``with_audio`` also keeps each window's
    audio resampled to 16 kHz for the spectrogram music encoder. Items shorter than one window
    contribute nothing; an empty result raises DataError. ``progress``: a bar over the items.
    """
    from .. import audio as mrd_audio
    from ..progress import track

    items = list(dataset_items)
    if fps != mrd_audio.FEATURE_FPS:
        raise DataError(f"paired_windows: fps must be the music features' {mrd_audio.FEATURE_FPS}, "
                        f"found {fps}")
    window = int(round(window_s * fps)) // multiple_of * multiple_of
    stride = int(round(stride_s * fps))
    if window < multiple_of:
        raise DataError(f"paired_windows: window_s={window_s} gives {window} frames; "
                        f"expected at least {multiple_of}")
    features: dict[str, tuple[int, np.ndarray, np.ndarray, np.ndarray | None]] = {}
    out = {k: [] for k in ("motion", "music", "beats", "seq", "music_id", "start", "audio")}
    names = []
    for s, item in enumerate(track(items, progress, desc="windows (music features)")):
        for attr in ("audio", "sr", "motion"):
            if not hasattr(item, attr):
                raise DataError(f"paired_windows: item {s} has no .{attr}; expected "
                                f"SynthSong-like items with .audio, .sr, .motion, .name")
        names.append(str(getattr(item, "name", f"seq{s}")))
        audio = np.asarray(item.audio, dtype=np.float32)
        key = hashlib.sha256(audio.tobytes() + str(item.sr).encode()).hexdigest()
        if key not in features:                         # two dancers of one song: features once
            feats = mrd_audio.music_features(audio, item.sr)
            beat_times = np.flatnonzero(feats[:, BEAT_COLUMN] > 0.5) / mrd_audio.FEATURE_FPS
            beats = mrd_audio.beat_features(beat_times, len(feats), mrd_audio.FEATURE_FPS)
            wav16 = mrd_audio.load_audio(audio, SPEC_SR, source_sr=item.sr) if with_audio else None
            features[key] = (len(features), feats, beats, wav16)
        mid, feats, beats, wav16 = features[key]
        motion = item.motion if item.motion.fps == fps else item.motion.resample(fps)
        vec = motion.to_vector()
        n = min(len(vec), len(feats))
        for st in starts_inside(n, window, stride):
            out["motion"].append(vec[st:st + window])
            out["music"].append(feats[st:st + window])
            out["beats"].append(beats[st:st + window])
            out["seq"].append(s)
            out["music_id"].append(mid)
            out["start"].append(st)
            if with_audio:
                out["audio"].append(audio_slices(wav16, [st], window, SPEC_SR, fps)[0])
    if not out["motion"]:
        raise DataError(f"paired_windows: no window of {window_s} s fits in any of the "
                        f"{len(items)} items")
    ws = WindowSet(np.stack(out["motion"]).astype(np.float32),
                   np.stack(out["music"]).astype(np.float32),
                   np.stack(out["beats"]).astype(np.float32), np.asarray(out["seq"], np.int64),
                   np.asarray(out["music_id"], np.int64), np.asarray(out["start"], np.int64),
                   tuple(names), float(fps),
                   np.stack(out["audio"]).astype(np.float32) if with_audio else None)
    assert ws.motion.shape[-1] == MOTION_DIM
    return ws
