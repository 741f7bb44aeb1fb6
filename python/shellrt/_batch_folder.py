"""The output folder of a batch (shellrt.batch): files written whole or not at all, the manifest
that records what a batch wrote, and the check that a folder holds nothing else."""
from __future__ import annotations

import contextlib
import json
import os
import uuid
from pathlib import Path
from typing import Callable, Optional

import shellrt

MANIFEST = "manifest.json"
MANIFEST_FORMAT = "shellrt.batch/1"
PARTIAL = ".partial"


def _one_line(error: BaseException) -> str:
    if isinstance(error, OSError) and error.filename is not None and error.strerror:
        text = f"{error.filename}: {error.strerror}"
    else:
        text = " ".join(str(error).split())
    return text or type(error).__name__


def _write_atomic(path: str, data: Callable) -> int:
    """Writes `data(file)` to a temporary name beside `path`, syncs it and renames it over
    `path`: a reader (or a re-run) sees the old file or the whole new one, never a part."""
    folder = os.path.dirname(path)
    partial = os.path.join(folder, f".{os.path.basename(path)}.{uuid.uuid4().hex[:12]}{PARTIAL}")
    fd = os.open(partial, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            data(f)
            f.flush()
            os.fsync(f.fileno())
            size = f.tell()
        os.replace(partial, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(partial)
        raise
    # The rename itself is durable only once the folder is synced.
    dfd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(dfd)
    finally:
        os.close(dfd)
    return size


def _folder_name(path: str) -> str:
    name = os.path.basename(os.path.normpath(path))
    for suffix in (".nii.gz", ".mha", ".mhd", ".nrrd", ".nhdr", ".nii", ".inr", ".shell"):
        if name.lower().endswith(suffix) and len(name) > len(suffix):
            return name[: -len(suffix)]
    return name


def _read_manifest(path: Path) -> dict:
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise shellrt.InputError(f"{path}: not a readable manifest ({_one_line(error)})")
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        raise shellrt.InputError(f"{path}: not a {MANIFEST_FORMAT} manifest")
    return manifest


def _write_manifest(path: Path, manifest: dict) -> None:
    text = json.dumps(manifest, indent=1).encode()
    _write_atomic(str(path), lambda f: f.write(text))


def _done_before(entry: Optional[dict], root: Path) -> bool:
    if not entry or entry.get("status") != "done":
        return False
    out = root / entry["output"]
    return out.is_file() and out.stat().st_size == entry.get("bytes")


def _partial_of(name: str) -> Optional[str]:
    """The file a partial file was being written for, or None for any other name."""
    if not (name.startswith(".") and name.endswith(PARTIAL)):
        return None
    return name[1:-len(PARTIAL)].rpartition(".")[0]


def _check_folder(root: Path, ours: set) -> None:
    """Refuses a folder holding anything a batch did not write: its manifest, the outputs the
    manifest lists, and partial files of those (left by a worker killed while writing)."""
    for folder, _, files in os.walk(root):
        rel = Path(folder).relative_to(root)
        for name in files:
            path = rel / (_partial_of(name) or name)
            if str(path) != MANIFEST and path.as_posix() not in ours:
                raise shellrt.OutputError(
                    f"{root / rel / name}: not written by shellrt.batch; a batch writes into a "
                    f"new or empty folder, or one it wrote before (with its {MANIFEST})")


def _remove_partials(root: Path, folders) -> None:
    for folder in folders:
        with contextlib.suppress(FileNotFoundError):
            for name in os.listdir(root / folder):
                if _partial_of(name) is not None:
                    with contextlib.suppress(FileNotFoundError):
                        os.unlink(root / folder / name)
