"""Tables in the paper's format (``mrdlib.metrics.tables``): the grouped header and arrows, best
and runner-up per column for lower-, higher- and closer-is-better metrics, published and our
rows ranked apart, and the published constants (values named once, empty where not transcribed).
"""
import math

import pytest

from mrdlib.errors import DataError
from mrdlib.metrics import tables
from mrdlib.metrics.evaluate import (
    COLUMNS,
    DIGITS,
    PUBLISHED_AISTPP,
    PUBLISHED_FINEDANCE,
    EvaluationTable,
)
from mrdlib.metrics.tables import (
    PAPER_COLUMNS,
    TABLE1_AISTPP,
    TABLE2_FINEDANCE,
    PublishedRow,
    PublishedTable,
    TableColumn,
    paper_table,
    rank_column,
)

SMALL = TableColumn("FID_k", "FID_k", "lower", "Quality", 2), \
    TableColumn("Div_k", "Div_k", "closer", "Diversity", 2), \
    TableColumn("BAS", "BAS", "higher", None, 4)

OURS = {"Ground Truth": {"FID_k": 1.0, "Div_k": 5.0, "BAS": 0.25},
        "A": {"FID_k": 3.0, "Div_k": 4.0, "BAS": 0.2},
        "B": {"FID_k": 2.0, "Div_k": 6.5, "BAS": 0.3},
        "C": {"FID_k": 9.0, "Div_k": 5.1, "BAS": None}}

GOLDEN_MD = """\
**Small**

| Method | Quality | Diversity |  |
|:---|---:|---:|---:|
| | **FID_k ↓** | **Div_k →** | **BAS ↑** |
| *Ours* | | | |
| Ground Truth | 1.00 | 5.00 | 0.2500 |
| A | <u>3.00</u> | <u>4.00</u> | 0.2000 |
| B | **2.00** | 6.50 | **0.3000** |
| C | 9.00 | **5.10** | - |

- Arrows: ↓ lower is better; ↑ higher is better; → closer to the block's Ground Truth is better.
- Bold: best, underlined: runner-up, ranked within each block only (Ground Truth is the \
reference and is not ranked)."""


def small_table(**kw):
    return paper_table(ours=OURS, columns=SMALL, title="Small", ours_label="Ours", **kw)


def test_golden_markdown_of_a_small_table():
    assert small_table().to_markdown() == GOLDEN_MD


def test_golden_html_header_groups_metrics_and_spans_single_ones():
    h = small_table().to_html()
    assert ('<thead>\n<tr><th rowspan="2" style="text-align:left">Method</th>'
            '<th colspan="1">Quality</th><th colspan="1">Diversity</th>'
            '<th rowspan="2">BAS ↑</th></tr>\n'
            '<tr><th>FID_k ↓</th><th>Div_k →</th></tr>\n</thead>') in h
    assert '<td style="text-align:left">B</td><td><b>2.00</b></td><td>6.50</td>' in h
    assert '<td style="text-align:left">A</td><td><u>3.00</u></td><td><u>4.00</u></td>' in h


def test_paper_columns_grouped_header_and_arrows():
    t = paper_table(TABLE1_AISTPP)
    assert [(g, [c.key for c in cols]) for g, cols in t.groups()] == [
        ("Motion Quality", ["FID_k", "FID_g"]), ("Motion Diversity", ["Div_k", "Div_g"]),
        (None, ["BAS"]), (None, ["PFC"])]
    h = t.to_html()
    assert '<th colspan="2">Motion Quality</th><th colspan="2">Motion Diversity</th>' in h
    assert '<th rowspan="2">BAS ↑</th><th rowspan="2">PFC ↓</th>' in h
    assert "<tr><th>FID_k ↓</th><th>FID_g ↓</th><th>Div_k →</th><th>Div_g →</th></tr>" in h
    md = t.to_markdown().splitlines()
    assert md[2] == "| Method | Motion Quality |  | Motion Diversity |  |  |  |"
    assert md[4] == ("| | **FID_k ↓** | **FID_g ↓** | **Div_k →** | **Div_g →** | **BAS ↑** "
                     "| **PFC ↓** |")
    assert t._repr_html_() == h


