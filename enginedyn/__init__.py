"""enginedyn: linear and nonlinear dynamics of reciprocating engines.

Public API::

    config = enginedyn.load_config("configs/four_cylinder_rigid.yaml", {"operating_point.mean_effective_pressure": "6 bar"})
    model = enginedyn.build_model(config)
    result = enginedyn.simulate(config, duration=5.0)
"""

from .config import Config, json_schema, load_config
from .errors import ConfigError, ConvergenceError, InputError, ModelError, SolverError
from .models import EngineModel, build_model, parameter_table
from .results import SimulationResult
from .solvers.simulate import simulate

__all__ = [
    "Config",
    "ConfigError",
    "ConvergenceError",
    "EngineModel",
    "InputError",
    "ModelError",
    "SimulationResult",
    "SolverError",
    "build_model",
    "json_schema",
    "load_config",
    "parameter_table",
    "simulate",
]
