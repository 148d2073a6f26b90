"""A folder of model artefacts with a manifest: versions, profile, data fingerprint, checksums.

``write_manifest(folder, files, profile=..., data_fingerprint=...)`` records the SHA-256 of every
artefact and a checksum of the manifest itself: the SHA-256 of its canonical JSON without that
field. There is no key: the checksum catches accidents (a truncated copy, a hand edit, a disk
error), not anyone who edits a folder and recomputes it in a few lines. What protects against a
forged folder is that loading it validates its contents (configs, shapes against the weights)
and runs nothing from it: it can give a wrong model or a one-line ``ModelError``, never run code.
``verify_manifest(folder, profile=None, data_fingerprint=None, required=())`` refuses
(``ModelError``, one line) a malformed or edited manifest, a listed file missing or changed, a
file in the folder that the manifest does not list, a required artefact not listed, or a folder
made for another profile or data. ``check_replaceable(folder)`` refuses to let a save replace a
folder that is not a model folder (recognised by its manifest.json) holding only what it lists.
"""
from __future__ import annotations

import hashlib
import json
import os
import platform
import re

from ..errors import ModelError
from ..io_utils import atomic_write_text, fingerprint_arrays, sha256_file  # noqa: F401

MANIFEST = "manifest.json"
FORMAT_VERSION = 2
#: The manifest's key for its checksum. Still named "signature" (its name in format 2) so that
#: folders saved before, and the shipped course models, keep loading; it is a checksum, not keyed.
CHECKSUM_KEY = "signature"
SIGNATURE = CHECKSUM_KEY                #: the old name of ``CHECKSUM_KEY``
#: key -> (type, what) of what a manifest must hold.
REQUIRED_KEYS = {"format": (int, "an integer"), "versions": (dict, "a dict"),
                 "profile": (str, "a profile name"), "data_fingerprint": (str, "a string"),
                 "files": (dict, "a dict of file name -> SHA-256"),
                 CHECKSUM_KEY: (str, "a SHA-256 hex string (the manifest's checksum)")}
_HEX64 = re.compile(r"[0-9a-f]{64}\Z")


def versions() -> dict:
    import numpy
    import torch

    from .. import __version__
    return {"mrdlib": __version__, "python": platform.python_version(), "numpy": numpy.__version__,
            "torch": torch.__version__}


def checksum(manifest: dict) -> str:
    """SHA-256 of the canonical JSON (sorted keys, no spaces) of ``manifest`` less its checksum
    (``CHECKSUM_KEY``). Anyone can recompute it: it detects accidents, not forgery."""
    body = {k: v for k, v in manifest.items() if k != CHECKSUM_KEY}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


signature = checksum                    #: the old name of ``checksum``


def profile_settings(profile) -> dict:
    """The settings of a ``Profile`` as the manifest records them (JSON values; no description)."""
    settings = json.loads(json.dumps(profile.to_dict()))
    settings.pop("description", None)
    return settings


def folder_files(folder) -> list:
    """Every file under ``folder`` as a relative path with ``/`` (sorted); a symlinked folder
    counts as a file (it is not followed)."""
    folder = os.fspath(folder)
    found = []
    for root, dirs, files in os.walk(folder):
        links = [d for d in dirs if os.path.islink(os.path.join(root, d))]
        dirs[:] = sorted(d for d in dirs if d not in links)
        for f in files + links:
            found.append(os.path.relpath(os.path.join(root, f), folder).replace(os.sep, "/"))
    return sorted(found)


def write_manifest(folder, files, *, profile: str, data_fingerprint: str,
                   extra: dict | None = None) -> dict:
    """Write ``folder/manifest.json`` for ``files`` (names relative to ``folder``) with its
    checksum."""
    folder = os.fspath(folder)
    entries = {}
    for name in sorted(files):
        name = name.replace(os.sep, "/")
        path = os.path.join(folder, name)
        if not os.path.isfile(path):
            raise ModelError(f"{path}: expected an artefact to record in the manifest, found none")
        entries[name] = sha256_file(path)
    manifest = {"format": FORMAT_VERSION, "versions": versions(), "profile": profile,
                "data_fingerprint": data_fingerprint, "files": entries, **(extra or {})}
    manifest[CHECKSUM_KEY] = checksum(manifest)
    atomic_write_text(os.path.join(folder, MANIFEST), json.dumps(manifest, indent=2) + "\n")
    return manifest


def _safe_name(name) -> bool:
    """A relative path inside the folder (no absolute path, no ``..``, not the manifest)."""
    if not isinstance(name, str) or not name or name == MANIFEST or "\\" in name:
        return False
    parts = name.split("/")
    return not name.startswith("/") and all(p not in ("", ".", "..") for p in parts)


