"""Remake the shipped course models (``make course-models``), or check them.

    python tools/course_models.py            # train every course model in an empty cache and
                                             # write mrdlib/course/models/ (a few minutes)
    python tools/course_models.py --check    # every shipped model whole and current? (seconds)

The course models (``zoo.course_models("tiny")``: the contrastive model, the motion graph, the
stage-2 diffusion model, the diffusion-only baseline and the concatenation-fusion ablation) are
trained once, on one machine, and shipped in the repository: training amplifies the
floating-point differences between CPUs' BLAS and oneDNN kernels, so the same recipe trained on
another CPU gives other weights, and the stored notebook outputs would no longer hold there.

Remaking trains with ``MRD_COURSE_MODELS=train`` in a new, empty ``MRD_CACHE`` (nothing stale
is reused), then writes ``mrdlib/course/models/<name>/`` (the folders the zoo saves) and
``manifest.json``: per model, the SHA-256 of its files, its recipe (settings and the SHA-256 of
each source file that decides its weights), the recipe's key and its training time; and the
machine it was made on. The new folder replaces the old one whole. After remaking, regenerate
the notebooks (``make notebooks``) and the benchmark figures: they quote these models.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")    # before torch starts its OpenMP threads
os.environ.setdefault("MRD_PROGRESS", "0")


def machine() -> dict:
    """What the models were made on (informative: another CPU makes other weights)."""
    import numpy
    import threadpoolctl
    import torch
    blas = sorted([{"api": i.get("internal_api"), "architecture": i.get("architecture"),
             "version": i.get("version")} for i in threadpoolctl.threadpool_info()
            if i.get("user_api") == "blas"], key=lambda b: str(b))
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "machine": platform.machine(), "python": platform.python_version(),
            "numpy": numpy.__version__, "torch": torch.__version__,
            "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(), "blas": blas,
            "env": {k: os.environ[k] for k in ("OPENBLAS_CORETYPE", "ATEN_CPU_CAPABILITY",
                                               "OMP_NUM_THREADS") if k in os.environ}}


def remake(profile: str) -> int:
    from mrdlib.course import zoo
    from mrdlib.course.manifest import folder_files, sha256_file
    t_all = time.perf_counter()
    saved = {k: os.environ.get(k) for k in ("MRD_CACHE", zoo.COURSE_MODELS_ENV)}
    try:
        seconds, dest = _remake_in(profile, zoo, folder_files, sha256_file, t_all)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    total = sum(p.stat().st_size for p in dest.rglob("*") if p.is_file())
    print(f"course models remade in {seconds:.0f} s ({total / 1e6:.1f} MB in {dest}); "
          f"regenerate the notebooks (`make notebooks`) and the benchmark figures next")
    return 0


def _remake_in(profile, zoo, folder_files, sha256_file, t_all):
    """Train into a new empty cache and swap the new shipped folder in; (seconds, folder)."""
    with tempfile.TemporaryDirectory(prefix="mrd-course-models-") as cache:
        os.environ["MRD_CACHE"] = cache
        os.environ[zoo.COURSE_MODELS_ENV] = "train"
        dest = zoo.SHIPPED_DIR
        dest.parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=".models-new-", dir=dest.parent))
        try:
            models = {}
            for name, obtain in zoo.course_models(profile).items():
                t0 = time.perf_counter()
                obtain()
                got = zoo.OBTAINED[-1]
                if not got["trained"]:
                    raise SystemExit(f"course-models: {name} was not trained in the empty "
                                     f"cache {cache} (found {got['folder']})")
                shutil.copytree(got["folder"], stage / name)
                files = {rel: sha256_file(stage / name / rel)
                         for rel in folder_files(stage / name)}
                models[name] = {"key": got["key"], "recipe": got["recipe"], "files": files,
                                "train_seconds": round(got["seconds"], 1)}
                print(f"{name}: trained in {time.perf_counter() - t0:.0f} s "
                      f"({sum((stage / name / f).stat().st_size for f in files) / 1e6:.2f} MB)",
                      flush=True)
            seconds = time.perf_counter() - t_all
            manifest = {"format": 1, "profile": profile, "made_by": "make course-models",
                        "made_on": machine(), "seconds": round(seconds, 1), "models": models}
            (stage / zoo.SHIPPED_MANIFEST).write_text(json.dumps(manifest, indent=1,
                                                                 sort_keys=True) + "\n")
            old = None
            if dest.exists():
                old = Path(tempfile.mkdtemp(prefix=".models-old-", dir=dest.parent))
                os.replace(dest, old / "models")
            os.replace(stage, dest)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        finally:
            shutil.rmtree(stage, ignore_errors=True)
    return seconds, dest


def check(profile: str) -> int:
    from mrdlib.course import zoo
    problems = zoo.shipped_problems(profile)
    for line in problems:
        print(f"course-models: {line}", file=sys.stderr)
    if not problems:
        names = ", ".join(zoo.course_models(profile))
        print(f"shipped course models current and whole: {names} ({zoo.SHIPPED_DIR})")
    return 1 if problems else 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true",
                        help="check the shipped models instead of remaking them")
    parser.add_argument("--profile", default="tiny", help="the profile (default: tiny)")
    args = parser.parse_args(argv)
    return check(args.profile) if args.check else remake(args.profile)


if __name__ == "__main__":
    raise SystemExit(main())
