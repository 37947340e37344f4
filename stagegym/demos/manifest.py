"""The shipped demonstrations: ``stagegym/datasets/manifest.json`` and where the files live.

The manifest lists, per task id, the shipped file, its episode count, the expert that made
it, the generation seed and episode seeds, and the file's sha256. :func:`shipped_path`
resolves a task id to its file and checks the hash, so a stale or damaged file is reported
instead of silently used. ``stagegym demos ship`` rewrites files and manifest together.

The datasets folder is ``$STAGEGYM_DATASETS`` if set, else ``stagegym/datasets/``: package
data, so a checkout, an editable install and an installed wheel all find the same files.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import tempfile
from pathlib import Path
from typing import Any

from stagegym.atomic import write_text
from stagegym.errors import DemoFormatError, DemoNotFoundError
from stagegym.specs import get_spec

__all__ = [
    "MANIFEST_NAME",
    "datasets_dir",
    "read_manifest",
    "sha256_of",
    "shipped_path",
    "write_manifest_entry",
]

MANIFEST_NAME = "manifest.json"


def datasets_dir() -> Path:
    """The folder of the shipped demos (``$STAGEGYM_DATASETS`` or the package's ``datasets/``)."""
    env = os.environ.get("STAGEGYM_DATASETS")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[1] / "datasets"


def sha256_of(path: str | os.PathLike[str]) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_manifest(folder: Path | None = None) -> dict[str, Any]:
    """The manifest as a dict (``{"format_version": ..., "datasets": {task_id: entry}}``)."""
    path = (folder or datasets_dir()) / MANIFEST_NAME
    if not path.exists():
        return {"format_version": 1, "datasets": {}}
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DemoFormatError(f"{path}: not valid JSON ({exc})") from exc
    if not isinstance(data, dict) or not isinstance(data.get("datasets"), dict):
        raise DemoFormatError(f"{path}: expected an object with a 'datasets' object")
    return data


def write_manifest_entry(task: str, entry: dict[str, Any], folder: Path | None = None) -> Path:
    """Add or replace ``task``'s entry (atomically: temp file + rename, under a lock so that
    two ``ship`` runs for different tasks cannot lose each other's entries)."""
    import fcntl

    folder = folder or datasets_dir()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / MANIFEST_NAME
    # the lock lives outside the folder, so that it never shows up in a git checkout
    key = hashlib.sha256(str(folder.resolve()).encode()).hexdigest()[:16]
    with open(Path(tempfile.gettempdir()) / f"stagegym-manifest-{key}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        data = read_manifest(folder)
        data["datasets"][get_spec(task).id] = entry
        data["datasets"] = dict(sorted(data["datasets"].items()))
        # one entry field per line, but lists of numbers (the seeds) on one line
        text = re.sub(
            r"\[\s*([-\d.,\s]+?)\s*\]",
            lambda m: "[" + " ".join(m.group(1).split()) + "]",
            json.dumps(data, indent=2),
        )
        write_text(path, text + "\n")
    return path


def shipped_path(task: str, *, check_hash: bool = True) -> Path:
    """The shipped demo file of ``task`` (id or name); raises :class:`DemoNotFoundError` when
    none ships and :class:`DemoFormatError` when the file differs from the manifest's hash."""
    spec = get_spec(task)
    folder = datasets_dir()
    entry = read_manifest(folder)["datasets"].get(spec.id)
    hint = f"generate them with `stagegym demos generate {spec.name} -n N`"
    if entry is None:
        raise DemoNotFoundError(
            f"no shipped demos for {spec.id} in {folder / MANIFEST_NAME}; {hint}"
        )
    path = folder / entry["file"]
    if not path.exists():
        raise DemoNotFoundError(
            f"{path}: listed in the manifest for {spec.id} but missing; regenerate with "
            f"`stagegym demos ship {spec.name}`"
        )
    if check_hash and entry.get("sha256") and sha256_of(path) != entry["sha256"]:
        raise DemoFormatError(
            f"{path}: sha256 differs from {folder / MANIFEST_NAME} (modified or damaged; "
            f"a Git LFS pointer?); regenerate with `stagegym demos ship {spec.name}`"
        )
    return path
