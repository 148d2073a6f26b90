"""The ``machine`` entry every benchmark writes beside its figures, and the process settings every
benchmark runs under: imported before torch, it sets ``OMP_WAIT_POLICY=PASSIVE`` unless the user
set it (OpenMP's default spin-wait burns minutes of CPU beside other load; the figures do not
change).

How closely figures reproduce on another machine: benchmarks that load the shipped course models
(``mrdlib/course/models``) compute with the same weights everywhere, so their quality figures
agree to about the digits they print (the kernels differ in the last bits); those that train
(``contrastive``, ``stage2_training``) give other weights on another CPU and their figures move
by their seed-to-seed spread; every time depends on the machine and its load.
"""
from __future__ import annotations

import os
import platform

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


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
    try:
        import threadpoolctl
        info["blas_kernels"] = sorted({str(i.get("architecture")) for i in
                                       threadpoolctl.threadpool_info()
                                       if i.get("user_api") == "blas"})
        import torch
        info["torch_cpu_capability"] = torch.backends.cpu.get_cpu_capability()
    except ImportError:
        pass
    info["omp_wait_policy"] = os.environ.get("OMP_WAIT_POLICY")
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
