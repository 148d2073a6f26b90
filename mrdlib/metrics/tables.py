"""Result tables in the paper's format (MotionRAG-Diff Sec. 4, Tables 1 and 2).

The paper's tables group their columns under a two-row header (*Motion Quality*: FID_k, FID_g;
*Motion Diversity*: Div_k, Div_g; then BAS, and PFC where the protocol has it), print an arrow
beside each metric (↓ lower is better, ↑ higher is better, → closer to the ground truth is
better, as the field prints it for diversity) and mark the best value of each column in bold and
the runner-up underlined.

This module renders such a table from two kinds of rows, kept in separate blocks:

- **published rows**: the numbers of the paper's Table 1 (AIST++) and Table 2 (FineDance), in
  ``TABLE1_AISTPP`` and ``TABLE2_FINEDANCE``. The values themselves are named once, in
  ``mrdlib.metrics.evaluate.PUBLISHED_AISTPP`` / ``PUBLISHED_FINEDANCE``; a row (or a cell) we
  have no source for is kept **empty** and listed in the table's notes as not transcribed;
- **our rows**: an ``EvaluationTable`` from ``metrics.evaluate`` on the course's data.

The two blocks come from different data and are **never ranked together**: best and runner-up are
marked within each block, among that block's rows (published among published, ours among ours).
Ranking across blocks would compare a synthetic test set with AIST++'s. The "Ground Truth" row of
a block is its reference (the target of the → columns) and is not ranked itself.

Marking rule, per block and column: values are compared as printed (rounded to the column's
digits); a column is marked only where at least two rows have a value, a runner-up only where at
least three do and a single row is best (ties share the mark); the → columns need the block's
Ground Truth value.

    t = paper_table(TABLE1_AISTPP, ours=metrics.evaluate(...))
    t.to_markdown(); t.to_html(); display(t)          # a notebook shows the HTML form
"""
from __future__ import annotations

import html
import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

from ..errors import DataError
from .evaluate import DIGITS, PUBLISHED_AISTPP, PUBLISHED_FINEDANCE, EvaluationTable
from .protocols import get_protocol

#: The arrow printed beside a metric, by which way is better.
ARROWS = {"lower": "↓", "higher": "↑", "closer": "→"}
#: What each arrow means (the table's notes).
ARROW_MEANING = {"lower": "lower is better", "higher": "higher is better",
                 "closer": "closer to the block's Ground Truth is better"}
#: Mark names: "best" is bold, "second" (the runner-up) underlined.
MARKS = ("best", "second")


@dataclass(frozen=True)
class TableColumn:
    """One metric column: its key in the rows, its label, which way is better (``ARROWS``),
    the header group it sits under (None: a column of its own) and the decimals printed."""

    key: str
    label: str
    better: str
    group: str | None
    digits: int

    def __post_init__(self):
        if self.better not in ARROWS:
            raise DataError(f"TableColumn {self.key!r}: better: expected one of {list(ARROWS)}, "
                            f"found {self.better!r}")

    @property
    def heading(self) -> str:
        return f"{self.label} {ARROWS[self.better]}"


#: The paper's columns: Motion Quality, Motion Diversity, BAS; PFC last (EDGE's score);
#: decimals as ``evaluate.DIGITS`` prints them.
PAPER_COLUMNS = tuple(TableColumn(key, key, better, group, DIGITS[key]) for key, better, group in (
    ("FID_k", "lower", "Motion Quality"), ("FID_g", "lower", "Motion Quality"),
    ("Div_k", "closer", "Motion Diversity"), ("Div_g", "closer", "Motion Diversity"),
    ("BAS", "higher", None), ("PFC", "lower", None)))
COLUMN_KEYS = tuple(c.key for c in PAPER_COLUMNS)


# ---- the published rows -------------------------------------------------------------------------

@dataclass(frozen=True)
class PublishedRow:
    """A method's published numbers ({column: value}; None = not transcribed) and their source
    ("" for a row nothing was transcribed of)."""

    name: str
    values: Mapping = field(default_factory=dict)
    source: str = ""

    def value(self, key: str):
        return self.values.get(key)


@dataclass(frozen=True)
class PublishedTable:
    """One of the paper's tables: its rows in the paper's order (each with its source), the data
    set and protocol it was computed with, where the values are stored (``source``), and notes
    printed under it."""

    title: str
    dataset: str
    protocol: str
    bas_variant: str
    rows: tuple
    source: str
    notes: tuple = ()

    def not_transcribed(self, keys: Sequence[str] = COLUMN_KEYS) -> list:
        """``(row, column)`` pairs left empty, in table order."""
        return [(r.name, k) for r in self.rows for k in keys if r.value(k) is None]


