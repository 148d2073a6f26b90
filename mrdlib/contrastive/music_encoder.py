"""The music encoder of the contrastive model (paper Sec. 3.1): Wav2CLIP's shape followed by the
**adaptive layer**, plus a light variant over the 35-D music features for the tiny profile.

Credits: Wav2CLIP (Wu et al. 2022) for the spectrogram ResNet-18 + MLP head; the adaptive layer's
exact form is unpublished, ours is a residual MLP (``AdaptiveLayer``). Written from those
descriptions.

Shapes: ``B`` batch, ``S`` audio samples (16 kHz), ``F`` frequency bins (n_fft / 2 + 1 = 257),
``W`` window frames at 30 fps, ``E`` embedding size.

Two variants, chosen by ``MusicEncoderConfig.kind``:

- ``"spectrogram"`` (Wav2CLIP): audio (B, S) -> log power spectrogram (torch.stft, n_fft 512,
  hop 353) -> 1-channel ResNet-18 -> average pool -> MLP head -> adaptive layer -> (B, E).
- ``"features"`` (light): 35-D music features (B, W, 35) -> standardise -> the same 1-D conv
  backbone as the motion encoder -> time-mean -> MLP head -> adaptive layer -> (B, E).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..audio import SPECTROGRAM_SR as SPEC_SR  # Wav2CLIP's sample rate
from ..errors import DataError
from .motion_encoder import ConvBackbone1D, EmbeddingHead

N_MUSIC_FEATURES = 35          # EDGE's baseline features (mrdlib.audio.N_MUSIC_FEATURES)
SPEC_N_FFT = 512
SPEC_HOP = 353
MUSIC_KINDS = ("features", "spectrogram")


@dataclass(frozen=True)
class MusicEncoderConfig:
    """``kind``: "features" (light, 35-D features) or "spectrogram" (Wav2CLIP-shaped ResNet)."""

    kind: str = "features"
    width: int = 64             # features: channels of the 1-D conv stack
    down_t: int = 2
    depth: int = 3
    dilation_growth: int = 3
    dropout: float = 0.1
    resnet_width: int = 16      # spectrogram: channels of the first ResNet stage (ResNet-18: 64)
    head_dim: int = 64          # Wav2CLIP's MLP head size (512 in the paper's model)
    embed_dim: int = 64         # E
    n_moments: int = 0          # features: temporal moments beside the time-mean (EmbeddingHead)

    def __post_init__(self):
        if self.kind not in MUSIC_KINDS:
            raise DataError(f"MusicEncoderConfig.kind: expected one of {MUSIC_KINDS}, "
                            f"found {self.kind!r}")

    @classmethod
    def tiny(cls) -> "MusicEncoderConfig":
        return cls(kind="features", width=32, head_dim=32, embed_dim=64, n_moments=4)

    @classmethod
    def paper(cls) -> "MusicEncoderConfig":
        return cls(kind="spectrogram", width=512, dropout=0.2, resnet_width=64, head_dim=512,
                   embed_dim=512)


def log_power_spectrogram(audio: torch.Tensor) -> torch.Tensor:
    """(B, S) audio at 16 kHz -> (B, 257, S // 353 + 1) natural-log power spectrogram
    (Hann window, n_fft 512, hop 353, centred frames), as Wav2CLIP reads its input."""
    window = torch.hann_window(SPEC_N_FFT, device=audio.device, dtype=audio.dtype)
    spec = torch.stft(audio, SPEC_N_FFT, hop_length=SPEC_HOP, window=window, center=True,
                      return_complex=True)
    return torch.log(spec.abs().pow(2).clamp_min(1e-10))


class AdaptiveLayer(nn.Module):
    """The paper's adaptive layer (trained from scratch on top of the pre-trained audio model):
    y = x + Linear(GELU(Linear(LayerNorm(x)))), then a projection to E. (B, H) -> (B, E)."""

    def __init__(self, dim: int, embed_dim: int):
        super().__init__()
        self.block = nn.Sequential(nn.LayerNorm(dim), nn.Linear(dim, dim), nn.GELU(),
                                   nn.Linear(dim, dim))
        self.out = nn.Linear(dim, embed_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(x + self.block(x))


class BasicBlock(nn.Module):
    """ResNet-18's basic block: two 3x3 convs with BatchNorm, identity or 1x1 shortcut."""

    def __init__(self, c_in: int, c_out: int, stride: int):
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(c_out)
        self.shortcut = nn.Identity() if stride == 1 and c_in == c_out else nn.Sequential(
            nn.Conv2d(c_in, c_out, 1, stride, bias=False), nn.BatchNorm2d(c_out))

    def forward(self, x):
        h = F.relu(self.bn1(self.conv1(x)))
        return F.relu(self.bn2(self.conv2(h)) + self.shortcut(x))


class SpectrogramResNet(nn.Module):
    """1-channel ResNet-18 over (B, 1, F, frames) -> (B, 8 * width) average-pooled (Wav2CLIP)."""

    def __init__(self, width: int):
        super().__init__()
        self.stem = nn.Sequential(nn.Conv2d(1, width, 7, 2, 3, bias=False), nn.BatchNorm2d(width),
                                  nn.ReLU(), nn.MaxPool2d(3, 2, 1))
        stages, c_in = [], width
        for i, c_out in enumerate([width, 2 * width, 4 * width, 8 * width]):
            stride = 1 if i == 0 else 2
            stages += [BasicBlock(c_in, c_out, stride), BasicBlock(c_out, c_out, 1)]
            c_in = c_out
        self.stages = nn.Sequential(*stages)
        self.out_dim = c_in

    def forward(self, spec: torch.Tensor) -> torch.Tensor:
        return self.stages(self.stem(spec)).mean(dim=(2, 3))


class MusicEncoder(nn.Module):
    """Music window -> L2-normalised embedding (B, E); the input kind follows ``config.kind``:
    (B, W, 35) music features, or (B, S) audio at 16 kHz."""

    def __init__(self, config: MusicEncoderConfig = MusicEncoderConfig()):
        super().__init__()
        self.config = c = config
        if c.kind == "features":
            self.backbone = ConvBackbone1D(N_MUSIC_FEATURES, c.width, c.width, c.down_t, c.depth,
                                           c.dilation_growth, c.dropout)
            self.head = EmbeddingHead(c.width, c.head_dim, c.n_moments)
            self.register_buffer("in_mean", torch.zeros(N_MUSIC_FEATURES))
            self.register_buffer("in_std", torch.ones(N_MUSIC_FEATURES))
        else:
            self.backbone = SpectrogramResNet(c.resnet_width)
            self.head = nn.Sequential(nn.Linear(self.backbone.out_dim, c.head_dim), nn.ReLU(),
                                      nn.Linear(c.head_dim, c.head_dim))          # Wav2CLIP's MLP
            self.register_buffer("in_mean", torch.zeros(1))                      # of the log power
            self.register_buffer("in_std", torch.ones(1))
        self.adaptive = AdaptiveLayer(c.head_dim, c.embed_dim)

    def _check(self, x) -> torch.Tensor:
        x = torch.as_tensor(x, dtype=torch.float32)
        if self.config.kind == "features":
            if x.ndim != 3 or x.shape[-1] != N_MUSIC_FEATURES:
                raise DataError(f"music windows: this encoder reads (B, W, {N_MUSIC_FEATURES}) "
                                f"music features, found shape {tuple(x.shape)}")
        elif x.ndim != 2 or x.shape[1] < SPEC_N_FFT:
            raise DataError(f"music windows: this encoder reads (B, S) audio at {SPEC_SR} Hz with "
                            f"S >= {SPEC_N_FFT}, found shape {tuple(x.shape)}")
        return x.to(self.in_mean.device)

    def prepare(self, x) -> torch.Tensor:
        """Raw input -> standardised network input: (B, 35, W) or (B, 1, F, frames)."""
        x = self._check(x)
        if self.config.kind == "features":
            return ((x - self.in_mean) / self.in_std).transpose(1, 2)
        return ((log_power_spectrogram(x) - self.in_mean) / self.in_std)[:, None]

    @torch.no_grad()
    def fit_input_stats(self, music) -> "MusicEncoder":
        """Fit the input standardisation on training windows (features: per feature; spectrogram:
        one mean/std of the log power)."""
        x = self._check(music)
        if self.config.kind == "features":
            flat = x.reshape(-1, N_MUSIC_FEATURES).double()
            self.in_mean.copy_(flat.mean(0).float())
            self.in_std.copy_(flat.std(0).clamp_min(1e-4).float())
        else:
            spec = log_power_spectrogram(x).double()
            self.in_mean.fill_(float(spec.mean()))
            self.in_std.fill_(max(float(spec.std()), 1e-4))
        return self

    def forward(self, x) -> torch.Tensor:
        """Raw music window(s) -> (B, E) unit-norm embedding."""
        h = self.head(self.backbone(self.prepare(x)))        # (B, head_dim)
        return F.normalize(self.adaptive(h), dim=-1)
