"""The evaluation table in the paper's format: rows of methods, columns FID_k, FID_g, Div_k, Div_g,
BAS, PFC (MotionRAG-Diff Sec. 4, Tables 1-2), as markdown and JSON; plus the published tables.

``evaluate`` scores each row's generated set against one ground-truth pool (normalised by that pool,
its features cached per sequence). By convention the "Ground Truth" row is the real dances of the
evaluation set treated as a generated set; the pool is all real motions.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from ..errors import DataError
from .beats import get_variant, mean_beat_align_score
from .cache import DEFAULT_CACHE, FeatureCache
from .fid import prepare_sequences, quality_metrics
from .physics import pfc
from .protocols import get_protocol

COLUMNS = ("FID_k", "FID_g", "Div_k", "Div_g", "BAS", "PFC")
#: Decimals per column, as the papers print them.
DIGITS = {"FID_k": 2, "FID_g": 2, "Div_k": 2, "Div_g": 2, "BAS": 4, "PFC": 3}
#: Which way is better (Div: closer to the ground truth's).
DIRECTIONS = {"FID_k": "lower", "FID_g": "lower", "Div_k": "closer to GT", "Div_g": "closer to GT",
              "BAS": "higher", "PFC": "lower"}


@dataclass
class EvaluationTable:
    """Rows (method name -> {column: value or None}) with the protocol that produced them."""

    rows: dict
    protocol: str = "bailando"
    bas_variant: str = "bailando"
    caption: str = ""
    source: str = ""
    columns: tuple = field(default=COLUMNS)

    def value(self, row: str, column: str):
        return self.rows[row].get(column)

    def to_markdown(self) -> str:
        """A GitHub markdown table, numbers rounded as the papers print them, '-' where missing,
        three significant digits in exponent form from 1e5 on (an exploded FID stays readable)."""
        head = "| method | " + " | ".join(self.columns) + " |"
        rule = "|---|" + "---:|" * len(self.columns)
        lines = [head, rule]
        for name, vals in self.rows.items():
            cells = []
            for c in self.columns:
                v = vals.get(c)
                cells.append(_cell(v, DIGITS.get(c, 3)))
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        notes = [self.caption] if self.caption else []
        notes.append(f"{get_protocol(self.protocol).label}; BAS variant {self.bas_variant}.")
        if self.source:
            notes.append(f"Source: {self.source}")
        return "\n".join(lines + [""] + notes)

    def to_dict(self) -> dict:
        return {"columns": list(self.columns), "rows": self.rows, "protocol": self.protocol,
                "comparable": get_protocol(self.protocol).comparable,
                "bas_variant": self.bas_variant, "caption": self.caption, "source": self.source}

    def to_json(self, indent: int = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent)

    @classmethod
    def from_dict(cls, d: dict) -> "EvaluationTable":
        return cls(rows=d["rows"], protocol=d.get("protocol", "bailando"),
                   bas_variant=d.get("bas_variant", "bailando"), caption=d.get("caption", ""),
                   source=d.get("source", ""), columns=tuple(d.get("columns", COLUMNS)))


def _cell(v, digits: int) -> str:
    if v is None:
        return "-"
    return f"{v:.3g}" if abs(v) >= 1e5 else f"{v:.{digits}f}"


def _beats_for(name: str, n: int, music_beats):
    if music_beats is None:
        return None
    beats = music_beats[name] if isinstance(music_beats, dict) else music_beats
    beats = list(beats)
    if len(beats) != n:
        raise DataError(f"music_beats for row {name!r}: expected one beat array per sequence "
                        f"({n}), found {len(beats)}")
    return beats


def evaluate(rows: dict, ground_truth, *, music_beats=None, fps: float = 60,
             protocol: str = "bailando", bas_variant: str = "bailando",
             max_frames: int | None = None, caption: str = "",
             cache: FeatureCache | None = DEFAULT_CACHE, n_jobs: int = 1) -> EvaluationTable:
    """Score every row against the ground-truth pool.

    rows: {name: list of (T_i, J, 3) joint arrays at ``fps``}, in table order (e.g. "Ground Truth",
        baselines, "Stage 1", "Stage 2"); each row needs at least two sequences.
    ground_truth: the pool, a list of (T_i, J, 3) arrays at ``fps`` (normalisation and FID
        reference).
    music_beats: None (no BAS column), one list of beat-time arrays (seconds) shared by all rows
        (sequence i of every row danced to music i), or {name: list} per row.
    max_frames: crop generated sequences for FID/Div (Bailando: 1200 frames at 60 fps).
    BAS uses each sequence at ``fps``; PFC resamples it to 30 fps. n_jobs: featurising threads.
    """
    get_protocol(protocol), get_variant(bas_variant)          # validate names early
    if not rows:
        raise DataError("rows: expected at least one {name: sequences} entry, found none")
    gt, q_fps = prepare_sequences(ground_truth, "ground_truth", fps, protocol)
    table = {}
    for name, seqs in rows.items():
        seqs = list(seqs)
        gen, _ = prepare_sequences(seqs, name, fps, protocol)      # at the protocol's rate
        q = quality_metrics(gen, gt, fps=q_fps, protocol=protocol, max_frames=max_frames,
                            cache=cache, n_jobs=n_jobs)
        beats = _beats_for(name, len(seqs), music_beats)
        q["BAS"] = None if beats is None else mean_beat_align_score(seqs, beats, fps, bas_variant)
        q["PFC"] = float(np.mean([pfc(s, fps) for s in seqs]))
        table[name] = q
    return EvaluationTable(table, protocol=get_protocol(protocol).name,
                           bas_variant=get_variant(bas_variant).name, caption=caption)


def _published(rows, caption, source, protocol="bailando", bas_variant="bailando"):
    return EvaluationTable({k: dict(zip(COLUMNS, v)) for k, v in rows.items()}, protocol=protocol,
                           bas_variant=bas_variant, caption=caption, source=source)


#: AIST++ (Bailando protocol) as published; PFC from EDGE's paper (its own test setting).
PUBLISHED_AISTPP = _published({
    "Ground Truth (published)": (17.10, 10.60, 8.19, 7.45, 0.2374, 1.332),
    "Ground Truth (recomputed)": (17.16, 10.66, 8.17, 7.49, 0.2247, None),
    "DanceNet": (69.18, 25.49, 2.86, 2.85, 0.1430, None),
    "DanceRevolution": (73.42, 25.92, 3.52, 4.87, 0.1950, None),
    "FACT": (35.35, 22.11, 5.94, 6.18, 0.2209, None),
    "Bailando": (28.16, 9.62, 7.83, 6.34, 0.2332, None),
    "Bailando++": (17.59, 10.10, 8.64, 6.50, 0.2720, None),
    "EDGE": (42.16, 22.12, 3.96, 4.61, 0.2334, 1.5363),
    "Lodge": (37.09, 18.79, 5.58, 4.85, 0.2423, None),
    "MotionRAG-Diff stage 1": (30.17, 19.80, 5.82, 6.07, 0.2874, None),
    "MotionRAG-Diff stage 2": (26.23, 17.66, 5.62, 3.79, 0.2545, None),
}, "AIST++, published numbers.",
    "Siyao et al. (Bailando, CVPR 2022, Table 1, also for DanceNet, DanceRevolution and FACT; "
    "Bailando++, TPAMI 2023), Tseng et al. (EDGE, CVPR 2023; "
    "PFC), Li et al. (Lodge, CVPR 2024), Huang, Zhang, Zhang (MotionRAG-Diff, 2025) Table 1; "
    "recomputed GT by a third party with the released code and data.")

#: FineDance (Lodge protocol) as published.
PUBLISHED_FINEDANCE = _published({
    "Lodge++": (40.77, 30.79, 5.53, 5.01, 0.2423, None),
    "MotionRAG-Diff stage 1": (10.51, 20.25, 10.67, 5.24, 0.2612, None),
    "MotionRAG-Diff stage 2": (32.25, 57.63, 8.94, 3.75, 0.2631, None),
}, "FineDance, published numbers.",
    "Li et al. (Lodge++, 2025), Huang, Zhang, Zhang (MotionRAG-Diff, 2025) Table 2.",
    protocol="lodge", bas_variant="lodge")
