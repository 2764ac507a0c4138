"""The models and scenarios ship inside the installed package."""

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(ROOT)],
        capture_output=True, text=True,
    )
    assert proc.returncode == 0, proc.stderr
    (path,) = out.glob("orion_drake-*.whl")
    return path


def test_wheel_contains_models_and_scenarios(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for model in sorted((ROOT / "models").rglob("*")):
        if model.is_file() and model.suffix in {".xml", ".urdf", ".sdf"}:
            assert f"orion_drake/models/{model.relative_to(ROOT / 'models')}" in names
    for scenario in (ROOT / "diagrams").glob("*.yaml"):
        assert f"orion_drake/diagrams/{scenario.name}" in names


def test_wheel_contains_every_subpackage(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for init in sorted((ROOT / "orion_drake").rglob("__init__.py")):
        module = init.relative_to(ROOT).as_posix()
        assert module in names, f"{module} is missing from the wheel (pyproject's packages)"