def _row(name: str, values, source: str) -> PublishedRow:
    return PublishedRow(name, {k: values.get(k) for k in COLUMN_KEYS}, source)


def _empty(name: str) -> PublishedRow:
    return PublishedRow(name, {k: None for k in COLUMN_KEYS}, "")


_A, _F = PUBLISHED_AISTPP.rows, PUBLISHED_FINEDANCE.rows
_PFC_NOTE = ("PFC of Ground Truth and EDGE: from EDGE's paper (its own test setting), not from "
             "the Bailando-protocol evaluation of the other columns.")
_GT_AGAIN = _A["Ground Truth (recomputed)"]
_RECOMPUTED_NOTE = ("Ground Truth recomputed by a third party with the released code and data: "
                    + " / ".join(f"{k} {_GT_AGAIN[k]}" for k in COLUMN_KEYS
                                 if _GT_AGAIN.get(k) is not None) + ".")

#: MotionRAG-Diff's Table 1 (AIST++, Bailando protocol), rows in the paper's order.
TABLE1_AISTPP = PublishedTable(
    title="Table 1: AIST++", dataset="AIST++ test set", protocol="bailando",
    bas_variant="bailando",
    rows=(
        _row("Ground Truth", _A["Ground Truth (published)"],
             "Siyao et al. (Bailando, CVPR 2022) as published, PFC from Tseng et al. (EDGE, "
             "CVPR 2023)"),
        _empty("Li et al."),
        _row("DanceNet", _A["DanceNet"], "as published in Siyao et al. (Bailando, CVPR 2022), "
             "Table 1"),
        _row("DanceRevolution", _A["DanceRevolution"], "as published in Siyao et al. (Bailando, "
             "CVPR 2022), Table 1"),
        _row("FACT", _A["FACT"], "as published in Siyao et al. (Bailando, CVPR 2022), Table 1"),
        _row("Bailando", _A["Bailando"], "Siyao et al. (Bailando, CVPR 2022)"),
        _row("EDGE", _A["EDGE"], "Tseng et al. (EDGE, CVPR 2023), PFC from the same paper"),
        _row("MotionRAG-Diff stage 1", _A["MotionRAG-Diff stage 1"],
             "Huang, Zhang, Zhang (MotionRAG-Diff, 2025), Table 1"),
        _row("MotionRAG-Diff stage 2", _A["MotionRAG-Diff stage 2"],
             "Huang, Zhang, Zhang (MotionRAG-Diff, 2025), Table 1"),
    ),
    source="mrdlib.metrics.evaluate.PUBLISHED_AISTPP",
    notes=(_PFC_NOTE, _RECOMPUTED_NOTE),
)

#: MotionRAG-Diff's Table 2 (FineDance, Lodge protocol), rows in the paper's order.
TABLE2_FINEDANCE = PublishedTable(
    title="Table 2: FineDance", dataset="FineDance test set", protocol="lodge",
    bas_variant="lodge",
    rows=(
        _empty("Ground Truth"),
        _empty("FACT"),
        _empty("MNET"),
        _empty("Bailando"),
        _empty("EDGE"),
        _empty("Lodge"),
        _row("MotionRAG-Diff stage 1", _F["MotionRAG-Diff stage 1"],
             "Huang, Zhang, Zhang (MotionRAG-Diff, 2025), Table 2"),
        _row("MotionRAG-Diff stage 2", _F["MotionRAG-Diff stage 2"],
             "Huang, Zhang, Zhang (MotionRAG-Diff, 2025), Table 2"),
    ),
    source="mrdlib.metrics.evaluate.PUBLISHED_FINEDANCE",
    notes=("Without a transcribed Ground Truth row the → columns carry no marks.",),
)


# ---- ranking ------------------------------------------------------------------------------------

def _finite(v) -> bool:
    return v is not None and math.isfinite(float(v))


def rank_column(values: Mapping, better: str, *, reference=None, digits: int = 2) -> dict:
    """{row: "best" | "second"} for one column of one block (see the module's marking rule).

    ``values``: {row: value or None} of the rows to rank (the reference row left out);
    ``better``: "lower", "higher" or "closer" (to ``reference``); values are compared rounded to
    ``digits``, as printed."""
    if better not in ARROWS:
        raise DataError(f"rank_column: better: expected one of {list(ARROWS)}, found {better!r}")
    if better == "closer" and not _finite(reference):
        return {}
    score = {}
    for name, v in values.items():
        if not _finite(v):
            continue
        v = round(float(v), digits)
        if better == "lower":
            score[name] = v
        elif better == "higher":
            score[name] = -v
        else:
            score[name] = round(abs(v - round(float(reference), digits)), digits + 2)
    if len(score) < 2:
        return {}
    levels = sorted(set(score.values()))
    marks = {n: "best" for n, s in score.items() if s == levels[0]}
    if len(score) >= 3 and len(marks) == 1 and len(levels) > 1:
        marks.update({n: "second" for n, s in score.items() if s == levels[1]})
    return marks


