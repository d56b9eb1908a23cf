"""The distribution holds the whole package: a wheel (``pip install .``, not ``-e``) ships
only the packages that ``pyproject.toml`` names, so every package directory is named."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_is_listed_in_pyproject():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    listed = set(config["tool"]["setuptools"]["packages"])
    on_disk = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for init in (ROOT / "maxent_grid").rglob("__init__.py")
    }
    assert on_disk, "no package found"
    missing = on_disk - listed
    assert not missing, f"packages missing from pyproject.toml [tool.setuptools]: {missing}"
    assert "maxent_grid.assets" in listed  # the data package (package-dir: assets/)
