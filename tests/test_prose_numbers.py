"""Every number in the notebooks' prose is a constant, never a result typed by hand.

A result (a measured number) written into a markdown cell goes stale the day the code changes;
results are printed by the cell that computes them. So every number in every markdown cell of
``notebooks/src/*.py`` must be either

- recognised by its pattern: a year in a citation, a notebook number (zero-padded, ``05``), a
  section / figure / table / algorithm / equation number (and an equation's tag,
  ``\tag{2.1 / paper Eq. 1}``, or a reference to it, ``Eq. (2.1)``), a licence version
  (``CC BY 4.0``), a report number, the time estimates of the template's Prerequisites, a
  markdown list or heading number; or
- in ``ALLOWED`` below: the paper's and the literature's values and the course's settings, one
  group per kind, each with why it may be typed.

Not scanned: code (fenced blocks, ``inline code``), HTML tags, URLs, and digits inside names
(``6D`` as a word, ``ResNet-18``, ``x0``). Numbers are read whole: ``1,408`` is 1408, ``17.0%``
is 17.0.
"""
import glob
import os
import re

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOURCES = sorted(glob.glob(os.path.join(ROOT, "notebooks", "src", "[0-9][0-9]_*.py")))

#: The allow-list: constants that prose may state, grouped by where they come from.
ALLOWED = {
    # small counts and structure: "two dancers", "3 frames", "12 chroma bins", "4 styles x 3"
    "counting": {str(i) for i in range(13)},
    # the body and the file formats: SMPL's 24 joints (22 in FineDance's body, 52 with hands, 30
    # finger joints), EDGE's 151-D vector, AIST++'s (T, 72) poses, FineDance's (T, 315), 35-D
    # music features (20 MFCCs), the 72-D kinetic and 32-D geometric features, a 64-D embedding
    # space, AIST++'s 1,408 dances and 60 fps, the models' 30 fps, TANGO's 55-joint body,
    # Lodge's 20 test tracks, ResNet-18
    "formats": {"22", "24", "30", "32", "35", "52", "55", "60", "64", "72", "151", "315", "1408",
                "18", "20"},
    # audio settings: 16 kHz 16-bit stubs, Wav2CLIP's FFT 512 / hop 353, librosa at 15,360 Hz
    # (hop 512: one hop per 30 fps frame)
    "audio": {"16", "512", "353", "15360"},
    # the paper's values: nodes removed by pruning (17.0% AIST++, 47.5% FineDance)
    "paper": {"17.0", "47.5"},
    # the literature's constants: EDGE's loss weights, contact threshold (0.01 m per frame, 0.95
    # predicted contact), T = 1000 steps, 50 DDIM steps; CLIP's initial temperature 0.07 and its
    # clamp (log 100, tau >= 0.01); TANGO's penalty 0.1 and its 45 of 55 joints (about 80%, 19-20
    # of our 24) and its loop limit of about 1800 clips; Bailando's BAS sigma 0.05 s (0.1 s at
    # 30 fps in LODGE), smoothing 1/12 s and its quirks (1/60 s, 1/120 s steps; EE = 3540 x
    # distance); Mueller's 70 degree knee test and humerus 0.257 m; LODGE's 0.5 m/s skating
    # threshold; mir_eval's 70 ms window; Bailando's published and recomputed ground-truth BAS
    # (0.2374, 0.2247) and FID/Div values
    "literature": {"0.636", "0.646", "2.964", "10.942", "0.01", "0.95", "1000", "50", "0.07",
                   "100", "0.1", "45", "80", "19", "1800", "0.05", "60", "120", "3540", "70",
                   "0.257", "0.5", "0.2374", "0.2247", "17.16", "10.66", "8.17", "7.49", "17.10",
                   "10.60", "8.19", "7.45"},
    # the course's settings: 0.3 m/s contact speed, 2 s windows with 0.5 s stride, 16 beam
    # width, 0.2 s blend, 0.25 condition dropout, 1.0 gradient clip, t = 200 example, the 99th
    # percentile, 2,000-step walk, 160x120 GIF, 8 s stub songs, 40 s and 75 s songs at 90 and 130
    # BPM (100 to 140 BPM exercise), 48 songs of 10 s, 16 test songs, 32 benchmark songs, 20
    # shifts, a 120 BPM grid, 15 latent tokens of a 60-frame window, the 95% noise band of a
    # difference (a swap test's quantile)
    "settings": {"0.3", "0.2", "0.25", "1.0", "200", "99", "2000", "160", "40", "75", "90",
                 "130", "140", "48", "15", "0.0", "60.0", "95"},
}
ALLOWED_VALUES = set().union(*ALLOWED.values())