def _decimals(v: float) -> int:
    text = repr(float(v))
    return 0 if "e" in text or "." not in text else len(text.split(".")[1])


def _cell(v, digits: int, missing: str, as_published: bool = False) -> str:
    """A value rounded to ``digits`` decimals (three significant digits in exponent form from
    1e5 on); ``as_published``: never fewer decimals than the value was published with."""
    if v is None:
        return missing
    v = float(v)
    if not math.isfinite(v):
        return str(v)
    if abs(v) >= 1e5:
        return f"{v:.3g}"
    if as_published:
        digits = max(digits, _decimals(v))
    return f"{v:.{digits}f}"


# ---- the rendered table -------------------------------------------------------------------------

@dataclass
class TableBlock:
    """Rows ranked among themselves: a label, {row: {column: value}}, whether they are
    published, their reference row, the text printed for a missing value and the marks."""

    label: str
    rows: dict
    published: bool
    reference: str | None
    missing: str
    marks: dict = field(default_factory=dict)       # {column key: {row: "best" | "second"}}


@dataclass
class PaperTable:
    """A results table in the paper's format (see the module doc); ``to_markdown``,
    ``to_html``; in a notebook it displays as HTML."""

    title: str
    columns: tuple
    blocks: list
    notes: list

    def mark(self, block: int, row: str, key: str):
        """"best", "second" or None for one cell."""
        return self.blocks[block].marks.get(key, {}).get(row)

    def _cells(self, block: TableBlock, row: str, style: str) -> list:
        out = []
        for c in self.columns:
            text = _cell(block.rows[row].get(c.key), c.digits, block.missing, block.published)
            m = block.marks.get(c.key, {}).get(row)
            if style == "markdown":
                text = f"**{text}**" if m == "best" else f"<u>{text}</u>" if m == "second" else text
            else:
                text = html.escape(text)
                text = f"<b>{text}</b>" if m == "best" else f"<u>{text}</u>" if m == "second" \
                    else text
            out.append(text)
        return out

    def groups(self) -> list:
        """[(group or None, [columns])] in column order, neighbours of one group merged."""
        out = []
        for c in self.columns:
            if c.group is not None and out and out[-1][0] == c.group:
                out[-1][1].append(c)
            else:
                out.append((c.group, [c]))
        return out

    def to_markdown(self) -> str:
        """Markdown: a group row, then the metric row with arrows (markdown tables have one
        header row, so the metric row is the table's first row, in bold), a block label row
        before each block, **best** and <u>runner-up</u>, notes under the table."""
        n = len(self.columns)
        group_cells = []
        for group, cols in self.groups():
            group_cells += [group or ""] + [""] * (len(cols) - 1)
        lines = [f"**{self.title}**", "",
                 "| Method | " + " | ".join(group_cells) + " |",
                 "|:---|" + "---:|" * n,
                 "| | " + " | ".join(f"**{c.heading}**" for c in self.columns) + " |"]
        for block in self.blocks:
            lines.append(f"| *{block.label}* |" + " |" * n)
            for row in block.rows:
                lines.append(f"| {row} | " + " | ".join(self._cells(block, row, "markdown"))
                             + " |")
        return "\n".join(lines + [""] + [f"- {note}" for note in self.notes])

    def to_html(self) -> str:
        """HTML: a two-row header (groups spanning their metrics, single metrics spanning both
        rows), one ``tbody`` per block opened by its label, <b>best</b> and <u>runner-up</u>."""
        n = len(self.columns) + 1
        top, sub = ['<th rowspan="2" style="text-align:left">Method</th>'], []
        for group, cols in self.groups():
            if group is None:
                top += [f'<th rowspan="2">{html.escape(c.heading)}</th>' for c in cols]
            else:
                top.append(f'<th colspan="{len(cols)}">{html.escape(group)}</th>')
                sub += [f"<th>{html.escape(c.heading)}</th>" for c in cols]
        parts = ['<table class="mrd-paper-table">',
                 f"<caption>{html.escape(self.title)}</caption>",
                 "<thead>", "<tr>" + "".join(top) + "</tr>", "<tr>" + "".join(sub) + "</tr>",
                 "</thead>"]
        for block in self.blocks:
            parts.append('<tbody style="border-top: 2px solid black">')
            parts.append(f'<tr><th colspan="{n}" style="text-align:left"><i>'
                         f"{html.escape(block.label)}</i></th></tr>")
            for row in block.rows:
                cells = "".join(f"<td>{c}</td>" for c in self._cells(block, row, "html"))
                parts.append(f'<tr><td style="text-align:left">{html.escape(row)}</td>{cells}'
                             "</tr>")
            parts.append("</tbody>")
        parts.append("</table>")
        parts.append("<ul>" + "".join(f"<li>{html.escape(note)}</li>" for note in self.notes)
                     + "</ul>")
        return "\n".join(parts)

    def _repr_html_(self) -> str:
        return self.to_html()

    def __str__(self) -> str:
        return self.to_markdown()


