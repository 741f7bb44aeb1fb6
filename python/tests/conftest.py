"""Shared fixtures: the shellrt CLI to compare against, and volumes written as MetaImage."""

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import shellrt

ROOT = Path(__file__).resolve().parents[2]


def _reads_volume_files():
    """Whether this build reads volume files: one built without ITK (-DSHELL_REQUIRE_IO=OFF,
    python/CMakeLists.txt) refuses read_volume in one line."""
    try:
        shellrt.read_volume("")
    except shellrt.InputError:
        return True
    except RuntimeError as e:
        if "without ITK" in str(e):
            return False
        raise
    return True


READS_FILES = _reads_volume_files()


def require_volume_files():
    """Skips a test that reads volume files where this build reads none."""
    if not READS_FILES:
        pytest.skip("shellrt built without ITK: it reads no volume files")


def write_mha(path, array, spacing, origin):
    """A MetaImage of an int16 (z, y, x) array, written here so that the CLI and the package
    read the very same file."""
    z, y, x = array.shape
    header = (
        "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n"
        f"DimSize = {x} {y} {z}\n"
        f"ElementSpacing = {' '.join(repr(float(s)) for s in spacing)}\n"
        f"Offset = {' '.join(repr(float(o)) for o in origin)}\n"
        "ElementType = MET_SHORT\nElementDataFile = LOCAL\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode())
        f.write(np.ascontiguousarray(array, dtype="<i2").tobytes())
    return str(path)


@pytest.fixture(scope="session")
def cli():
    """The shellrt binary of the C++ build: $SHELLRT_CLI, else build/tools/shellrt."""
    path = os.environ.get("SHELLRT_CLI") or str(ROOT / "build" / "tools" / "shellrt")
    if not (os.path.isfile(path) and os.access(path, os.X_OK)):
        pytest.skip("no shellrt binary (set SHELLRT_CLI or build build/tools/shellrt)")

    def run(*args, check=True):
        p = subprocess.run([path, *map(str, args)], capture_output=True, text=True)
        if check and p.returncode != 0:
            raise AssertionError(f"shellrt {' '.join(map(str, args))}: {p.stderr}")
        return p

    return run


@pytest.fixture(scope="session")
def phantom():
    """The embedded thorax phantom in HU, small enough for many runs."""
    return shellrt.phantom(shape=(24, 40, 40), spacing=(4.0, 4.0, 5.0))


@pytest.fixture(scope="session")
def phantom_file(tmp_path_factory, phantom):
    require_volume_files()
    path = tmp_path_factory.mktemp("volumes") / "phantom.mha"
    return write_mha(path, phantom.array.astype(np.int16), phantom.spacing, phantom.origin)


@pytest.fixture(scope="session")
def head_ct():
    """data/head-ct.mha (scripts/fetch-data); skipped without it. Only the head CT: the tests'
    geometry (a detector 300 mm from the isocenter) is the head's, and would lie inside a
    larger CT."""
    require_volume_files()
    path = ROOT / "data" / "head-ct.mha"
    if not path.is_file():
        pytest.skip("no real CT (scripts/fetch-data writes data/head-ct.mha)")
    return str(path)