NUMBER = re.compile(r"(?<![\w.\-])(\d{1,3}(?:,\d{3})+|\d+(?:\.\d+)?)(?![\w])")
PATTERNS = [
    # years in citations: "(2021)", "Li et al., 2021", "CVPR 2022", "2025 (Sec. 3.2)"
    re.compile(r"(?:\(|\b(?:al\.|[A-Z][\w+&.-]*),?\s)(?:19[4-9]\d|20[0-2]\d)\b"),
    re.compile(r"\b(?:19[4-9]\d|20[0-2]\d)(?=[).;,:]|\s*\(|$)"),
    # notebook numbers: zero-padded two digits, or "notebook 10"
    re.compile(r"\b0\d(?:\s*-\s*0\d)?\b"),
    re.compile(r"[Nn]otebooks?\s+\d+"),
    # section, figure, table, algorithm, equation numbers
    re.compile(r"\b(?:Sec\.|Sections?|sections?|Fig\.|Figures?|Tables?|Algorithm|Eq\.)\s*\d+(?:\.\d+)*"
               r"(?:\s*(?:and|,)\s*\d+(?:\.\d+)*)*"),
    # equation tags and references: "\tag{2.1 / paper Eq. 1}", "Eq. (2.1)", "the paper's Eq. (8)"
    re.compile(r"\\tag\{[^}]*\}"),
    re.compile(r"\bEq\.\s*\(\d+(?:\.\d+)?\)"),
    re.compile(r"^#+\s*\d+(?:\.\d+)*\.", re.M),                    # "## 5. ..."
    re.compile(r"^\s*\d+\.\s", re.M),                              # "1. " numbered lists
    # licence versions and report numbers
    re.compile(r"CC BY \d\.\d"),
    re.compile(r"TR-\d+-\d+"),
    # the template's time estimates (Prerequisites): "About 30 minutes; about 20 s of CPU"
    re.compile(r"^- About .*(?:minutes?|CPU).*$", re.M),
]
STRIP = [
    re.compile(r"```.*?```", re.S),             # fenced code
    re.compile(r"`[^`\n]*`"),                  # inline code
    re.compile(r"<[^>\n]*>"),                  # HTML tags (and their style attributes)
    re.compile(r"https?://\S+"),               # URLs
]


def markdown_cells(path):
    import jupytext
    nb = jupytext.read(path, fmt="py:percent")
    return [c.source for c in nb.cells if c.cell_type == "markdown"]


def prose_numbers(text: str) -> list[str]:
    """The numbers of a markdown text that no pattern recognises, normalised (1,408 -> 1408)."""
    for pattern in STRIP:
        text = pattern.sub(" ", text)
    for pattern in PATTERNS:
        text = pattern.sub(" ", text)
    return [m.replace(",", "") for m in NUMBER.findall(text)]


def test_the_scanner_reads_numbers_whole_and_skips_patterns():
    assert prose_numbers("1,408 dances, 17.0% removed, 3.5 s") == ["1408", "17.0", "3.5"]
    assert prose_numbers("Li et al., 2021; CVPR 2022; Sec. 3.2; notebook 08; Figure 4") == []
    assert prose_numbers("`x = 42` and ```\ny = 7\n``` and ResNet-18 and x0") == []
    assert prose_numbers("## 5. Heading\n- About 30 minutes; about 20 s of CPU.") == []
    assert prose_numbers("the model reaches 0.731 recall") == ["0.731"]
    assert prose_numbers("$$x = y \\tag{7.2 / paper Eq. 8}$$ as Eq. (7.2) and Eq. (8) say") == []
    assert prose_numbers("Eq. (7.2) gives 0.731") == ["0.731"]


@pytest.mark.parametrize("path", SOURCES, ids=[os.path.basename(p) for p in SOURCES])
def test_prose_states_no_number_outside_the_allow_list(path):
    bad = []
    for k, cell in enumerate(markdown_cells(path)):
        for n in prose_numbers(cell):
            if n not in ALLOWED_VALUES:
                line = next((ln for ln in cell.splitlines() if n in ln.replace(",", "")), "")
                bad.append(f"markdown cell {k}: {n!r} in {line.strip()[:90]!r}")
    assert not bad, ("numbers in prose that are neither patterns nor allowed constants (print a "
                     "result from the code that computes it, or add a constant to ALLOWED):\n"
                     + "\n".join(bad))
