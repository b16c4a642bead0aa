"""Engine models built from a validated config."""

from .base import EngineModel, build_model
from .parameters import parameter_table, structure_of

__all__ = ["EngineModel", "build_model", "parameter_table", "structure_of"]
