"""What a wheel ships: the files under models/ reach a non-editable install.

A wheel cannot carry files outside the import package as package data, so pyproject.toml
installs models/ as data-files under <prefix>/share/cosim/models, where
cosim.robot.model looks when it does not run from a source tree (checked by hand with
``pip install --no-deps .`` in a fresh venv: ``Arm.load("ur5e")`` works from /tmp).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from cosim.robot import model as model_module

ROOT = Path(__file__).resolve().parents[1]


def test_every_shipped_model_file_is_a_data_file_of_the_wheel() -> None:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    data_files = config["tool"]["setuptools"]["data-files"]
    shipped: set[Path] = set()
    for target, patterns in data_files.items():
        assert target.startswith("share/cosim/models")
        for pattern in patterns:
            for f in ROOT.glob(pattern):
                # the file lands where its path below models/ says
                assert Path(target) / f.name == Path("share/cosim") / f.relative_to(ROOT)
                shipped.add(f)
    on_disk = {f for f in (ROOT / "models").rglob("*") if f.is_file()}
    assert on_disk - shipped == set()


def test_the_installed_copy_is_found_without_a_source_tree(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    prefix = tmp_path / "venv"
    arms = prefix / "share" / "cosim" / "models" / "arms"
    arms.mkdir(parents=True)
    (arms / "ur5e.toml").write_bytes((ROOT / "models" / "arms" / "ur5e.toml").read_bytes())
    fake = tmp_path / "site-packages" / "cosim" / "robot" / "model.py"  # no models/ above
    monkeypatch.setattr(model_module, "__file__", str(fake))
    monkeypatch.setattr(model_module.sys, "prefix", str(prefix))
    assert model_module._shipped_arms() == arms
