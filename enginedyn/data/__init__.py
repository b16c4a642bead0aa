"""The bundled configs: the repository's ``configs/*.yaml``, shipped in the wheel as package data.

An installed package finds them in ``enginedyn/data/configs/`` (``pyproject.toml`` maps that
package directory to ``configs/``); a source checkout on ``PYTHONPATH`` finds them in its own
``configs/``.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from ..errors import ConfigError


def _directory() -> Path:
    """The directory of the bundled configs: the installed package data, else the checkout's."""
    packaged = resources.files(__name__) / "configs"
    if packaged.is_dir():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[2] / "configs"


def bundled_configs() -> list[str]:
    """File names of the bundled configs, sorted (``["fig4_two_dof_eps005.yaml", ...]``)."""
    directory = _directory()
    return sorted(p.name for p in directory.glob("*.yaml")) if directory.is_dir() else []


def bundled_config(name: str) -> Path:
    """Path of a bundled config.

    Parameters
    ----------
    name
        Its file name, with or without ``.yaml`` (``"four_cylinder_rigid"``).

    Raises
    ------
    ConfigError
        When there is no bundled config of that name.
    """
    file = name if name.endswith(".yaml") else f"{name}.yaml"
    if file not in bundled_configs():
        raise ConfigError(f"{name}: no bundled config of that name (`enginedyn configs` lists them)")
    return _directory() / file
