import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED_REAL = os.path.join(os.path.dirname(ROOT), "shared", "data", "aistpp_real", "motions")
STUB_REAL = os.path.join(ROOT, "data_stubs", "aistpp_real", "motions")

os.environ.setdefault("MRD_PROGRESS", "0")


def real_motion_paths():
    """The real AIST++ files: the project's copies, else a reference copy beside the repository."""
    for folder in (STUB_REAL, SHARED_REAL):
        if os.path.isdir(folder):
            files = sorted(os.path.join(folder, f) for f in os.listdir(folder)
                           if f.endswith(".pkl"))
            if files:
                return files
    return []


@pytest.fixture(scope="session")
def real_paths():
    paths = real_motion_paths()
    if not paths:
        pytest.fail("no real AIST++ motions found in data_stubs/aistpp_real/motions")
    return paths
