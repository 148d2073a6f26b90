"""Multi-condition pairwise fusion (the paper's Sec. 3.3 contribution; its exact form is
unpublished, this design is ours).

Four conditions, each projected to width d and tagged with a learned type embedding:

    music      (B, T, 35)   EDGE's baseline music features (pluggable extractor)
    beats      (B, T, 3)    one-hot beat, distance to the nearest beat, beat phase
    candidates (B, K, N, C) top-k retrieved motions, pre-encoded by the frozen contrastive motion
                            encoder (N = T / 4 tokens each); zero-initialised projection, so at the
                            start of training the model sees no candidate content (plain EDGE)
    music_emb  (B, E)       the contrastive music embedding (one token)

Each fusion layer lets every condition's queries attend to the concatenated keys/values of all
the *other* conditions (pre-LN, residual, then a pre-LN feed-forward):

    h_c <- h_c + Attn_c(LN(h_c), LN([h_c' for c' != c]))
    h_c <- h_c + FF_c(LN(h_c))

The fused tokens ``[h_music | h_beats | h_candidates | h_music_emb]`` are the denoiser's
cross-attention memory; their mean joins the FiLM vector. The fusion does not see the noise level,
so a sampler computes it once per sample. In training each condition is independently replaced
by its learned null with probability ``cond_drop`` (classifier-free guidance).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from .layers import Attention, FeedForward, sinusoidal_embedding

#: The conditions, in the order their tokens appear in the memory.
CONDITIONS = ("music", "beats", "candidates", "music_emb")


@dataclass(frozen=True)
class FusionConfig:
    d: int = 64                 # width (EDGE's latent 512)
    heads: int = 4
    layers: int = 1             # pairwise fusion layers (1-2)
    ff: int = 128
    dropout: float = 0.0
    music_dim: int = 35         # mrdlib.audio.N_MUSIC_FEATURES
    beat_dim: int = 3
    candidate_dim: int = 32     # C of the frozen motion encoder's tokens
    candidate_stride: int = 4   # frames per candidate token (the encoder's downsampling)
    n_candidates: int = 3       # K
    emb_dim: int = 32           # E of the contrastive music embedding

    @classmethod
    def tiny(cls) -> "FusionConfig":
        return cls()

    @classmethod
    def paper(cls) -> "FusionConfig":
        return cls(d=512, heads=8, layers=2, ff=1024, dropout=0.1, candidate_dim=512,
                   n_candidates=5, emb_dim=512)


@dataclass
class FusionOutput:
    """memory (B, M, d) fused tokens; pooled (B, d) their mean; segments: condition -> slice of
    the memory; weights: condition -> (B, H, N_c, M - N_c) attention of its queries over the
    others' keys (last layer; only when asked)."""

    memory: torch.Tensor
    pooled: torch.Tensor
    segments: dict
    weights: dict | None = None


