"""environment.yml and pyproject.toml list the same dependencies.

The CI calls the README's command.
"""
import os
import re

import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# conda-forge names of PyPI packages
CONDA_NAME = {"torch": "pytorch-cpu", "soundfile": "pysoundfile"}


def _name(req: str) -> str:
    return re.split(r"[<>=!~\[ ;]", req.strip(), maxsplit=1)[0].lower()


def pyproject_deps():
    data = tomllib.load(open(os.path.join(ROOT, "pyproject.toml"), "rb"))["project"]
    reqs = list(data["dependencies"])
    for extra in data["optional-dependencies"].values():
        reqs += extra
    return {_name(r) for r in reqs}


def environment_deps():
    names, in_deps = set(), False
    for line in open(os.path.join(ROOT, "environment.yml")):
        s = line.strip()
        if s.startswith("dependencies:"):
            in_deps = True
            continue
        if in_deps and s.startswith("- ") and not s.endswith(":"):
            names.add(_name(s[2:]))
    names -= {"python", "pip"}
    return names


def test_environment_and_pyproject_in_step():
    py = {CONDA_NAME.get(n, n) for n in pyproject_deps()}
    assert py == environment_deps(), (
        f"only in pyproject: {sorted(py - environment_deps())}; "
        f"only in environment.yml: {sorted(environment_deps() - py)}")


def test_torch_is_pinned_for_pip():
    data = tomllib.load(open(os.path.join(ROOT, "pyproject.toml"), "rb"))["project"]
    torch = [r for r in data["dependencies"] if _name(r) == "torch"]
    assert torch and "==" in torch[0]


def test_ci_runs_the_readme_test_command():
    readme = open(os.path.join(ROOT, "README.md")).read()
    ci = open(os.path.join(ROOT, ".ci", "run")).read()
    assert "make test" in readme and "make test" in ci
    assert "make demo" in readme