def _marks(rows: dict, columns, reference: str | None) -> dict:
    ref = rows.get(reference, {}) if reference else {}
    ranked = {name: vals for name, vals in rows.items() if name != reference}
    return {c.key: rank_column({n: v.get(c.key) for n, v in ranked.items()}, c.better,
                               reference=ref.get(c.key), digits=c.digits) for c in columns}


def _missing_note(table: PublishedTable, columns) -> str | None:
    keys = [c.key for c in columns]
    empty_rows = [r.name for r in table.rows if all(r.value(k) is None for k in keys)]
    by_col = {}
    for name, k in table.not_transcribed(keys):
        if name not in empty_rows:
            by_col.setdefault(k, []).append(name)
    parts = []
    if empty_rows:
        parts.append(", ".join(empty_rows) + " (every column)")
    parts += [f"{k} of {', '.join(names)}" for k, names in by_col.items()]
    if not parts:
        return None
    return ("Empty cells: not transcribed (no source for the value was available to the course): "
            + "; ".join(parts) + ".")


def paper_table(published: PublishedTable | None = None, ours=None, *,
                ours_rows: Sequence[str] | None = None, ours_label: str | None = None,
                columns: Sequence[TableColumn] = PAPER_COLUMNS, reference: str = "Ground Truth",
                title: str | None = None) -> PaperTable:
    """A table in the paper's format: the ``published`` rows (``TABLE1_AISTPP``, ...) as one
    block, ``ours`` (an ``EvaluationTable``, or {row: {column: value}}) as another, each ranked
    among itself only (module doc). ``ours_rows`` picks and orders our rows (default: all);
    ``reference``: the row each block's → columns are measured against."""
    columns = tuple(columns)
    if published is None and ours is None:
        raise DataError("paper_table: expected published rows, our rows or both, found neither")
    blocks, notes = [], []
    if published is not None:
        rows = {r.name: dict(r.values) for r in published.rows}
        blocks.append(TableBlock(f"Published ({published.dataset}, {published.protocol} "
                                 f"protocol, BAS variant {published.bas_variant})",
                                 rows, True, reference if reference in rows else None, "",
                                 _marks(rows, columns, reference)))
    if ours is not None:
        if isinstance(ours, EvaluationTable):
            rows_in, caption = ours.rows, ours.caption
            p = get_protocol(ours.protocol)
            proto = (f"the published tables' metric code on other data (protocol {p.name}, BAS "
                     f"variant {ours.bas_variant})" if p.comparable else
                     f"protocol {p.name}, BAS variant {ours.bas_variant}: {p.label}")
        elif isinstance(ours, Mapping):
            rows_in, caption, proto = ours, "", ""
        else:
            raise DataError(f"paper_table: ours: expected an EvaluationTable or a mapping of "
                            f"rows, found {type(ours).__name__}")
        names = list(rows_in) if ours_rows is None else list(ours_rows)
        unknown = [n for n in names if n not in rows_in]
        if unknown:
            raise DataError(f"paper_table: ours_rows: {unknown} not among our rows "
                            f"{list(rows_in)}")
        rows = {n: dict(rows_in[n]) for n in names}
        label = ours_label or ("Ours" + (f": {caption.rstrip('.')}" if caption else "")
                               + ("; different data, not comparable with the published rows"
                                  if published is not None else ""))
        blocks.append(TableBlock(label, rows, False, reference if reference in rows else None,
                                 "-", _marks(rows, columns, reference)))
        if proto:
            notes.append(f"Our rows: {proto}.")
    used = {c.better for c in columns}
    notes.insert(0, "Arrows: " + "; ".join(f"{ARROWS[b]} {ARROW_MEANING[b]}"
                                           for b in ARROWS if b in used) + ".")
    notes.insert(1, "Bold: best, underlined: runner-up, ranked within each block only "
                    f"({reference} is the reference and is not ranked).")
    if published is not None:
        missing = _missing_note(published, columns)
        notes += ([missing] if missing else []) + list(published.notes)
        notes.append("Sources: " + "; ".join(f"{r.name}: {r.source}" for r in published.rows
                                             if r.source) + ".")
    return PaperTable(title or (published.title if published is not None else "Results"),
                      columns, blocks, notes)