def read_manifest(folder) -> dict:
    """The manifest of ``folder`` after checking its shape (keys and types; ``ModelError``)."""
    path = os.path.join(os.fspath(folder), MANIFEST)
    if not os.path.isfile(path):
        raise ModelError(f"{folder}: expected a model folder with {MANIFEST}, found none "
                         f"(train one with `mrd train` or `MotionRAGDiff.fit(...).save(dir)`)")
    try:
        with open(path, "rb") as f:
            m = json.loads(f.read().decode("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ModelError(f"{path}: expected JSON, found a corrupted manifest ({e})") from None
    except OSError as e:
        raise ModelError(f"{path}: could not read the manifest ({e.strerror})") from None
    if not isinstance(m, dict):
        raise ModelError(f"{path}: expected a JSON object, found a corrupted manifest "
                         f"({type(m).__name__})")
    for key, (kind, what) in REQUIRED_KEYS.items():
        if key not in m:
            raise ModelError(f"{path}: expected the key {key!r}, found a corrupted manifest "
                             f"without it")
        if not isinstance(m[key], kind) or isinstance(m[key], bool):
            raise ModelError(f"{path}: expected {key!r} to be {what}, found a corrupted manifest "
                             f"({type(m[key]).__name__})")
    for name, digest in m["files"].items():
        if not _safe_name(name) or not isinstance(digest, str) or not _HEX64.match(digest):
            raise ModelError(f"{path}: expected 'files' to map relative file names to SHA-256 "
                             f"hex digests, found a corrupted entry {name!r}: {digest!r}")
    return m


def verify_manifest(folder, *, profile: str | None = None, data_fingerprint: str | None = None,
                    required=()) -> dict:
    """The manifest of ``folder`` after checking its checksum, profile/data (if given), that
    every ``required`` artefact is listed, every listed file is whole, and nothing else is there."""
    folder = os.fspath(folder)
    m = read_manifest(folder)
    mpath = os.path.join(folder, MANIFEST)
    if m["format"] != FORMAT_VERSION:
        raise ModelError(f"{folder}: expected manifest format {FORMAT_VERSION}, found "
                         f"{m['format']!r} (save the model again with this mrdlib)")
    if m[CHECKSUM_KEY] != checksum(m):
        raise ModelError(f"{mpath}: its checksum does not match its content (the manifest was "
                         f"edited or corrupted after saving)")
    if profile is not None and m["profile"] != profile:
        raise ModelError(f"{folder}: made for profile {m['profile']!r}, but {profile!r} was "
                         f"asked for")
    if data_fingerprint is not None and m["data_fingerprint"] != data_fingerprint:
        raise ModelError(f"{folder}: made from data {m['data_fingerprint']!r}, but the data "
                         f"given has fingerprint {data_fingerprint!r}")
    for name in required:
        if name not in m["files"]:
            raise ModelError(f"{mpath}: expected {name} (an artefact the loader reads) to be "
                             f"listed, found it missing from the manifest")
    for name in folder_files(folder):
        if name != MANIFEST and name not in m["files"]:
            raise ModelError(f"{os.path.join(folder, name)}: found in the model folder but not "
                             f"listed in its manifest (a model folder holds only what was saved)")
    for name, digest in m["files"].items():
        path = os.path.join(folder, name)
        if not os.path.isfile(path):
            raise ModelError(f"{path}: listed in the manifest but missing")
        try:
            actual = sha256_file(path)
        except OSError as e:
            raise ModelError(f"{path}: could not read it ({e.strerror})") from None
        if actual != digest:
            raise ModelError(f"{path}: checksum differs from the manifest (the file is corrupted "
                             f"or was changed after saving)")
    return m


def check_replaceable(folder, known=()) -> None:
    """Refuse (``ModelError`` naming ``folder`` and what was found) unless ``folder`` is missing,
    an empty folder, or a model folder: its manifest.json lists every other file in it (or, where
    the manifest is unreadable, every file is one of the ``known`` artefact names)."""
    folder = os.fspath(folder)
    if not os.path.lexists(folder):
        return
    if os.path.islink(folder) or not os.path.isdir(folder):
        raise ModelError(f"{folder}: expected a model folder to replace, found a file")
    found = folder_files(folder)
    if not found and not os.listdir(folder):
        return
    if MANIFEST not in found:
        shown = ", ".join((found or sorted(os.listdir(folder)))[:3])
        raise ModelError(f"{folder}: expected a model folder (with {MANIFEST}) to replace, found "
                         f"other files ({shown}); refusing to delete them")
    try:
        listed = set(read_manifest(folder)["files"])
    except ModelError:
        listed = set(known)
    other = [f for f in found if f != MANIFEST and f not in listed]
    if other:
        raise ModelError(f"{folder}: expected a model folder holding only what its {MANIFEST} "
                         f"lists, found {other[0]}" + (f" and {len(other) - 1} more" if
                                                       len(other) > 1 else "")
                         + "; refusing to delete it")


def annotate_manifest(folder, **extra) -> dict:
    """Add ``extra`` keys (JSON values; not the required ones) to a verified manifest and update
    its checksum: what a model folder was built from (dataset, music features). Returns the
    manifest."""
    folder = os.fspath(folder)
    m = verify_manifest(folder)
    clash = sorted(set(extra) & set(REQUIRED_KEYS))
    if clash:
        raise ModelError(f"{folder}: annotate_manifest may not change {', '.join(clash)}")
    m.update(json.loads(json.dumps(extra)))
    m[CHECKSUM_KEY] = checksum(m)
    atomic_write_text(os.path.join(folder, MANIFEST), json.dumps(m, indent=2) + "\n")
    return m