def test_rank_lower_higher_and_closer():
    v = {"a": 3.0, "b": 1.0, "c": 2.0, "d": None, "e": float("nan")}
    assert rank_column(v, "lower") == {"b": "best", "c": "second"}
    assert rank_column(v, "higher") == {"a": "best", "c": "second"}
    # closer to 2.4: c (0.4) then a (0.6); b (1.4) is further although lower
    assert rank_column(v, "closer", reference=2.4) == {"c": "best", "a": "second"}
    # closer to 0.9: b (0.1) best; c (1.1) second, not a (2.1), although a is the highest
    assert rank_column(v, "closer", reference=0.9) == {"b": "best", "c": "second"}
    assert rank_column(v, "closer", reference=None) == {}
    with pytest.raises(DataError, match="better"):
        rank_column(v, "smaller")


def test_rank_compares_values_as_printed_and_needs_enough_rows():
    # 1.004 and 1.001 print as 1.00: a tie for best, so no runner-up
    assert rank_column({"a": 1.004, "b": 1.001, "c": 5.0}, "lower", digits=2) == {
        "a": "best", "b": "best"}
    assert rank_column({"a": 1.004, "b": 1.001, "c": 5.0}, "lower", digits=3) == {
        "b": "best", "a": "second"}
    assert rank_column({"a": 1.0}, "lower") == {}, "one value: nothing to rank"
    assert rank_column({"a": 1.0, "b": 2.0}, "lower") == {"a": "best"}, "no runner-up of two"
    assert rank_column({"a": 1.0, "b": 2.0, "c": 2.0}, "lower") == {
        "a": "best", "b": "second", "c": "second"}


def test_ground_truth_is_the_reference_not_a_competitor():
    t = small_table()
    for key in ("FID_k", "Div_k", "BAS"):
        assert t.mark(0, "Ground Truth", key) is None
    # Div_k: C is 0.1 from the ground truth's 5.00 -> best, although A and B are not
    assert t.mark(0, "C", "Div_k") == "best" and t.mark(0, "A", "Div_k") == "second"
    assert t.mark(0, "B", "Div_k") is None


def test_published_and_our_rows_are_ranked_apart():
    pub = PublishedTable("T", "set", "bailando", "bailando", rows=(
        PublishedRow("Ground Truth", {"FID_k": 0.1, "Div_k": 5.0, "BAS": 0.9}, "s"),
        PublishedRow("P1", {"FID_k": 0.2, "Div_k": 5.0, "BAS": 0.8}, "s"),
        PublishedRow("P2", {"FID_k": 0.3, "Div_k": 4.0, "BAS": 0.7}, "s"),
        PublishedRow("P3", {"FID_k": 0.4, "Div_k": 3.0, "BAS": 0.6}, "s")), source="here")
    t = paper_table(pub, OURS, columns=SMALL)
    assert [b.published for b in t.blocks] == [True, False]
    # every published FID_k is better than every one of ours, yet ours keep their marks
    assert t.mark(0, "P1", "FID_k") == "best" and t.mark(0, "P2", "FID_k") == "second"
    assert t.mark(1, "B", "FID_k") == "best" and t.mark(1, "A", "FID_k") == "second"
    # each block's Div is measured against its own Ground Truth
    assert t.mark(0, "P1", "Div_k") == "best" and t.mark(1, "C", "Div_k") == "best"
    label = t.blocks[1].label
    assert label.startswith("Ours") and "not comparable" in label
    md = t.to_markdown()
    assert md.index("| *Published") < md.index("| *Ours") < md.index("| A |")


def test_our_rows_from_an_evaluation_table_keep_caption_protocol_and_order():
    et = EvaluationTable({k: dict(v) for k, v in OURS.items()}, caption="Course world.")
    t = paper_table(TABLE1_AISTPP, et, ours_rows=["Ground Truth", "B", "A"])
    block = t.blocks[1]
    assert list(block.rows) == ["Ground Truth", "B", "A"]
    assert block.label.startswith("Ours: Course world")
    assert any(n.startswith("Our rows: ") and "BAS variant bailando" in n for n in t.notes)
    corrected = EvaluationTable(et.rows, protocol="corrected")
    assert any("NOT comparable" in n for n in paper_table(ours=corrected).notes)
    with pytest.raises(DataError, match="ours_rows"):
        paper_table(TABLE1_AISTPP, et, ours_rows=["Z"])
    with pytest.raises(DataError, match="neither"):
        paper_table()


