"""The bundled configs as plain mappings, for tests to modify."""

from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


def raw_config(name: str) -> dict:
    """A bundled config as a plain mapping, to be modified by a test."""
    return yaml.safe_load((CONFIGS / name).read_text())
