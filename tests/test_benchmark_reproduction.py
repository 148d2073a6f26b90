"""Every benchmark says how closely its figures reproduce on another machine (RESULTS.md)."""
from __future__ import annotations

import glob
import importlib.util
import os

BENCH = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks")


def test_every_benchmark_has_a_reproduction_note():
    spec = importlib.util.spec_from_file_location("run_all", os.path.join(BENCH, "run_all.py"))
    run_all = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(run_all)
    names = set(run_all.benchmark_scripts())
    assert len(names) >= 14
    assert names == set(run_all.REPRODUCTION), names ^ set(run_all.REPRODUCTION)
    assert all(len(note) > 20 for note in run_all.REPRODUCTION.values())
    assert glob.glob(os.path.join(BENCH, "results", "*.json"))
