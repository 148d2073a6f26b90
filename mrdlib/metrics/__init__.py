"""Evaluation metrics of music-to-dance generation, exactly as the published tables compute them
(MotionRAG-Diff Sec. 4; each submodule's docstring states its part of the evaluation protocol).

- ``kinetic_features`` / ``geometric_features``: per-sequence feature vectors (72-D / 32-D).
- ``quality_metrics``: FID_k, FID_g, Div_k, Div_g of a generated set against a ground-truth pool.
- ``beat_align_score``: BAS (Bailando's direction; FACT's and LODGE's variants by name).
- ``pfc``: EDGE's physical foot contact score; ``foot_skating_ratio``: LODGE's.
- Following the music and keeping the feet planted (not in the published tables):
  ``beat_alignment_report`` / ``bas_shift_control`` (BAS against the same dance shifted against
  the music), ``energy_correlation`` / ``energy_curves`` (per-second motion vs music energy),
  ``planted_foot_speed`` (feet sliding while on the floor), ``below_floor_fraction``.
- ``evaluate``: a table of results (markdown / JSON); ``PUBLISHED_AISTPP`` and
  ``PUBLISHED_FINEDANCE`` hold the published numbers.
- ``paper_table``: Tables 1 and 2 in the paper's format (grouped header, arrows, best and
  runner-up marked within the published rows and within ours); ``TABLE1_AISTPP`` and
  ``TABLE2_FINEDANCE`` are the paper's rows, empty where a value was not transcribed.

``protocol="bailando"`` (default) keeps the public implementations' quirks so numbers compare with
the literature; ``protocol="corrected"`` fixes them and is labelled as not comparable.
Shapes: ``T`` frames, ``J`` joints (24 SMPL or 22 FineDance), metres, y-up; float64 throughout.
"""
from .beats import (
    BAS_VARIANTS,
    BeatAlignment,
    bas_shift_control,
    beat_align_score,
    beat_alignment_report,
    energy_correlation,
    energy_curves,
    joint_speed,
    mean_beat_align_score,
    motion_beats,
    music_beats,
    on_beat_reference,
    shift_offsets,
)
from .cache import DEFAULT_CACHE, FeatureCache
from .evaluate import COLUMNS, PUBLISHED_AISTPP, PUBLISHED_FINEDANCE, EvaluationTable, evaluate
from .fid import diversity, feature_matrix, fid, normalise, quality_metrics
from .geometric import FEATURES as GEOMETRIC_FEATURES
from .geometric import geometric_features, geometric_tests
from .kinetic import kinetic_features
from .physics import below_floor_fraction, foot_skating_ratio, pfc, planted_foot_speed
from .protocols import PROTOCOLS, FeatureProtocol, MetricWarning, get_protocol, zero_start
from .tables import (
    PAPER_COLUMNS,
    TABLE1_AISTPP,
    TABLE2_FINEDANCE,
    PaperTable,
    PublishedTable,
    paper_table,
)

__all__ = [
    "kinetic_features", "geometric_features", "geometric_tests", "GEOMETRIC_FEATURES",
    "quality_metrics", "fid", "diversity", "normalise", "feature_matrix",
    "beat_align_score", "mean_beat_align_score", "motion_beats", "music_beats", "joint_speed",
    "BAS_VARIANTS", "pfc", "foot_skating_ratio", "evaluate", "EvaluationTable", "COLUMNS",
    "PUBLISHED_AISTPP", "PUBLISHED_FINEDANCE", "FeatureCache", "DEFAULT_CACHE", "PROTOCOLS",
    "FeatureProtocol", "MetricWarning", "get_protocol", "zero_start",
    "bas_shift_control", "beat_alignment_report", "BeatAlignment", "shift_offsets",
    "on_beat_reference",
    "energy_correlation", "energy_curves", "planted_foot_speed", "below_floor_fraction",
    "paper_table", "PaperTable", "PublishedTable", "PAPER_COLUMNS", "TABLE1_AISTPP",
    "TABLE2_FINEDANCE",
]
