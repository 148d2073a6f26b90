"""Every benchmark runs with OpenMP's passive wait unless the user chose otherwise: the line comes
before anything that could load torch (OpenMP reads the variable once, when it starts)."""
from __future__ import annotations

import glob
import os
import re

HERE = os.path.dirname(os.path.abspath(__file__))
BENCH = os.path.join(os.path.dirname(HERE), "benchmarks")
SETTING = 'os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")'
LOADS_TORCH = re.compile(r"^(import torch|from torch|import mrdlib|from mrdlib|from _heldout)")


def test_every_benchmark_sets_a_passive_openmp_wait_before_torch():
    scripts = sorted(p for p in glob.glob(os.path.join(BENCH, "*.py"))
                     if not os.path.basename(p).startswith("_") or p.endswith("_machine.py"))
    assert len(scripts) >= 15
    for path in scripts:
        lines = open(path, encoding="utf-8").read().splitlines()
        where = [i for i, line in enumerate(lines) if line.startswith(SETTING)]
        assert where, f"{os.path.basename(path)} does not set OMP_WAIT_POLICY"
        first_torch = next((i for i, line in enumerate(lines) if LOADS_TORCH.match(line)),
                           len(lines))
        assert where[0] < first_torch, os.path.basename(path)
