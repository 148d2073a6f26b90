"""``Music``: one piece of music decoded once, with everything the system reads from it.

    Music.load(path)             decode the file once (wav, mp3, flac, ogg, ...)
    Music.load(array, sr=...)    or take samples already in memory
      .pcm (N,) int16 mono at .sr Hz              the soundtrack (video), kept as 16-bit samples
      .audio (N,) float32                         the same as floats (the 16 kHz encoder)
      .features (T, 35) at 30 fps                 EDGE's features (stage 1, stage 2, metrics)
      .beat_times (B,) seconds                    the features' beat column
      .dance_beats(tracker) (B,) seconds          beats to dance on ("dynamic": tempo may change)
      .tempo(tracker) (1,) or (T,) BPM            the tempo behind them
      .audio_at(rate)                             the samples at another rate (resampled, cached)

Stage 1, stage 2, the metrics and the video writer take this value instead of a path, so a song
is never decoded twice on the way through ``mrd generate`` (``DECODES`` counts the decodes of
this process, for tests).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from . import audio as _audio
from .errors import DataError, check_finite, real_array
from .loudness import PCM_SCALE  # noqa: F401 (re-exported: Music's samples are k / PCM_SCALE)

#: Files decoded by ``Music.load`` in this process (a test counts them).
DECODES = {"count": 0}




def to_pcm(y: np.ndarray) -> tuple[np.ndarray, float]:
    """(N,) float samples -> ((N,) int16, scale) with ``y ~ pcm * scale / PCM_SCALE``: exact for
    16-bit sources (k / 32768); scale = 1 unless the peak exceeds full scale (then it is the
    peak, so nothing clips). Converted a block at a time (no float copy of the song)."""
    y = np.asarray(y)
    peak = float(np.abs(y).max()) if y.size else 0.0
    scale = max(1.0, peak)
    pcm = np.empty(y.shape, np.int16)
    step = 1 << 20
    for a in range(0, len(y), step):
        block = np.round(y[a:a + step].astype(np.float64) * (PCM_SCALE / scale))
        pcm[a:a + step] = np.clip(block, -32768, 32767)
    return pcm, scale


@dataclass(frozen=True, eq=False)
class Music:
    """Decoded music: ``pcm`` (N,) int16 mono at ``sr`` Hz (the file's own rate; 16 bits, what
    the video's soundtrack is written with: half the memory of float samples, lossless for
    16-bit files), ``audio`` the same as float32 (made when asked), ``features`` (T, 35)
    float32 at 30 fps with ``T = floor(N / sr * 30)`` (computed from the decoded float samples),
    and ``source`` (the file, or "audio array")."""

    pcm: np.ndarray
    sr: int
    features: np.ndarray
    source: str = "audio array"
    pcm_scale: float = 1.0
    # audio at other rates, tracked beats: computed once
    _derived: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def audio(self) -> np.ndarray:
        """(N,) float32 samples (a new array each call: ``pcm`` is what is kept)."""
        return self.pcm.astype(np.float32) * np.float32(self.pcm_scale / PCM_SCALE)

    @classmethod
    def load(cls, music, sr: int | None = None) -> "Music":
        """A ``Music`` from a file path (decoded once) or an (N,) / (N, C) array at ``sr`` Hz;
        a ``Music`` is returned as it is. Bad input raises ``AudioError`` naming the file."""
        if isinstance(music, Music):
            return music
        if isinstance(music, (str, os.PathLike)):
            source = os.fspath(music)
            if os.path.isdir(source):
                raise DataError(f"{source}: expected a music file (wav, mp3, flac, ogg), found a "
                                f"directory")
            if not os.path.exists(source):
                raise DataError(f"{source}: music file not found")
            y, rate = _audio.read_audio(source)          # the file's own rate: full quality
            DECODES["count"] += 1
        else:
            if sr is None:
                raise DataError("music: an audio array needs its sample rate (sr=...)")
            rate = _audio.check_sample_rate("music sr", sr)
            if rate != int(rate):
                raise DataError(f"music sr: expected a whole number of Hz, found {rate!r}")
            source = "audio array"
            y = _audio.load_audio(np.asarray(music), int(rate), source_sr=int(rate))
        feats = _audio.music_features(y, rate)
        pcm, scale = to_pcm(y)
        return cls(pcm, int(rate), np.asarray(feats, np.float32), source, scale)

    @classmethod
    def from_features(cls, features, source: str = "features") -> "Music":
        """Features only (no audio): enough for every part but the spectrogram encoder and the
        soundtrack, which say so when asked."""
        f = real_array(source, features).astype(np.float32)
        if f.ndim != 2 or f.shape[1] != _audio.N_MUSIC_FEATURES:
            raise DataError(f"{source}: expected (T, {_audio.N_MUSIC_FEATURES}) music features at "
                            f"30 fps, found shape {f.shape}")
        check_finite(source, f)
        return cls(np.zeros(0, np.int16), 0, f, source)

    @classmethod
    def with_features(cls, music, features, sr: int | None = None,
                      source: str | None = None) -> "Music":
        """A ``Music`` whose ``features`` are ``[35 librosa | D precomputed]`` (T, 35 + D): the
        music (a path, samples at ``sr`` or a ``Music``) decoded as ``load`` does, and
        ``features`` (T', D) at 30 fps (e.g. Jukebox's, cached by EDGE or Lodge; cropped or
        edge-padded to T). For a diffusion model trained with ``--features``; the librosa
        columns stay first, so beats and the onset envelope read as before."""
        from .data.features import combine
        base = cls.load(music, sr)
        f = real_array(source or "features", features)
        if f.ndim != 2 or f.shape[0] == 0 or f.shape[1] == 0:
            raise DataError(f"{source or 'features'}: expected (T, D) music features at 30 fps, "
                            f"found shape {f.shape}")
        check_finite(source or "features", f)
        base_feats = base.features[:, :_audio.N_MUSIC_FEATURES]
        return cls(base.pcm, base.sr, combine(base_feats, f), base.source, base.pcm_scale)

    # ---- what the parts read ---------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        """T, frames at 30 fps."""
        return len(self.features)

    @property
    def duration(self) -> float:
        """Seconds covered by the features (T / 30)."""
        return self.n_frames / _audio.FEATURE_FPS

    @property
    def has_audio(self) -> bool:
        return self.sr > 0 and len(self.pcm) > 0

    @property
    def beat_times(self) -> np.ndarray:
        """(B,) beat times in seconds: the frames of the features' one-hot beat column."""
        return np.flatnonzero(self.features[:, _audio.BEAT_COLUMN] > 0.5) / _audio.FEATURE_FPS

    def _tracked(self, tracker: str) -> tuple[np.ndarray, np.ndarray]:
        key = ("beats", tracker)
        if key not in self._derived:
            from . import beats
            env = self.features[:, 0]
            if tracker == "fixed":                       # the features' own beat column
                frames = np.flatnonzero(self.features[:, _audio.BEAT_COLUMN] > 0.5)
                tempo = beats.estimate_tempo(env, _audio.FEATURE_FPS) if env.any() \
                    else np.zeros(1)
                times = frames / _audio.FEATURE_FPS
            else:
                frames, tempo = beats.beat_frames(env, _audio.FEATURE_FPS, tracker=tracker)
                times = frames / _audio.FEATURE_FPS
                if self.has_audio and len(times) >= 2:   # off-beat lock: the kick drum decides
                    from .beat_phase import fix_phase, kick_onsets
                    kicks = kick_onsets(self.pcm, self.sr, _audio.FEATURE_FPS, len(env))
                    times, rho = fix_phase(times, kicks, _audio.FEATURE_FPS)
                    self._derived["offbeat_ratio"] = rho
            times = np.maximum(times - beats.TRACKER_LAG_S, 0.0)
            self._derived[key] = (times, tempo)
        return self._derived[key]

    def dance_beats(self, tracker: str = "dynamic") -> np.ndarray:
        """(B,) beat times in seconds from the onset envelope (column 0 of the features):
        ``"dynamic"`` a local tempo per frame (follows tempo changes), its phase checked against
        the kick drum when the audio is there (``mrdlib.beat_phase``: beats locked onto the
        off-beats move half a beat), ``"fixed"`` the features' beat column (one tempo per song,
        as tracked); both moved earlier by ``beats.TRACKER_LAG_S``, the tracker's measured lag
        behind the true beats. Cached."""
        return self._tracked(tracker)[0]

    def tempo(self, tracker: str = "dynamic") -> np.ndarray:
        """The tempo behind ``dance_beats(tracker)``: (1,) or (T,) BPM. Cached."""
        return self._tracked(tracker)[1]

    def audio_at(self, rate: int) -> np.ndarray:
        """(N',) the samples at ``rate`` Hz (resampled once, then cached)."""
        if not self.has_audio:
            raise DataError(f"{self.source}: this part needs the audio, but only features were "
                            f"given (pass the music file or samples with their sr)")
        if rate == self.sr:
            return self.audio
        if rate not in self._derived:
            self._derived[rate] = _audio.load_audio(self.audio, rate, source_sr=self.sr)
        return self._derived[rate]

    def __len__(self) -> int:
        return self.n_frames