class PairwiseFusion(nn.Module):
    """forward(conds: dict of tensors, drop: dict name -> (B,) bool or None) -> FusionOutput.

    A condition missing from ``conds`` (or dropped for a row) is its learned null token(s).
    """

    def __init__(self, cfg: FusionConfig, max_frames: int = 4096):
        super().__init__()
        self.cfg = cfg
        d = cfg.d
        self.proj = nn.ModuleDict({
            "music": nn.Linear(cfg.music_dim, d),
            "beats": nn.Linear(cfg.beat_dim, d),
            "candidates": nn.Linear(cfg.candidate_dim, d),
            "music_emb": nn.Linear(cfg.emb_dim, d),
        })
        # Zero-initialised candidate branch: training starts as plain (music-conditioned) EDGE.
        nn.init.zeros_(self.proj["candidates"].weight)
        nn.init.zeros_(self.proj["candidates"].bias)
        self.type_emb = nn.Parameter(torch.randn(len(CONDITIONS), d) * 0.02)
        self.null = nn.Parameter(torch.randn(len(CONDITIONS), d) * 0.02)
        self.rank_emb = nn.Parameter(torch.randn(cfg.n_candidates, d) * 0.02)
        self.max_frames = max_frames
        self.norm_q = nn.ModuleList([nn.ModuleDict({c: nn.LayerNorm(d) for c in CONDITIONS})
                                     for _ in range(cfg.layers)])
        self.norm_kv = nn.ModuleList([nn.LayerNorm(d) for _ in range(cfg.layers)])
        self.attn = nn.ModuleList([nn.ModuleDict({c: Attention(d, cfg.heads, cfg.dropout)
                                                  for c in CONDITIONS})
                                   for _ in range(cfg.layers)])
        self.norm_ff = nn.ModuleList([nn.ModuleDict({c: nn.LayerNorm(d) for c in CONDITIONS})
                                      for _ in range(cfg.layers)])
        self.ff = nn.ModuleList([nn.ModuleDict({c: FeedForward(d, cfg.ff, cfg.dropout)
                                                for c in CONDITIONS})
                                 for _ in range(cfg.layers)])
        self.norm_out = nn.LayerNorm(d)

    # ---- tokens ----------------------------------------------------------------------------
    def _content(self, name, x, B, n_tokens, drop, device):
        """Projected content (B, N, d), or the null where dropped/missing."""
        null = self.null[CONDITIONS.index(name)].expand(B, n_tokens, -1)
        if x is None:
            return null
        h = self.proj[name](x)
        if drop is not None:
            h = torch.where(drop.to(device)[:, None, None], null, h)
        return h

    def tokens(self, conds: dict, drop: dict | None = None) -> dict:
        """condition -> (B, N_c, d) tokens (content or null, + type, + positions)."""
        drop = drop or {}
        cfg, d = self.cfg, self.cfg.d
        ref = next((v for v in conds.values() if v is not None), None)
        if ref is None:
            raise ValueError("PairwiseFusion: expected at least one condition tensor, found none")
        B, device = ref.shape[0], ref.device
        T = conds["music"].shape[1] if conds.get("music") is not None else conds["beats"].shape[1]
        frame_pos = sinusoidal_embedding(torch.arange(T, device=device), d)                 # (T, d)
        out = {}
        for name in ("music", "beats"):
            out[name] = (self._content(name, conds.get(name), B, T, drop.get(name), device)
                         + frame_pos)
        cand = conds.get("candidates")
        K, N = cfg.n_candidates, -(-T // cfg.candidate_stride)
        if cand is not None:
            if cand.dim() != 4 or cand.shape[1] != K or cand.shape[3] != cfg.candidate_dim:
                raise ValueError(f"candidates: expected (B, {K}, N, {cfg.candidate_dim}) encoded "
                                 f"tokens, found {tuple(cand.shape)}")
            N = cand.shape[2]
            # the frozen encoder's tokens have no fixed scale: standardise each token first
            cand = nn.functional.layer_norm(cand.reshape(B, K * N, cfg.candidate_dim),
                                            (cfg.candidate_dim,))
        # (N, d) token positions, then (K N, d) with the rank embeddings
        tok_pos = sinusoidal_embedding(torch.arange(N, device=device) * cfg.candidate_stride, d)
        pos = (tok_pos[None] + self.rank_emb[:, None]).reshape(K * N, d)
        out["candidates"] = (self._content("candidates", cand, B, K * N, drop.get("candidates"),
                                           device) + pos)
        emb = conds.get("music_emb")
        out["music_emb"] = self._content("music_emb", None if emb is None else emb[:, None], B, 1,
                                         drop.get("music_emb"), device)
        for i, name in enumerate(CONDITIONS):
            out[name] = out[name] + self.type_emb[i]
        return out

    # ---- pairwise attention ----------------------------------------------------------------
    def forward(self, conds: dict, drop: dict | None = None,
                return_weights: bool = False) -> FusionOutput:
        h = self.tokens(conds, drop)
        weights = {}
        for layer in range(self.cfg.layers):
            kv_norm = {c: self.norm_kv[layer](h[c]) for c in CONDITIONS}
            new = {}
            for c in CONDITIONS:
                # the other conditions' tokens, (B, M - N_c, d)
                others = torch.cat([kv_norm[o] for o in CONDITIONS if o != c], dim=1)
                want = return_weights and layer == self.cfg.layers - 1
                y = self.attn[layer][c](self.norm_q[layer][c](h[c]), others, return_weights=want)
                if want:
                    y, weights[c] = y
                x = h[c] + y
                new[c] = x + self.ff[layer][c](self.norm_ff[layer][c](x))
            h = new
        memory = self.norm_out(torch.cat([h[c] for c in CONDITIONS], dim=1))
        segments, start = {}, 0
        for c in CONDITIONS:
            segments[c] = slice(start, start + h[c].shape[1])
            start += h[c].shape[1]
        return FusionOutput(memory, memory.mean(1), segments, weights if return_weights else None)


def condition_attention_matrix(out: FusionOutput) -> torch.Tensor:
    """(4, 4) share of each condition's attention (rows: queries) spent on each other condition
    (columns: keys), averaged over batch, heads and query tokens; the diagonal is 0 by design."""
    if out.weights is None:
        raise ValueError("condition_attention_matrix: run the fusion with return_weights=True")
    sizes = {c: out.segments[c].stop - out.segments[c].start for c in CONDITIONS}
    mat = torch.zeros(len(CONDITIONS), len(CONDITIONS))
    for i, c in enumerate(CONDITIONS):
        w = out.weights[c].mean(dim=(0, 1, 2))                          # (M - N_c,)
        start = 0
        for j, o in enumerate(CONDITIONS):
            if o == c:
                continue
            mat[i, j] = w[start:start + sizes[o]].sum()
            start += sizes[o]
    return mat
