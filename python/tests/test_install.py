"""The package as pip installs it: imported from the environment, with its stubs."""

import sys
from pathlib import Path

import shellrt


def test_imported_from_the_installed_package():
    here = Path(shellrt.__file__).resolve().parent
    assert Path(sys.prefix).resolve() in here.parents
    assert (here / "py.typed").is_file()
    stub = (here / "_core.pyi").read_text()
    assert "class Scene" in stub and "def read_volume" in stub