def test_missing_values_empty_when_published_dash_when_ours_and_exploded_values_short():
    pub = PublishedTable("T", "set", "bailando", "bailando", rows=(
        PublishedRow("X", {"FID_k": None, "Div_k": None, "BAS": None}, ""),
        PublishedRow("Y", {"FID_k": 1.5363, "Div_k": None, "BAS": 0.2}, "s")), source="here")
    t = paper_table(pub, {"Ground Truth": {"FID_k": 2.0}, "Z": {"FID_k": 3.4e9}},
                    columns=SMALL)
    md = t.to_markdown()
    assert "| X |  |  |  |" in md
    assert "| Y | 1.5363 |  | 0.2000 |" in md, "published decimals kept"
    assert "| Z | 3.4e+09 | - | - |" in md
    note = next(n for n in t.notes if n.startswith("Empty cells"))
    assert "X (every column)" in note and "Div_k of Y" in note


def test_table1_rows_as_printed_and_values_named_once():
    names = [r.name for r in TABLE1_AISTPP.rows]
    assert names == ["Ground Truth", "Li et al.", "DanceNet", "DanceRevolution", "FACT",
                     "Bailando", "EDGE", "MotionRAG-Diff stage 1", "MotionRAG-Diff stage 2"]
    src = PUBLISHED_AISTPP.rows
    pairs = {"Ground Truth": "Ground Truth (published)", "Bailando": "Bailando", "EDGE": "EDGE",
             "DanceNet": "DanceNet", "DanceRevolution": "DanceRevolution", "FACT": "FACT",
             "MotionRAG-Diff stage 1": "MotionRAG-Diff stage 1",
             "MotionRAG-Diff stage 2": "MotionRAG-Diff stage 2"}
    for row in TABLE1_AISTPP.rows:
        if row.name in pairs:
            assert dict(row.values) == {k: src[pairs[row.name]].get(k) for k in COLUMNS}
            assert row.source
        else:
            assert all(v is None for v in row.values.values()), row.name
    assert math.isclose(TABLE1_AISTPP.rows[0].value("BAS"), 0.2374)
    # Bailando's Table 1 as published there (the rows MotionRAG-Diff's Table 1 compares against)
    assert (TABLE1_AISTPP.rows[4].value("FID_k"), TABLE1_AISTPP.rows[4].value("BAS")) == \
        (35.35, 0.2209)
    assert TABLE1_AISTPP.rows[2].value("Div_g") == 2.85
    md = paper_table(TABLE1_AISTPP).to_markdown()
    assert "Li et al. (every column)" in md and "DanceNet (every" not in md


def test_table2_rows_as_printed_and_what_is_not_transcribed():
    names = [r.name for r in TABLE2_FINEDANCE.rows]
    assert names == ["Ground Truth", "FACT", "MNET", "Bailando", "EDGE", "Lodge",
                     "MotionRAG-Diff stage 1", "MotionRAG-Diff stage 2"]
    assert TABLE2_FINEDANCE.protocol == "lodge" and TABLE2_FINEDANCE.bas_variant == "lodge"
    rag = TABLE2_FINEDANCE.rows[-1]
    assert rag.value("FID_k") == PUBLISHED_FINEDANCE.rows["MotionRAG-Diff stage 2"]["FID_k"]
    t = paper_table(TABLE2_FINEDANCE)
    assert t.blocks[0].reference is not None          # a row named Ground Truth, but empty
    assert t.blocks[0].marks["Div_k"] == {}, "no ground truth value, no → marks"
    assert t.mark(0, "MotionRAG-Diff stage 1", "FID_k") == "best"
    assert ("Ground Truth, FACT, MNET, Bailando, EDGE, Lodge (every column)"
            in t.to_markdown())


def test_paper_columns_directions_and_digits():
    assert {c.key: tables.ARROWS[c.better] for c in PAPER_COLUMNS} == {
        "FID_k": "↓", "FID_g": "↓", "Div_k": "→", "Div_g": "→", "BAS": "↑", "PFC": "↓"}
    assert {c.key: c.digits for c in PAPER_COLUMNS} == DIGITS
    with pytest.raises(DataError, match="better"):
        TableColumn("X", "X", "up", None, 2)
