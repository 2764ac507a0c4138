"""Where the models (a Drake package) and the scenario YAML files live.

In an installed package they sit inside ``orion_drake/`` (``models/``,
``diagrams/``); in a source checkout they are the top-level folders of the
repository. Both layouts are found without any configuration.
"""

from __future__ import annotations

from pathlib import Path

from pydrake.multibody.parsing import PackageMap

MODELS_PACKAGE = "orion_drake_models"
_HERE = Path(__file__).resolve().parent


def _find(name: str) -> Path:
    for candidate in (_HERE / name, _HERE.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(
        f"orion_drake data folder '{name}' not found next to {_HERE} "
        "(is the package installed completely?)"
    )


def models_dir() -> Path:
    """The folder of the ``orion_drake_models`` Drake package (has package.xml)."""
    return _find("models")


def diagrams_dir() -> Path:
    """The folder of the scenario YAML files."""
    return _find("diagrams")


def add_models_package(package_map: PackageMap) -> None:
    """Registers ``package://orion_drake_models/...`` in ``package_map``."""
    if not package_map.Contains(MODELS_PACKAGE):
        package_map.Add(MODELS_PACKAGE, str(models_dir()))


def scenario_path(name_or_path: str | Path) -> Path:
    """A scenario file: an existing path, or a name in ``diagrams/`` (with or
    without the ``.scenario.yaml`` suffix)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    for candidate in (
        diagrams_dir() / str(name_or_path),
        diagrams_dir() / f"{name_or_path}.scenario.yaml",
    ):
        if candidate.is_file():
            return candidate
    return path  # Let the loader report the missing file by this name.
