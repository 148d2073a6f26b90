"""A folder of model artefacts with a manifest: versions, profile, data fingerprint, checksums.

``write_manifest(folder, files, profile=..., data_fingerprint=...)`` records the SHA-256 of every
artefact; ``verify_manifest(folder, profile=None, data_fingerprint=None)`` refuses a folder whose
files are missing or changed, or that was made for another profile or data (``ModelError``).
"""
from __future__ import annotations

import json
import os
import platform

from ..errors import ModelError
from ..io_utils import atomic_write_text, fingerprint_arrays, sha256_file  # noqa: F401

MANIFEST = "manifest.json"
FORMAT_VERSION = 1


def versions() -> dict:
    import numpy
    import torch
    from .. import __version__
    return {"mrdlib": __version__, "python": platform.python_version(), "numpy": numpy.__version__,
            "torch": torch.__version__}


def write_manifest(folder, files, *, profile: str, data_fingerprint: str, extra: dict | None = None) -> dict:
    """Write ``folder/manifest.json`` for ``files`` (names relative to ``folder``)."""
    folder = os.fspath(folder)
    entries = {}
    for name in sorted(files):
        path = os.path.join(folder, name)
        if not os.path.isfile(path):
            raise ModelError(f"{path}: expected an artefact to record in the manifest, found none")
        entries[name] = sha256_file(path)
    manifest = {"format": FORMAT_VERSION, "versions": versions(), "profile": profile,
                "data_fingerprint": data_fingerprint, "files": entries, **(extra or {})}
    atomic_write_text(os.path.join(folder, MANIFEST), json.dumps(manifest, indent=2) + "\n")
    return manifest


def read_manifest(folder) -> dict:
    path = os.path.join(os.fspath(folder), MANIFEST)
    if not os.path.isfile(path):
        raise ModelError(f"{folder}: expected a model folder with {MANIFEST}, found none "
                         f"(train one with `mrd train` or `MotionRAGDiff.fit(...).save(dir)`)")
    try:
        return json.loads(open(path).read())
    except json.JSONDecodeError as e:
        raise ModelError(f"{path}: expected JSON, found a corrupted manifest ({e})") from None


def verify_manifest(folder, *, profile: str | None = None, data_fingerprint: str | None = None) -> dict:
    """The manifest of ``folder`` after checking every checksum (and profile/data if given)."""
    m = read_manifest(folder)
    if m.get("format") != FORMAT_VERSION:
        raise ModelError(f"{folder}: expected manifest format {FORMAT_VERSION}, found {m.get('format')!r}")
    if profile is not None and m.get("profile") != profile:
        raise ModelError(f"{folder}: made for profile {m.get('profile')!r}, but {profile!r} was asked for")
    if data_fingerprint is not None and m.get("data_fingerprint") != data_fingerprint:
        raise ModelError(f"{folder}: made from data {m.get('data_fingerprint')!r}, but the data given "
                         f"has fingerprint {data_fingerprint!r}")
    for name, digest in m.get("files", {}).items():
        path = os.path.join(os.fspath(folder), name)
        if not os.path.isfile(path):
            raise ModelError(f"{path}: listed in the manifest but missing")
        if sha256_file(path) != digest:
            raise ModelError(f"{path}: checksum differs from the manifest (the file is corrupted "
                             f"or was changed after saving)")
    return m
