"""Evaluation metrics of music-to-dance generation, exactly as the published tables compute them
(MotionRAG-Diff Sec. 4; each submodule's docstring states its part of the evaluation protocol).

- ``kinetic_features`` / ``geometric_features``: per-sequence feature vectors (72-D / 32-D).
- ``quality_metrics``: FID_k, FID_g, Div_k, Div_g of a generated set against a ground-truth pool.
- ``beat_align_score``: BAS (Bailando's direction; FACT's and LODGE's variants by name).
- ``pfc``: EDGE's physical foot contact score; ``foot_skating_ratio``: LODGE's.
- ``evaluate``: a table in the paper's format (markdown / JSON); ``PUBLISHED_AISTPP`` and
  ``PUBLISHED_FINEDANCE`` hold the published numbers.

``protocol="bailando"`` (default) keeps the public implementations' quirks so numbers compare with
the literature; ``protocol="corrected"`` fixes them and is labelled as not comparable.
Shapes: ``T`` frames, ``J`` joints (24 SMPL or 22 FineDance), metres, y-up; float64 throughout.
"""
from .beats import (
    BAS_VARIANTS,
    beat_align_score,
    joint_speed,
    mean_beat_align_score,
    motion_beats,
    music_beats,
)
from .cache import DEFAULT_CACHE, FeatureCache
from .evaluate import COLUMNS, PUBLISHED_AISTPP, PUBLISHED_FINEDANCE, EvaluationTable, evaluate
from .fid import diversity, feature_matrix, fid, normalise, quality_metrics
from .geometric import FEATURES as GEOMETRIC_FEATURES
from .geometric import geometric_features, geometric_tests
from .kinetic import kinetic_features
from .physics import foot_skating_ratio, pfc
from .protocols import PROTOCOLS, FeatureProtocol, MetricWarning, get_protocol, zero_start

__all__ = [
    "kinetic_features", "geometric_features", "geometric_tests", "GEOMETRIC_FEATURES",
    "quality_metrics", "fid", "diversity", "normalise", "feature_matrix",
    "beat_align_score", "mean_beat_align_score", "motion_beats", "music_beats", "joint_speed",
    "BAS_VARIANTS", "pfc", "foot_skating_ratio", "evaluate", "EvaluationTable", "COLUMNS",
    "PUBLISHED_AISTPP", "PUBLISHED_FINEDANCE", "FeatureCache", "DEFAULT_CACHE", "PROTOCOLS",
    "FeatureProtocol", "MetricWarning", "get_protocol", "zero_start",
]
