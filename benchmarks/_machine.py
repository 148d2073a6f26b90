"""The ``machine`` entry every benchmark writes beside its figures."""
from __future__ import annotations

import os
import platform


def machine_info() -> dict:
    info = {"platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(), "python": platform.python_version()}
    try:
        import torch
        info["torch"] = torch.__version__
        info["torch_threads"] = torch.get_num_threads()
    except ImportError:
        pass
    import numpy
    info["numpy"] = numpy.__version__
    return info


def write_result(name: str, figures: dict) -> str:
    """Write ``benchmarks/results/<name>.json`` (figures + machine) atomically; return the path."""
    import json
    import sys
    here = os.path.dirname(os.path.abspath(__file__))
    sys.path.insert(0, os.path.dirname(here))
    from mrdlib.io_utils import atomic_write_text
    path = os.path.join(here, "results", f"{name}.json")
    atomic_write_text(path, json.dumps({**figures, "machine": machine_info()}, indent=2) + "\n")
    return path
